"""The free-sphere hard cases of the stability matrix: no bed, no blade, a
handful of spheres whose limits follow from conservation laws.

* ``elastic_gas``: epsilon = 1, mu = 0, no gravity. Read at the stored
  (half-step) velocities, symplectic Euler's energy oscillates about its
  conserved shadow energy by ``omega dt / 2`` of the energy held in a contact
  (:mod:`~bladeseg.studies.stability_measure`); the first reading (t = 0) and
  any later one differ by at most ``omega dt`` of the total, and the shadow
  energy itself drifts only at second order (the force is switched on and off
  between steps). So the largest ``|E - E_0| / E_0`` is bounded by
  ``omega dt`` and falls as dt: its order in dt must be 1 +- 0.3 (0.7 would
  be a scheme losing accuracy, 1.3 errors cancelling by accident; the
  synchronised, second-order reading is ``bladeseg validate``'s energy-order
  case).
* ``periodic_crossing``: the same gas at 1-5 m/s in a box a few spheres wide,
  so each sphere crosses x and z several times: momentum kept to round-off,
  energy within ``omega dt``, every sphere still there, and one step's travel
  below half the skin (else a contact could begin between two rebuilds).
* ``initial_overlaps``: a cluster whose neighbours overlap by 10-20 % of a
  diameter, with friction and rotation, no gravity. All the energy there is
  is the springs' ``E_el`` (read within ``omega dt``), so no sphere can be
  faster than ``sqrt(2 E_el (1 + omega dt) / m_min)`` and no contact can
  hold more than all of it: overlap ``<= sqrt(2 E_el (1 + omega dt) / k_min)``.
"""
from __future__ import annotations

import math
import time

import numpy as np

from bladeseg.contact import ContactModel
from bladeseg.effects import Effects
from bladeseg.engine import Engine
from bladeseg.particles import ParticleArrays
from bladeseg.space import Box
from bladeseg.studies.stability_measure import Limit, Watch, energy_gain_bound, energy_parts, judge
from bladeseg.studies.validate_conservation import gas
from bladeseg.studies.validate_core import round_off

ELASTIC = Effects(gravity=False, friction=False, rotation=False, kinematic=False)
ENERGY_ORDER, ENERGY_ORDER_TOLERANCE = 1.0, 0.3


def _total(e) -> float:
    return float(sum(energy_parts(e)))


def energy_drift(e, steps: int) -> tuple[float, Watch]:
    """Largest ``|E - E_0| / E_0`` over ``steps`` steps, sampled as the watch samples."""
    watch = Watch(e)
    e0 = _total(e)
    worst = 0.0
    left = steps
    t0 = time.perf_counter()
    while left > 0:
        n = min(watch.stride, left)
        watch.run(n)
        left -= n
        worst = max(worst, abs(_total(e) - e0) / e0)
    watch.seconds = time.perf_counter() - t0
    return worst, watch


def elastic_gas(name, what, quick: bool):
    """The energy drift at t_c/dt = 25, 50, 100 over 3 ms, and its order in dt."""
    ratios = (25, 50, 100)
    drifts, bounds, steps, seconds, overlap, speed = [], [], 0, 0.0, 0.0, 0.0
    for r in ratios:
        e = gas(restitution=1.0, friction=0.0, tc_over_dt=r, effects=ELASTIC, speed=0.5)
        drift, watch = energy_drift(e, int(round(0.003 / e.dt)))
        drifts.append(drift)
        bounds.append(energy_gain_bound(e))
        steps += watch.steps
        seconds += watch.seconds
        overlap = max(overlap, watch.max_overlap / (2 * e.particles().radius.min()))
        speed = max(speed, watch.max_speed)
        e.close()
    order = float(np.polyfit(np.log(1.0 / np.array(ratios, float)), np.log(drifts), 1)[0])
    worst = max(range(len(ratios)), key=lambda k: drifts[k] / bounds[k])
    limits = {"overlap": None, "speed": None,
              "energy": Limit(drifts[worst], bounds[worst], "E_0",
                              f"omega dt at t_c/dt = {ratios[worst]} (the worst against its bound)")}
    checks = {"|order - 1|": Limit(abs(order - ENERGY_ORDER), ENERGY_ORDER_TOLERANCE, "",
                                   f"the drift's order in dt is {order:.3f}: first order, 1 +- 0.3")}
    return judge(name, what, limits, steps, seconds,
                 {"ratios": list(ratios), "drifts": drifts, "bounds": bounds, "order": order,
                  "max_overlap_over_d_min": overlap, "max_speed": speed}, checks)


