"""Symplectic (semi-implicit) Euler and prescribed kinematic motion.

Velocities first from the forces, then positions from the new velocities.
Kinematic particles (wall, blade) are placed from the step count,
``anchor + velocity * t`` (or, revolving, the anchor turned by ``omega t``),
never by accumulating increments, so the blade's position carries no drift
in any precision.

The kernel returns a status word for the host, the bits of
:class:`bladeseg.kernels.status.StepStatus`: ``NEEDS_REBUILD`` (some particle
moved more than half the skin since the last rebuild), ``INVALID_STATE``
(NaN/inf, or a particle outside 0 <= y <= ly; ``s.bad_index`` then names the
lowest such particle).

With several replicas (bladeseg.engine.core) the step kernel is the lone
engine's, unchanged (so each replica gets its lone run's bits on every
backend); when it asks for a rebuild, :func:`replicas_to_rebuild` finds
which replicas need one.

With ``s.images`` (the ``images`` switch) each wrap is counted in ``s.image``,
the image flags: the unwrapped position is ``position + image * box``.
"""
import taichi as ti

from bladeseg.kinds import FIRST_KINEMATIC, WALL

from .forces import partner_share, sum_pair_forces
from .sleep import count_calm, stays_asleep
from .space import minimum_image, wrap_periodic, wraps
from .status import INVALID_STATE, NEEDS_REBUILD


@ti.func
def is_finite(x):
    """False for NaN and +-inf, from the exponent bits: Taichi compiles with
    fast math, under which ``x == x`` may be folded to True."""
    bits = ti.bit_cast(ti.cast(x, ti.f64), ti.u64)
    return ((bits >> 52) & 0x7FF) != 0x7FF


@ti.func
def advance(i, s: ti.template(), nl: ti.template(), dt, t_next, g, half_skin_sq, half_kin_skin_sq, sp, stale):
    """Symplectic Euler for free particle i, prescribed motion for kinematic ones,
    then the rebuild and validity checks of the new position. With the sleep
    effect a sleeper that stays asleep is left as it is, unchecked: it has not
    moved since the step that checked it (kernels/sleep.py)."""
    # wall spheres are frozen: nothing moves, nothing to check
    still = s.kind[i] == WALL
    if ti.static(s.sleep):
        if not still and s.asleep[i] != 0:
            still = stays_asleep(i, s, nl, g, sp, stale)
    if not still:
        p = s.position[i]
        allowed = half_skin_sq
        if s.kind[i] < FIRST_KINEMATIC:
            p = integrate_free(i, p, s, nl, dt, g, sp)
        else:
            if ti.static(s.kinematic):
                if ti.static(s.revolving):
                    p = revolve(i, s, t_next)
                else:
                    unwrapped = s.anchor[i] + s.prescribed_velocity[i] * t_next
                    p = wrap_periodic(unwrapped, s.box[None][0], s.box[None][2])
                    if ti.static(s.images):
                        # the prescribed path is unwrapped already: its wraps since the anchor
                        s.image[i] = wraps(unwrapped, p, s)
            allowed = half_kin_skin_sq
        s.position[i] = p
        moved = minimum_image(p - nl.reference[i], s).norm_sqr()
        valid = is_finite(moved) and (0.0 <= p[1] <= s.box[None][1])
        if not (moved <= allowed):
            s.status[None] |= NEEDS_REBUILD
        if not valid:
            s.status[None] |= INVALID_STATE
            ti.atomic_min(s.bad_index[None], i)


@ti.func
def revolve(i, s: ti.template(), t):
    """Kinematic sphere i at time t on its revolving path (the ``revolving``
    effect): its anchor turned by ``omega t`` about the axis ``s.axis``,
    ``omega = prescribed_velocity[1]`` (bladeseg/motion.py). Sets its
    velocity ``omega x (p - c)`` for the contacts; returns the position. The
    box is wider than the annulus, so nothing wraps."""
    c = s.axis[None]
    a = s.anchor[i] - c
    w = s.prescribed_velocity[i][1]
    phi = w * t
    cs, sn = ti.cos(phi), ti.sin(phi)
    d = ti.Vector([a[0] * cs - a[2] * sn, a[1], a[0] * sn + a[2] * cs])
    s.velocity[i] = ti.cast(ti.Vector([-w * d[2], 0.0, w * d[0]]), s.real)
    return c + d


@ti.func
def integrate_free(i, p_old, s: ti.template(), nl: ti.template(), dt, g, sp):
    """One symplectic Euler step of free particle i from position p_old; returns
    the new (wrapped) position. With the sleep effect, counts its calm."""
    dtr = ti.cast(dt, s.real)
    f_share, t_share = partner_share(i, s, nl)
    force = s.force[i] + f_share
    v = s.velocity[i]
    if ti.static(s.gravity):
        v += (force * s.inv_mass[i] + g) * dtr
    else:
        v += force * s.inv_mass[i] * dtr
    s.velocity[i] = v
    unwrapped = p_old + ti.cast(v, ti.f64) * dt
    p = wrap_periodic(unwrapped, s.box[None][0], s.box[None][2])
    if ti.static(s.images):
        s.image[i] += wraps(unwrapped, p, s)
    if ti.static(s.rotation):
        s.angular_velocity[i] += (s.torque[i] + t_share) * s.inv_inertia[i] * dtr
    if ti.static(s.sleep):
        count_calm(i, s, force + s.mass[i] * g, p, sp)
    return p


