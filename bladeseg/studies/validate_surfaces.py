"""A sphere on a locally flat surface: the top of a frozen sphere 1000x larger,
so the general particle-particle code path is what is tested (curvature
effect < 0.05 %). Sliding, rolling, inclines and the tangential spring.
"""
from __future__ import annotations

import math

import numpy as np

from bladeseg import kinds as K
from bladeseg.contact import TANGENTIAL_RATIO, ContactModel, stiffness_per_mass
from bladeseg.effects import Effects
from bladeseg.engine import Engine
from bladeseg.particles import ParticleArrays
from bladeseg.space import Box
from bladeseg.studies.validate_core import G, Check, collision_impulses, extrema, zero_crossings


def on_boulder(radius=2e-3, boulder_ratio=1000.0, gravity_dir=(0, -1, 0), friction=0.4,
               velocity=(0, 0, 0), contact_time=0.5e-3, restitution=0.8, tc_over_dt=50.0):
    """A free sphere (tag 1) resting on top of a frozen sphere (tag 0)
    ``boulder_ratio`` times larger, at its static overlap under gravity."""
    big = radius * boulder_ratio
    kn_m = stiffness_per_mass(contact_time, restitution)
    g = np.asarray(gravity_dir, float) * G
    sink = -g[1] / kn_m  # static overlap under the normal load
    L = 2.2 * (big + radius) * 1.05
    pos = [[L / 2, big, L / 2], [L / 2, 2 * big + radius - sink, L / 2]]
    p = ParticleArrays(pos, [big, radius], [K.WALL, K.SMALL], [[0, 0, 0], list(velocity)])
    model = ContactModel(contact_time, restitution, friction=friction)
    return Engine(p, Box(L, 2 * big + 20 * radius, L), model, dt=contact_time / tc_over_dt,
                  effects=Effects(gravity=True, friction=True, rotation=True, kinematic=True),
                  gravity=g, skin=0.3 * radius)


def slide_to_roll(v0=0.1, friction=0.4, tc_over_dt=50.0, tolerance=0.01):
    """Sphere launched sliding without spin: slips until t* = 2 v0 / (7 mu g),
    then rolls at 5/7 v0 (Coulomb friction, uniform sphere)."""
    r = 2e-3
    e = on_boulder(radius=r, friction=friction, velocity=(0, 0, v0), tc_over_dt=tc_over_dt)
    t_star = 2 * v0 / (7 * friction * G)
    t, slip, vz = [0.0], [v0], [v0]
    while e.time < 1.5 * t_star:
        e.step()
        v = e.velocities()[1]
        w = e.angular_velocities()[1]
        t.append(e.time)
        slip.append(v[2] - r * w[0])  # contact-point velocity along z for a floor below
        vz.append(v[2])
    e.close()
    t, slip, vz = map(np.array, (t, slip, vz))
    cross = zero_crossings(t, slip - 1e-12)
    t_end = cross[0] if cross else math.nan
    v_end = float(np.interp(t_end, t, vz)) if cross else math.nan
    name = "slide to roll"
    return [Check(name, "slip time / t*", 1.0, t_end / t_star, tolerance),
            Check(name, "rolling speed / v0", 5 / 7, v_end / v0, tolerance)]


def incline(theta_deg: float, friction: float, tc_over_dt=50.0, tolerance=0.01, duration=0.03):
    """Sphere released on a surface tilted by theta (gravity tilted instead):
    rolls with 5/7 g sin(theta) when tan(theta) < 7/2 mu, else slides with
    g (sin(theta) - mu cos(theta))."""
    th = math.radians(theta_deg)
    e = on_boulder(friction=friction, gravity_dir=(0, -math.cos(th), math.sin(th)), tc_over_dt=tc_over_dt)
    rolls = math.tan(th) < 3.5 * friction
    expected = 5 / 7 * G * math.sin(th) if rolls else G * (math.sin(th) - friction * math.cos(th))
    t, vz = [], []
    while e.time < duration:
        e.step()
        t.append(e.time)
        vz.append(e.velocities()[1, 2])
    e.close()
    t, vz = np.array(t), np.array(vz)
    late = t > duration / 3  # past the tangential spring's loading transient
    accel = np.polyfit(t[late], vz[late], 1)[0]
    name = f"incline {theta_deg:g} deg, mu {friction:g} ({'rolling' if rolls else 'sliding'})"
    return [Check(name, "acceleration [m/s^2]", expected, accel, tolerance)]


