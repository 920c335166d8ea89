"""Several steps per launch on the CPU: a team of persistent tasks.

Taichi's CPU backend runs each top-level loop of a kernel as one task pool
dispatch, and a step is a kernel launch from Python. Both cost: the launch
(Python, argument packing) and waking the pool twice per step were about a
sixth of a step of the paper scene (docs/performance.md). Here one launch
runs up to ``count`` steps. Its only parallel loop has one iteration per
member of a team of ``team.size`` tasks; member t owns the particles
``[t n / size, (t + 1) n / size)`` (a contiguous run of cells, since the
particles are kept in cell order) for both phases of every step, and the
members meet at a spin barrier after the pair forces and after the
integration. Each particle's arithmetic is :func:`step`'s, in the same
order, so the bits are those of one launch per step with any team size.

The launch stops after the first step whose status word is not zero (a
rebuild is due, or the state is invalid): the host acts on it as after a
single step. Every member reads that word after the same barrier, so all
stop at the same step.

Why the members meet and cannot wait forever: the loop has
``size * BLOCK`` iterations in blocks of ``BLOCK``, so it is dispatched as
``size`` tasks (Taichi runs range loops of fewer than 1024 iterations on
one thread, which would leave a member waiting for a partner that never
starts; :func:`bladeseg.engine.team.ThreadTeam` checks the team assembles
before it is used). A pool has at least ``size`` threads, and a thread
takes one task at a time, so each member gets its own thread. The wait is
still bounded (``team.spin_limit`` polls): a member that gives up sets
``team.failed`` and leaves, and the host raises.

CPU only: on a GPU the loop's iterations are not independent threads that
may wait for each other, and those backends launch one step at a time.
"""
import taichi as ti

from .forces import sum_pair_forces
from .integrate import advance

BLOCK = 512
"""Iterations per member: ``size * BLOCK`` >= 1024 for two or more members."""

@ti.func
def wait_for_team(team: ti.template(), target):
    """Count this member in, then poll until ``target`` members have been
    counted since the launch; returns the number of polls. The polls are
    atomic adds of a value read from a field, which no compiler pass can
    fold into a plain load and hoist out of the loop. Past
    ``team.spin_limit`` polls the member gives up and sets ``team.failed``."""
    ti.atomic_add(team.arrived[None], 1)
    nothing = team.zero[None]
    polls = 0
    while ti.atomic_add(team.arrived[None], nothing) < target:
        polls += 1
        if polls > team.spin_limit[None]:
            team.failed[None] = 1
            break
    return polls


@ti.kernel
def steps(s: ti.template(), nl: ti.template(), team: ti.template(), first: ti.i64,
          count: ti.i32, stale: ti.i32) -> ti.i32:
    """Up to ``count`` steps from step number ``first`` (the next step ends at
    ``(first + 1) dt``); returns how many ran. The status word of the last
    one is in ``s.status`` (kernels/status.py). ``stale`` applies to the
    first step only: its pair buffers are the ones a rebuild left.

    Besides a status word, a launch ends early at its
    ``team.long_wait_limit``-th long wait: a member waiting more than
    ``team.patience`` polls at a barrier (its CPU is shared: the host then
    launches steps one at a time for a while, bladeseg.engine.team). Fewer
    are a machine's hiccups, which stall any parallel code. A member that
    waited too long in step k - 1 counts it in ``team.long_waits`` before
    the first barrier of step k, and the one that reaches the limit lowers
    ``team.stop_after`` to k; every member reads it after the last barrier
    of step k, so all see the same value there (a later lowering, to k + 1,
    does not change that step's decision)."""
    s.status[None] = 0
    s.bad_index[None] = s.n
    team.arrived[None] = 0
    team.failed[None] = 0
    team.long_waits[None] = 0
    team.stop_after[None] = count
    c = s.step_constants[None]
    dt = c[0]
    g = ti.cast(ti.Vector([c[1], c[2], c[3]]), s.real)
    sp = ti.Vector.zero(ti.f64, 6)  # no sleep effect here (bladeseg.engine.team)
    size = team.size
    ti.loop_config(block_dim=BLOCK)
    for iteration in range(size * BLOCK):
        if iteration % BLOCK == 0:
            leader = iteration == 0
            member = iteration // BLOCK
            # the same particles in both phases of every step of the launch,
            # so each member's cache keeps what it wrote
            lo = member * s.n // size
            hi = (member + 1) * s.n // size
            met = 0
            first_stale = stale
            waited = 0
            k = 0
            while k < count:
                if waited > team.patience[None]:
                    if ti.atomic_add(team.long_waits[None], 1) + 1 >= team.long_wait_limit[None]:
                        ti.atomic_min(team.stop_after[None], k)
                # the host's (step_count + 1) * dt, to the bit
                t_next = ti.cast(first + k + 1, ti.f64) * dt
                for i in range(lo, hi):
                    sum_pair_forces(i, s, nl, dt, first_stale)
                met += size
                waited = wait_for_team(team, met)
                for i in range(lo, hi):
                    advance(i, s, nl, dt, t_next, g, c[4], c[5], sp, first_stale)
                met += size
                waited = ti.max(waited, wait_for_team(team, met))
                first_stale = 0
                k += 1
                if (s.status[None] != 0 or team.failed[None] != 0
                        or team.stop_after[None] <= k - 1):
                    break
            if waited > team.patience[None]:
                # a long wait in the launch's last step, which no next step
                # reads: counted for the host alone (every member has decided
                # to stop by now, and the others stop at the same step)
                ti.atomic_add(team.long_waits[None], 1)
            if leader:
                team.done[None] = k
    return team.done[None]


@ti.kernel
def assemble(team: ti.template()) -> ti.i32:
    """1 when all ``team.size`` members ran at once: each waits for the
    others, a bounded number of polls; the launch of :func:`steps` without
    its work."""
    team.arrived[None] = 0
    team.failed[None] = 0
    size = team.size
    ti.loop_config(block_dim=BLOCK)
    for iteration in range(size * BLOCK):
        if iteration % BLOCK == 0:
            wait_for_team(team, size)
    return 1 - team.failed[None]