def periodic_crossing(name, what, quick: bool):
    """64 spheres at about 3 m/s (up to ~9 m/s) in a periodic box 21 mm wide."""
    e = gas(n_side=4, restitution=1.0, friction=0.0, effects=ELASTIC, speed=3.0, seed=7)
    mass = e.density * 4.0 / 3.0 * np.pi * e.particles().radius ** 3
    v0 = e.velocities()
    p0 = (mass[:, None] * v0).sum(0)
    scale = float((mass[:, None] * np.abs(v0)).sum())
    travel = float(np.linalg.norm(v0, axis=1).max()) * e.dt / (0.5 * e.skin)
    L = np.array([e.box.lx, e.box.lz])
    unwrapped = e.positions()[:, [0, 2]].copy()
    last = unwrapped.copy()
    e0 = _total(e)
    watch = Watch(e)
    drift = 0.0
    duration = 0.01 if quick else 0.03
    for _ in range(int(round(duration / e.dt / watch.stride))):
        watch.run(watch.stride)
        now = e.positions()[:, [0, 2]]
        step = now - last
        step -= L * np.round(step / L)
        unwrapped += step
        last = now
        drift = max(drift, abs(_total(e) - e0) / e0)
    v1 = e.velocities()
    momentum = float(np.abs((mass[:, None] * v1).sum(0) - p0).max() / scale)
    crossings = np.abs(np.floor(unwrapped / L)).max(0)  # started inside [0, L): net crossings
    present = int(np.isfinite(e.positions()).all(1).sum())
    bound_e = energy_gain_bound(e)
    n = e.n
    e.close()
    tolerance = round_off()
    limits = {"overlap": None,
              "speed": Limit(travel, 1.0, "half the skin per step", "one step's travel below half the skin"),
              "energy": Limit(drift, bound_e, "E_0", "omega dt")}
    checks = {"momentum": Limit(momentum, tolerance, "sum m |v|", "round-off of the precision"),
              "spheres lost": Limit(float(n - present), 0.0, "", "every sphere finite and in the box"),
              "crossings in x": Limit(float(crossings[0]), 2.0, "", "the fastest sphere crosses x = L_x", lower=True),
              "crossings in z": Limit(float(crossings[1]), 2.0, "", "the fastest sphere crosses z = L_z", lower=True)}
    return judge(name, what, limits, watch.steps, watch.seconds,
                 {"momentum_drift": momentum, "spheres": n, "max_speed": watch.max_speed}, checks)


def overlapping_cluster(n_side=4, d=4e-3, spacing=0.85, contact_time=4e-3, tc_over_dt=20.0, seed=5):
    """(engine, E_el at t = 0 [J]): a cubic cluster of spheres of diameters
    uniform in [0.95 d, 1.05 d] at ``spacing`` d: neighbours overlap by
    1.0 - spacing -+ 0.05 d, so 10-20 % of d, in a periodic box 15 d wide."""
    rng = np.random.default_rng(seed)
    L, ly = 15 * d, 150 * d
    idx = np.array([(i, j, k) for i in range(n_side) for j in range(n_side) for k in range(n_side)], float)
    pos = (idx - (n_side - 1) / 2) * spacing * d + np.array([L / 2, ly / 2, L / 2])
    radius = 0.5 * d * rng.uniform(0.95, 1.05, len(pos))
    p = ParticleArrays(pos, radius, np.zeros(len(pos), int))
    e = Engine(p, Box(L, ly, L), ContactModel(contact_time, 0.8, 0.4), dt=contact_time / tc_over_dt,
               effects=Effects(gravity=False, friction=True, rotation=True, kinematic=False))
    return e, float(energy_parts(e)[2])


def initial_overlaps(name, what, quick: bool):
    """The cluster relaxed over 30 contact times (quick: 15)."""
    e, e_el = overlapping_cluster()
    p = e.particles()
    m = e.density * 4.0 / 3.0 * np.pi * p.radius ** 3
    d = 2.0 * p.radius
    first = e.max_overlap() / d.min()
    margin = 1.0 + energy_gain_bound(e)
    v_bound = math.sqrt(2.0 * e_el * margin / m.min())
    k_min = 0.5 * m.min() * float(e.state.kn_per_mass.to_numpy().min())
    overlap_bound = math.sqrt(2.0 * e_el * margin / k_min)
    watch = Watch(e)
    watch.run(int(round((15 if quick else 30) * e.contact.shortest_contact_time / e.dt)), energy=True)
    last = e.max_overlap() / d.min()
    gain_bound = energy_gain_bound(e)
    e.close()
    d_s = float(d.min())
    limits = {"overlap": Limit(watch.max_overlap / d_s, overlap_bound / d_s, "d_min",
                               "sqrt(2 E_el (1 + omega dt) / k_min)"),
              "speed": Limit(watch.max_speed / v_bound, 1.0, f"sqrt(2 E_el (1 + omega dt) / m_min) = {v_bound:.3g} m/s",
                             "all the stored energy in the lightest sphere"),
              "energy": Limit(watch.energy_gain, gain_bound, "largest E_kin + E_el", "omega dt")}
    return judge(name, what, limits, watch.steps, watch.seconds,
                 {"initial_overlap_over_d_min": first, "final_overlap_over_d_min": last, "E_el": e_el,
                  "max_speed": watch.max_speed})


