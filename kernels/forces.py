"""Pair forces over the Verlet rows (spec section 2).

Each pair is evaluated once, by the owner of its half row (kernels/neighbor.py),
which adds the force to itself and leaves the partner's share (-f, and the
partner's torque) in the row slot's pair buffer; the partner gathers those
through its reverse slots in the integration loop. No atomics: summation
order is fixed, runs are bitwise repeatable with any number of threads, and
Newton's third law holds exactly.

Effects enter through ``ti.static`` switches on the state object ``s``:
``s.friction`` (tangential spring with history), ``s.rotation`` (angular
velocities and torques), ``s.clamp`` (no attractive normal force),
``s.kinematic_infinite`` (wall/blade count as infinitely heavy). An effect
that is off is not compiled and its fields do not exist.
"""
import taichi as ti

from bladeseg.config.sections import TANGENTIAL_RATIO  # k_t/k_n = gamma_t/gamma_n, one home
from bladeseg.kinds import FIRST_KINEMATIC

from .contact import (effective_mass, normal_force, rotate_history,
                      surface_relative_velocity, tangential_force)
from .space import minimum_image


@ti.func
def sum_pair_forces(i, s: ti.template(), nl: ti.template(), dt):
    """Force and torque on free particle i from its row; updates the row's
    history and leaves each free partner's share in the pair buffer."""
    if s.kind[i] < FIRST_KINEMATIC:
        xi = s.position[i]
        ri = s.radius[i]
        vi = s.velocity[i]
        mi = s.mass[i]
        ki = s.kind[i]
        f = ti.Vector.zero(s.real, 3)
        t = ti.Vector.zero(s.real, 3)
        wi = ti.Vector.zero(s.real, 3)
        if ti.static(s.rotation):
            wi = s.angular_velocity[i]
        for k in range(nl.count[i]):
            j = nl.index[i, k]
            d64 = minimum_image(xi - s.position[j], s)
            dist64 = d64.norm()
            rj = s.radius[j]
            # overlap from f64 positions: in f32 the difference of two
            # coordinates would lose the 1e-7 m overlaps of stiff contacts
            overlap = ti.cast(ti.cast(ri, ti.f64) + ti.cast(rj, ti.f64) - dist64, s.real)
            if overlap > 0.0:
                n = ti.cast(d64 * (1.0 / dist64), s.real)
                kj = s.kind[j]
                m_eff = effective_mass(mi, s.mass[j], kj >= FIRST_KINEMATIC, s.kinematic_infinite)
                k_n = s.kn_per_mass[ki, kj] * m_eff
                gamma_n = s.gamma_n[ki, kj]
                wj = ti.Vector.zero(s.real, 3)
                if ti.static(s.rotation):
                    wj = s.angular_velocity[j]
                rel = surface_relative_velocity(vi, s.velocity[j], wi, wj, ri, rj, n)
                vn = rel.dot(n)
                fn = normal_force(overlap, vn, k_n, gamma_n, m_eff, s.clamp)
                f_pair = fn * n
                t_partner = ti.Vector.zero(s.real, 3)
                if ti.static(s.friction):
                    v_t = rel - vn * n
                    beta = rotate_history(nl.history[i, k], n)
                    f_t, beta = tangential_force(beta, v_t, ti.cast(dt, s.real),
                                                 TANGENTIAL_RATIO * k_n, TANGENTIAL_RATIO * gamma_n,
                                                 m_eff, s.mu[ki, kj], ti.abs(fn))
                    nl.history[i, k] = beta
                    f_pair += f_t
                    if ti.static(s.rotation):
                        t += -ri * n.cross(f_t)
                        t_partner = -rj * n.cross(f_t)
                f += f_pair
                nl.pair_force[i, k] = f_pair
                if ti.static(s.rotation):
                    nl.pair_torque[i, k] = t_partner
            else:
                nl.pair_force[i, k] = ti.Vector.zero(s.real, 3)
                if ti.static(s.rotation):
                    nl.pair_torque[i, k] = ti.Vector.zero(s.real, 3)
                if ti.static(s.friction):
                    nl.history[i, k] = ti.Vector.zero(s.real, 3)
        s.force[i] = f
        if ti.static(s.rotation):
            s.torque[i] = t


@ti.func
def partner_share(j, s: ti.template(), nl: ti.template()):
    """(force, torque) on free particle j from the pairs other rows own."""
    f = ti.Vector.zero(s.real, 3)
    t = ti.Vector.zero(s.real, 3)
    for m in range(nl.reverse_count[j]):
        slot = nl.reverse_slot[j, m]
        i = slot // nl.capacity
        k = slot - i * nl.capacity
        f -= nl.pair_force[i, k]
        if ti.static(s.rotation):
            t += nl.pair_torque[i, k]
    return f, t


@ti.kernel
def compute_forces(s: ti.template(), nl: ti.template(), dt: ti.f64):
    """Total force (and torque) on every free particle, into s.force/s.torque."""
    for i in range(s.n):
        sum_pair_forces(i, s, nl, dt)
    for j in range(s.n):
        if s.kind[j] < FIRST_KINEMATIC:
            f, t = partner_share(j, s, nl)
            s.force[j] += f
            if ti.static(s.rotation):
                s.torque[j] += t


@ti.func
def row_overlap(i, k, s: ti.template(), nl: ti.template()):
    """Overlap [m, f64] of the pair in slot k of row i (negative: apart)."""
    j = nl.index[i, k]
    d = minimum_image(s.position[i] - s.position[j], s)
    return ti.cast(s.radius[i], ti.f64) + ti.cast(s.radius[j], ti.f64) - d.norm()


@ti.kernel
def max_overlap(s: ti.template(), nl: ti.template()) -> ti.f64:
    """Largest overlap over all contacts [m]."""
    worst = ti.cast(0.0, ti.f64)
    for i in range(s.n):
        for k in range(nl.count[i]):
            ti.atomic_max(worst, row_overlap(i, k, s, nl))
    return worst


@ti.kernel
def count_contacts(s: ti.template(), nl: ti.template()) -> ti.i32:
    """Number of touching pairs (each pair once)."""
    total = 0
    for i in range(s.n):
        for k in range(nl.count[i]):
            if row_overlap(i, k, s, nl) > 0.0:
                total += 1
    return total
