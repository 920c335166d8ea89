"""Head-on collisions against the analytic linear spring-dashpot collision:
the contact lasts t_c and restitutes epsilon.

Discretisation errors of symplectic Euler, each first order in dt/t_c:
  * the explicit dashpot shortens every contact by about gamma_n dt / 2,
    i.e. ``|ln eps| / 2 * dt / t_c`` relative (0.22 % at eps = 0.8, 1.2 % at
    eps = 0.3 for t_c/dt = 50), whatever the phase; the spring adds
    (pi dt / t_c)^2 / 24, ten times less. Duration tolerance: twice the first
    term plus (pi dt / t_c)^2, :func:`duration_tolerance`.
  * contact detection: the force is switched on and off at step boundaries.
    The duration is measured from the overlap's interpolated zero crossings,
    which the positions give exactly; the restitution is not: at separation
    the force is the dashpot's attraction 2 gamma_n m_eff eps v, and keeping
    it a step too long or too short changes the rebound by up to
    2 gamma_n dt = ``2 |ln eps| dt / t_c`` relative (0.9 % at eps = 0.8, 4.8 %
    at eps = 0.3). Which way depends on where in a step the contact ends, so
    on where it begins (its *phase*). Restitution tolerance: that bound,
    :func:`restitution_tolerance`.
Both errors halve with each halving of dt. The named-phase cases at
eps = 0.8 (phase 0.37) keep a tighter 0.5 %.
"""
from __future__ import annotations

import math

import numpy as np

from bladeseg import kinds as K
from bladeseg.contact import ContactModel
from bladeseg.effects import Effects
from bladeseg.engine import Engine
from bladeseg.particles import ParticleArrays
from bladeseg.space import Box
from bladeseg.studies.validate_core import Check, zero_crossings

def duration_tolerance(restitution: float, dt_over_tc: float) -> float:
    """Twice the dashpot's first-order shortening plus the spring's second-order term."""
    return abs(math.log(restitution)) * dt_over_tc + (math.pi * dt_over_tc) ** 2


def restitution_tolerance(restitution: float, dt_over_tc: float) -> float:
    """One step of the attraction at separation: 2 gamma_n dt, relative."""
    return 2.0 * abs(math.log(restitution)) * dt_over_tc


JUST_AFTER_BOUNDARY = 1e-3
"""Phase of "a contact beginning on a step boundary": exactly 0 leaves the sign of
the first overlap to round-off; just after it the force starts a whole step late."""


def measure_impacts(model: ContactModel, dt: float, pairs, periods: float = 3.0):
    """(duration / t_c, restitution) of independent head-on collisions in one engine.

    ``pairs``: (r1, r2, kind1, kind2, phase, speed) each; sphere 1 moves at +speed
    along z, sphere 2 at -speed (at rest if it is a frozen wall sphere). The gap
    is chosen so that the contact begins ``phase`` of a step after a step
    boundary; pairs sit 5 cm apart in x, too far to meet. The run lasts
    ``periods`` of the longest contact time after the contacts begin. No
    gravity, no friction, no rotation. t_c and epsilon of each pair are the
    model's entries for its kinds."""
    spacing, L = 0.05, 0.1
    lx = spacing * len(pairs)
    pos, rad, kind, vel, closing = [], [], [], [], []
    for n, (r1, r2, k1, k2, phase, speed) in enumerate(pairs):
        wall = k2 >= K.FIRST_KINEMATIC
        c = speed if wall else 2 * speed
        gap = (10 + phase) * c * dt
        x = spacing * (n + 0.5)
        pos += [[x, L / 2, L / 2 - r1 - gap / 2], [x, L / 2, L / 2 + r2 + gap / 2]]
        rad += [r1, r2]
        kind += [k1, k2]
        vel += [[0, 0, speed], [0, 0, 0 if wall else -speed]]
        closing.append(c)
    kinematic = any(k >= K.FIRST_KINEMATIC for k in kind)
    p = ParticleArrays(pos, rad, kind, vel)
    e = Engine(p, Box(lx, L, L), model, dt=dt,
               effects=Effects(gravity=False, friction=False, rotation=False, kinematic=kinematic))
    t_c = float(model.contact_time_of.values.max())
    steps = int(round(periods * t_c / dt)) + 20
    r = np.array(rad)
    a, b = np.arange(0, 2 * len(pairs), 2), np.arange(1, 2 * len(pairs), 2)

    def overlaps():
        x = e.positions()
        return r[a] + r[b] - np.linalg.norm(x[b] - x[a], axis=1)

    t, ov = [0.0], [overlaps()]
    for _ in range(steps):
        e.step()
        t.append(e.time)
        ov.append(overlaps())
    v_after = e.velocities()
    e.close()
    t, ov = np.array(t), np.array(ov)
    out = []
    for n, (r1, r2, k1, k2, phase, speed) in enumerate(pairs):
        cross = zero_crossings(t, ov[:, n])
        tc_pair = model.contact_time_of.values[k1, k2]
        duration = cross[1] - cross[0] if len(cross) >= 2 else math.nan
        out.append((duration / tc_pair, float(v_after[b[n], 2] - v_after[a[n], 2]) / closing[n]))
    return out