F32_UNIT = 2.0 ** -24
"""Unit round-off of f32 (half its machine epsilon)."""


def f32_ulp(x: float) -> float:
    """Spacing of f32 numbers at ``x``: what an f32 coordinate resolves there."""
    return float(np.spacing(np.float32(x)))


def far_domain(name, what, quick: bool, length: float = 10.0, contact_time: float = 0.5e-3):
    """A 10 m long periodic box (run in f32 by the matrix): a sphere resting
    on a frozen wall sphere at z = L_z - 0.5 mm, and two spheres colliding
    head-on across z = L_z.

    Positions are f64 whatever the precision (only velocities, forces and
    the contact history are f32), so at z = 10 m a coordinate is resolved to
    ``10 m * 2^-53`` = 1e-15 m, and an overlap is computed in f64 before it
    is narrowed to f32 (relative round-off 6e-8). In f32 coordinates the
    spacing there would be 9.5e-7 m, four times the resting overlap
    ``zeta = g / (k_n / m) = 2.5e-7 m`` of t_c = 0.5 ms. Bounds: the resting
    overlap equals ``g / (k_n / m)`` (the wall counts as infinitely heavy) to
    64 f32 round-offs (the products k_n zeta and m g and their difference, plus
    the ring-down left after 100 contact times, ``exp(-gamma_n t) = 3e-10``),
    measured with the radii as the engine stores them: radii are in the
    running precision, and in f32 a 2 mm radius is off by up to 1.2e-10 m,
    0.05 % of this overlap, the same anywhere in the box (against the nominal
    radii the resting overlap is off by 3.6e-4, measured);
    the collision restitutes epsilon within one step of the dashpot's
    attraction, ``2 gamma_n dt`` relative (``bladeseg validate``'s bound)."""
    from bladeseg import kinds as K
    from bladeseg.studies.validate_impacts import restitution_tolerance
    eps, tc_over_dt = 0.8, 20.0
    dt = contact_time / tc_over_dt
    r_w, r = 1.1e-3, 2e-3
    z_rest = length - 5e-4
    speed = 0.5
    gap = 10.37 * 2 * speed * dt
    z_a = length - r - gap / 2                  # sphere a ends below L_z, b starts across it
    pos = [[0.01, r_w, z_rest], [0.01, 2 * r_w + r, z_rest],
           [0.01, 0.04, z_a], [0.01, 0.04, (z_a + 2 * r + gap) % length]]
    p = ParticleArrays(pos, [r_w, r, r, r], [K.WALL, K.SMALL, K.SMALL, K.SMALL],
                       [[0, 0, 0], [0, 0, 0], [0, 0, speed], [0, 0, -speed]])
    model = ContactModel(contact_time, eps, 0.4)
    e = Engine(p, Box(0.02, 0.05, length), model, dt=dt,
               effects=Effects(gravity=True, friction=True, rotation=True, kinematic=True))
    watch = Watch(e)
    watch.run(int(round(100 * contact_time / dt)))
    x, v = e.positions(), e.velocities()
    stored = e.particles().radius  # in the running precision: an f32 radius of 2 mm is off by up to 1.2e-10 m
    resting = stored[0] + stored[1] - float(np.linalg.norm(e.box.minimum_image(x[1] - x[0])))
    e_time = e.time
    e.close()
    analytic = 9.8 / model.tables()[0][0, 0]
    restitution = float(v[2, 2] - v[3, 2]) / (-2 * speed)
    peak = 2 * speed / math.sqrt(model.tables()[0][0, 0])
    limits = {"overlap": Limit(watch.max_overlap / (2 * r), peak / (2 * r), "d_S",
                               "undamped peak of the collision, 2 v / omega"),
              "speed": Limit(watch.max_speed / speed, math.hypot(1.0, 9.8 * e_time / speed) * (1 + 64 * F32_UNIT),
                             "the colliding speed", "a collision gives no speed; gravity adds g t downwards"),
              "energy": Limit(abs(restitution - eps) / eps, restitution_tolerance(eps, 1.0 / tc_over_dt), "epsilon",
                              "restitution to one step of attraction, 2 gamma_n dt")}
    checks = {"resting overlap error": Limit(abs(resting / analytic - 1.0), 64 * F32_UNIT, "g / (k_n / m)",
                                             "64 f32 round-offs")}
    return judge(name, what, limits, watch.steps, watch.seconds,
                 {"resting_overlap": resting, "analytic_overlap": analytic, "restitution": restitution,
                  "f32_spacing_at_L": f32_ulp(length), "f32_spacing_over_overlap": f32_ulp(length) / analytic,
                  "f64_spacing_at_L": float(np.spacing(length))}, checks)
