"""Conservation in a gas of free colliding spheres: linear momentum to
round-off, and the energy error's order in dt.
"""
from __future__ import annotations

import numpy as np

from bladeseg.contact import ContactModel
from bladeseg.effects import Effects
from bladeseg.engine import Engine
from bladeseg.particles import ParticleArrays
from bladeseg.space import Box
from bladeseg.studies.validate_core import Check, round_off


def gas(n_side=5, radius=2e-3, restitution=0.8, friction=0.4, seed=1, contact_time=0.5e-3,
        tc_over_dt=50.0, effects=None, speed=0.3):
    """Free spheres in a periodic box without gravity, far from the y bounds."""
    rng = np.random.default_rng(seed)
    spacing = 2.6 * radius
    L = n_side * spacing
    ly = 40 * L
    idx = np.array([(i, j, k) for i in range(n_side) for j in range(n_side) for k in range(n_side)], float)
    pos = (idx + 0.5) * spacing + rng.uniform(-0.2, 0.2, idx.shape) * radius
    pos[:, 1] += ly / 2 - L / 2
    rad = radius * rng.uniform(0.8, 1.2, len(pos))
    vel = rng.normal(0, speed, pos.shape)
    vel[:, 1] *= 0.2  # stay clear of the y bounds
    vel -= vel.mean(0)
    p = ParticleArrays(pos, rad, np.zeros(len(pos), int), vel, rng.normal(0, 50, pos.shape))
    eff = effects or Effects(gravity=False, friction=True, rotation=True, kinematic=False)
    model = ContactModel(contact_time, restitution, friction=friction)
    return Engine(p, Box(L, ly, L), model, dt=contact_time / tc_over_dt, effects=eff)


def momentum(steps=400, tolerance=None):
    """Total linear momentum of free, colliding, frictional, rotating spheres:
    conserved to round-off (1e-12 relative in f64, 1e-5 in f32)."""
    tolerance = round_off() if tolerance is None else tolerance
    e = gas()
    m = e.density * 4 / 3 * np.pi * e.particles().radius ** 3
    p0 = (m[:, None] * e.velocities()).sum(0)
    scale = (m[:, None] * np.abs(e.velocities())).sum()
    contacts = 0
    for _ in range(steps // 20):
        e.step(20)
        contacts = max(contacts, e.contact_count())
    p1 = (m[:, None] * e.velocities()).sum(0)
    e.close()
    drift = float(np.abs(p1 - p0).max() / scale)
    return [Check("momentum, 125 colliding spheres", "|dP| / sum m|v|", 0.0, drift, tolerance, absolute=True),
            Check("momentum, 125 colliding spheres", "contacts seen (> 0)", 1.0, float(contacts > 0), 0.0)]


def total_energy(e: Engine, synchronised: bool = True) -> float:
    """Kinetic energy plus the springs' energy. ``synchronised``: kinetic energy
    at v_n = v_{n-1/2} + F(x_n) dt / 2 (symplectic Euler's velocities lag half
    a step); otherwise at the stored velocities v_{n-1/2}."""
    from bladeseg.kernels import forces as kf
    kf.compute_forces(e.state, e.rows, e.dt)
    f = e.state.force.to_numpy()
    v = e.state.velocity.to_numpy().astype(np.float64)
    inv_m = e.state.inv_mass.to_numpy().astype(np.float64)
    free = inv_m > 0
    if synchronised:
        v = v + 0.5 * e.dt * f * inv_m[:, None]
    m = np.where(free, 1 / np.where(free, inv_m, 1), 0)
    kinetic = 0.5 * (m * (v ** 2).sum(1))[free].sum()
    x = e.state.position.to_numpy()
    r = e.state.radius.to_numpy().astype(np.float64)
    kn_m = e.state.kn_per_mass.to_numpy()[0, 0]
    idx, cnt = e.rows.index.to_numpy(), e.rows.count.to_numpy()
    spring = 0.0
    for i in range(e.n):
        for k in range(cnt[i]):
            j = idx[i, k]  # half rows: each pair once
            d = e.box.minimum_image(x[i] - x[j])
            ov = r[i] + r[j] - np.linalg.norm(d)
            if ov > 0:
                spring += 0.5 * kn_m * m[i] * m[j] / (m[i] + m[j]) * ov * ov
    return kinetic + spring


ENERGY_ORDER = 2.0
ENERGY_ORDER_TOLERANCE = 0.3
MIN_ENERGY_ORDER = ENERGY_ORDER - ENERGY_ORDER_TOLERANCE
"""The energy error's order in dt must be 2 +- 0.3. Read at synchronised
velocities symplectic Euler is the leapfrog (Stoermer-Verlet) scheme, second
order; the contacts' kinks in the force cost a little. A first-order reading
(or scheme) has order near 1: the band's lower edge sits 0.3 below 2 and 0.7
above 1. An order well above 2 would not be a better scheme but errors that
cancel by accident (or a measure that misses the springs), so the band is
two-sided. ``energy_convergence`` measures the stored, unsynchronised
velocities too, as the first-order reference that must fall below it."""


def energy_convergence(ratios=(25, 50, 100, 200), duration=0.003, samples=10, min_order=MIN_ENERGY_ORDER):
    """epsilon = 1, mu = 0: the largest relative energy error over ``duration``
    shrinks as dt^2 at synchronised velocities (leapfrog) and as dt at the
    stored half-step velocities. Returns (checks, details)."""
    errors = {True: [], False: []}
    eff = Effects(gravity=False, friction=False, rotation=False, kinematic=False)
    for r in ratios:
        e = gas(restitution=1.0, friction=0.0, tc_over_dt=r, effects=eff, speed=0.5)
        e0 = {s: total_energy(e, s) for s in errors}
        worst = dict.fromkeys(errors, 0.0)
        for _ in range(samples):
            e.step(int(round(duration / e.dt / samples)))
            for s in errors:
                worst[s] = max(worst[s], abs(total_energy(e, s) - e0[s]) / e0[s])
        for s in errors:
            errors[s].append(worst[s])
        e.close()
    order = {s: float(np.polyfit(np.log(1 / np.array(ratios, float)), np.log(errors[s]), 1)[0]) for s in errors}
    name = "energy, elastic frictionless gas"
    listing = {s: "errors " + ", ".join(f"{x:.1e}" for x in errors[s]) + " at t_c/dt = "
               + ", ".join(str(r) for r in ratios) for s in errors}
    checks = [Check(name, "order of the energy error in dt (synchronised velocities)", ENERGY_ORDER, order[True],
                    ENERGY_ORDER - min_order, absolute=True, note=listing[True]),
              Check(name, f"energy error at t_c/dt = {ratios[1]}", 0.0, errors[True][1], 1e-3, absolute=True),
              Check(name, "first-order reference: order at stored velocities (< threshold)", 0.0,
                    order[False], min_order, absolute=True, note=listing[False])]
    return checks, dict(ratios=list(ratios), errors=[float(x) for x in errors[True]], order=order[True],
                        errors_unsynchronised=[float(x) for x in errors[False]], order_unsynchronised=order[False])