@ti.kernel
def step(s: ti.template(), nl: ti.template(), t_next: ti.f64, stale: ti.i32) -> ti.i32:
    """One time step: pair forces, then integration. Returns the status word.
    The engine's constants come from ``s.step_constants`` (dt, gravity, the
    squared half skins) and the sleep effect's arguments from ``s.sleep_args``
    (kernels/sleep.py), not as kernel arguments: Taichi's Python side spends
    hundreds of microseconds per launch on each vector argument. ``stale``:
    the pair buffers do not match the rows (only sleepers care)."""
    s.status[None] = 0
    s.bad_index[None] = s.n
    c = s.step_constants[None]
    dt = c[0]
    for i in range(s.n):
        sum_pair_forces(i, s, nl, dt, stale)
    g = ti.cast(ti.Vector([c[1], c[2], c[3]]), s.real)
    sp = ti.Vector.zero(ti.f64, 6)
    if ti.static(s.sleep):
        sp = s.sleep_args[None]
    for i in range(s.n):
        advance(i, s, nl, dt, t_next, g, c[4], c[5], sp, stale)
    return s.status[None]


@ti.kernel
def replicas_to_rebuild(s: ti.template(), nl: ti.template()):
    """Sets ``s.replica_status[r]`` to 1 for each replica with a particle past
    its half skin, else 0: the step's own test (:func:`advance`), redone per
    replica after a step that asked for a rebuild (the wall never moves;
    there is no sleep with replicas)."""
    c = s.step_constants[None]
    for r in range(s.replicas):
        s.replica_status[r] = 0
    for i in range(s.n):
        if s.kind[i] != WALL:
            allowed = c[4]
            if s.kind[i] >= FIRST_KINEMATIC:
                allowed = c[5]
            moved = minimum_image(s.position[i] - nl.reference[i], s).norm_sqr()
            if not (moved <= allowed):
                s.replica_status[s.replica[i]] = 1


@ti.kernel
def place_kinematic(s: ti.template(), t: ti.f64):
    for i in range(s.n):
        if s.kind[i] >= FIRST_KINEMATIC:
            if ti.static(s.revolving):
                s.position[i] = revolve(i, s, t)
            else:
                s.position[i] = wrap_periodic(s.anchor[i] + s.prescribed_velocity[i] * t,
                                              s.box[None][0], s.box[None][2])


@ti.func
def add_kinetic_energy(e, i, s: ti.template()):
    """``e`` plus particle i's translational, then rotational kinetic energy [J, f64]
    (two additions, in that order: the serial sum's bits); kinematic particles add nothing."""
    if s.kind[i] < FIRST_KINEMATIC:
        v = ti.cast(s.velocity[i], ti.f64)
        m = ti.cast(s.mass[i], ti.f64)
        e += 0.5 * m * v.norm_sqr()
        if ti.static(s.rotation):
            w = ti.cast(s.angular_velocity[i], ti.f64)
            e += 0.5 * w.norm_sqr() / ti.cast(s.inv_inertia[i], ti.f64)
    return e


@ti.kernel
def kinetic_energy(s: ti.template()) -> ti.f64:
    """Translational + rotational kinetic energy of the free particles [J].
    Summed serially: a parallel float sum depends on thread timing in its last
    bits, and the settle's rest criterion compares this value."""
    e = ti.cast(0.0, ti.f64)
    ti.loop_config(serialize=True)
    for i in range(s.n):
        e = add_kinetic_energy(e, i, s)
    return e


@ti.kernel
def kinetic_energy_blocked(s: ti.template()) -> ti.f64:
    """:func:`kinetic_energy` for GPU backends, as deterministic but summed in
    blocks (each block in index order, then the blocks in order): a serial
    loop runs on one GPU thread, and Taichi's Vulkan backend skips serialized
    loops past 65 535 iterations (kernels/neighbor_parallel.py). Its last bits
    differ from the serial sum's."""
    for b in range(s.energy_block.shape[0]):
        e = ti.cast(0.0, ti.f64)
        for i in range(b * s.energy_block_size, ti.min((b + 1) * s.energy_block_size, s.n)):
            e = add_kinetic_energy(e, i, s)
        s.energy_block[b] = e
    total = ti.cast(0.0, ti.f64)
    ti.loop_config(serialize=True)
    for b in range(s.energy_block.shape[0]):
        total += s.energy_block[b]
    return total