def measure_impact(model: ContactModel, dt: float, radius_ratio: float = 1.0, onto_wall: bool = False,
                   speed: float = 0.5, phase: float = 0.37, periods: float = 3.0):
    """(duration / t_c, restitution) of one head-on collision of small spheres
    (:func:`measure_impacts`); with ``onto_wall`` a free 4 mm sphere strikes a
    frozen 2.2 mm wall sphere."""
    r1 = 2e-3
    pair = (r1, 1.1e-3, K.SMALL, K.WALL) if onto_wall else (r1, r1 * radius_ratio, K.SMALL, K.SMALL)
    return measure_impacts(model, dt, [pair + (phase, speed)], periods)[0]


def impact(radius_ratio: float = 1.0, onto_wall: bool = False, contact_time: float = 0.5e-3,
           restitution: float = 0.8, tc_over_dt: float = 50.0, speed: float = 0.5,
           phase: float = 0.37, tolerance: float = 0.005):
    """Head-on collision (see :func:`measure_impact`): the contact lasts t_c and
    restitutes epsilon."""
    model = ContactModel(contact_time, restitution, friction=0.0)
    duration, measured = measure_impact(model, contact_time / tc_over_dt, radius_ratio, onto_wall,
                                        speed, phase)
    name = "sphere on wall sphere" if onto_wall else f"head-on, radius ratio {radius_ratio:g}"
    return [Check(name, "contact duration / t_c", 1.0, duration, tolerance),
            Check(name, "restitution", restitution, measured, tolerance)]


def damped_impacts(tc_over_dt: float = 50.0):
    """epsilon = 0.3, where the gamma_n^2 term of k_n = m_eff ((pi/t_c)^2 + gamma_n^2)
    matters (without it the contact lasts 8 % longer and restitutes 0.27), at
    phase 0.37 and just after a step boundary; tolerances from the first-order
    errors of the module docstring (2.4 % duration, 4.8 % restitution at t_c/50)."""
    eps, tc = 0.3, 0.5e-3
    model = ContactModel(tc, eps, friction=0.0)
    phases = (0.37, JUST_AFTER_BOUNDARY)
    r = 2e-3
    got = measure_impacts(model, tc / tc_over_dt, [(r, r, K.SMALL, K.SMALL, ph, 0.5) for ph in phases])
    checks = []
    for ph, (duration, restitution) in zip(phases, got):
        name = f"head-on, eps {eps:g}, phase {ph:g}"
        checks += [Check(name, "contact duration / t_c", 1.0, duration, duration_tolerance(eps, 1 / tc_over_dt)),
                   Check(name, "restitution", eps, restitution, restitution_tolerance(eps, 1 / tc_over_dt))]
    return checks


def phase_scan(restitutions=(0.8, 0.3), tc_over_dt: float = 50.0, phases: int = 10):
    """Worst duration and restitution errors over ``phases`` evenly spread contact
    phases (the first just after a step boundary), for each epsilon; one engine
    holds every pair (kinds small and large carry the two epsilons). The note
    says at which phase each worst value was found."""
    tc = 0.5e-3
    model = ContactModel(tc, restitutions[0], friction=0.0)
    kinds = (K.SMALL, K.LARGE)[:len(restitutions)]
    for k, eps in zip(kinds, restitutions):
        model.restitution_of[K.NAMES[k], K.NAMES[k]] = eps
    grid = [JUST_AFTER_BOUNDARY] + [n / phases for n in range(1, phases)]
    r = 2e-3
    pairs = [(r, r, k, k, ph, 0.5) for k in kinds for ph in grid]
    got = np.array(measure_impacts(model, tc / tc_over_dt, pairs)).reshape(len(kinds), len(grid), 2)
    checks = []
    for n, eps in enumerate(restitutions):
        name = f"head-on, eps {eps:g}, worst of {phases} phases, t_c/dt = {tc_over_dt:g}"
        limits = (("contact duration / t_c", 1.0, duration_tolerance(eps, 1 / tc_over_dt)),
                  ("restitution", eps, restitution_tolerance(eps, 1 / tc_over_dt)))
        for col, (quantity, expected, tol) in enumerate(limits):
            values = got[n, :, col]
            worst = int(np.argmax(np.abs(values / expected - 1)))
            checks.append(Check(name, quantity, expected, float(values[worst]), tol,
                                note=f"phase {grid[worst]:.3g}"))
    return checks