def tangential_oscillation(kick_over_limit=0.2, contact_time=0.5e-3, restitution=0.8, friction=0.4,
                           tc_over_dt=50.0, half_periods=4):
    """A sphere stuck on the boulder, kicked sideways (v_z = v0, no spin) gently
    enough to stay in the stick regime, rocks on its tangential spring.

    The contact point's tangential displacement s = z - R theta (theta: rotation
    about x) is the spring's stretch. The friction force F = -k_t s - 2 gamma_t m s'
    (m_eff = m against a frozen sphere) drives m z'' = F and I theta'' = -R F, so
    s'' = F (1/m + R^2/I): the spring acts on the tangential mass
    m_t = m / (1 + m R^2 / I) = 2/7 m for a solid sphere (I = 2/5 m R^2). Then
      m_t s'' + 2 gamma_t m s' + k_t s = 0,
    and with k_t = 2/7 k_n = 2/7 m ((pi/t_c)^2 + gamma_n^2) and gamma_t = 2/7 gamma_n:
      s'' + 2 gamma_n s' + ((pi/t_c)^2 + gamma_n^2) s = 0,
    the normal contact's own oscillator: s crosses zero every t_c and each
    swing is epsilon times the one before. (With k_t = k_n the half-period would
    be 0.53 t_c; with gamma_t = gamma_n each swing would be 0.45 of the last.)

    Stick regime: the largest spring force, about k_t v0 / (pi/t_c) = 2/7 m (pi/t_c) v0,
    must stay below mu m g; v0 is ``kick_over_limit`` of the v0 where they are
    equal. The first swing's amplitude is that of the analytic oscillator,
    which a sliding contact (spring capped at mu m g / k_t) would not reach.
    Tolerances: the explicit dashpot's first-order error, |ln eps| dt / t_c
    (twice its expected size, gamma_n dt / 2), plus the spring's (pi dt / t_c)^2."""
    omega = math.pi / contact_time
    v0 = kick_over_limit * friction * G / (TANGENTIAL_RATIO * omega)
    e = on_boulder(friction=friction, velocity=(0, 0, v0), contact_time=contact_time,
                   restitution=restitution, tc_over_dt=tc_over_dt)
    steps = int(round((half_periods + 0.5) * tc_over_dt))
    t, s = [0.0], [0.0]
    for _ in range(steps):
        e.step()
        beta = e.contact_history().get((1, 0), np.zeros(3))
        t.append(e.time)
        s.append(beta[2])
    e.close()
    t, s = np.array(t), np.array(s)
    cross = zero_crossings(t, s)[1:]  # the first is s(0) = 0 itself
    half = float(np.mean(np.diff([0.0] + cross[:half_periods]))) if len(cross) >= half_periods else math.nan
    peaks = [a for _, a in extrema(t, s)][:half_periods]
    first_swing = collision_impulses(contact_time, restitution, v0, 1.0)[2]  # the oscillator's first peak
    ratio = float(np.exp(np.mean(np.diff(np.log(peaks))))) if len(peaks) >= 2 else math.nan
    dt_tc = 1.0 / tc_over_dt
    tol = abs(math.log(restitution)) * dt_tc + (math.pi * dt_tc) ** 2
    name = "tangential spring, stuck sphere kicked sideways"
    return [Check(name, "half-period of s / t_c", 1.0, half / contact_time, tol),
            Check(name, "swing ratio (epsilon)", restitution, ratio, tol),
            Check(name, "first swing of s [m] (a sliding contact would be capped)", first_swing,
                  peaks[0] if peaks else math.nan, tol)]
