"""Rotation coupling: free spinning spheres colliding with friction.

Both cases run the pair through the neighbour rows, where one sphere owns
the pair (its spin enters the relative velocity as w_i, the other's as w_j,
and the other receives the partner torque): each case says who owns what.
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
from bladeseg.studies.validate_core import Check, collision_impulses, flag, pair_owner

DENSITY = 2500.0
EFFECTS = Effects(gravity=False, friction=True, rotation=True, kinematic=False)


def _mass(r):
    return DENSITY * 4.0 / 3.0 * math.pi * np.asarray(r, float) ** 3


def _gap_for_phase(closing_speed, dt, phase=0.37):
    return (10 + phase) * closing_speed * dt


def angular_momentum(contact_time=0.5e-3, restitution=0.8, friction=0.4, tc_over_dt=50.0):
    """Two free spheres (R = 2 and 3 mm) with unequal spins about all three axes
    collide obliquely (impact parameter 0.4 (R_i + R_j)) and slide. Angular
    momentum about a fixed point P, L = sum I w + (x - P) x m v, is conserved
    by the physics; the model's torques -R_i n x f_t and -R_j n x f_t act at
    the two surfaces, which are |x_i - x_j| - (R_i + R_j) = -zeta apart, so
    dL/dt = -zeta n x f_t exactly (symplectic Euler keeps this step by step:
    r_{n+1} x v_{n+1} - r_n x v_n = r_n x dv). Hence
      |dL| <= zeta_max mu sum |f_n| dt ~ zeta_max mu J_n,
    and the check allows twice that (the attractive end of the contact adds
    0.9 % to sum |f_n| dt at eps = 0.8; the normal turns a little during
    contact). A wrong sign of the partner torque would leave 2 R_j |J_t|,
    2 R_j / zeta_max (30-45) times more."""
    r = np.array([2e-3, 3e-3])
    dt = contact_time / tc_over_dt
    closing = 1.0
    b = 0.4 * r.sum()  # impact parameter along x
    approach = math.sqrt(r.sum() ** 2 - b * b)
    gap = _gap_for_phase(closing, dt)
    c = np.array([0.05, 0.05, 0.05])
    pos = np.array([c - [b / 2, 0, (approach + gap) / 2], c + [b / 2, 0, (approach + gap) / 2]])
    # closing along z, a sideways 0.1 m/s along y, spins of thousands of rad/s
    # (surface speeds of several m/s: the contact slides throughout)
    vel = np.array([[0.0, 0.05, closing / 2], [0.0, -0.05, -closing / 2]])
    spin = np.array([[3000.0, -2000.0, 1500.0], [-1000.0, 2500.0, 4000.0]])
    p = ParticleArrays(pos, r, [K.SMALL, K.LARGE], vel, spin)
    model = ContactModel(contact_time, restitution, friction)
    e = Engine(p, Box(0.1, 0.1, 0.1), model, dt=dt, effects=EFFECTS, density=DENSITY)
    m = _mass(r)
    inertia = 0.4 * m * r ** 2
    point = np.array([0.03, 0.07, 0.04])

    def momentum():
        x, v, w = e.positions(), e.velocities(), e.angular_velocities()
        return (inertia[:, None] * w).sum(0) + np.cross(x - point, m[:, None] * v).sum(0)

    l0 = momentum()
    v0 = e.velocities()
    zeta_max, n_contact = 0.0, None
    for _ in range(int(round(3 * contact_time / dt)) + 20):
        e.step()
        x = e.positions()
        d = x[0] - x[1]
        zeta = r.sum() - np.linalg.norm(d)
        if zeta > zeta_max:
            zeta_max, n_contact = zeta, d / np.linalg.norm(d)
    dl = np.linalg.norm(momentum() - l0)
    dp = m[0] * (e.velocities()[0] - v0[0])
    e.close()
    name = "angular momentum, oblique sliding impact of spinning spheres"
    if n_contact is None:
        return [flag(name, "spheres met", False)]
    j_n = abs(dp @ n_contact)
    j_t = np.linalg.norm(dp - (dp @ n_contact) * n_contact)
    bound = zeta_max * friction * j_n
    return [Check(name, "|dL| / (zeta_max mu J_n)", 0.0, dl / bound, 2.0, absolute=True),
            flag(name, "the contact slid: J_t > mu J_n / 2", j_t > 0.5 * friction * j_n)]


def spin_transfer(contact_time=0.5e-3, restitution=0.8, friction=0.4, tc_over_dt=50.0,
                  spin=3000.0, closing=0.1):
    """A sphere spinning at ``spin`` about x meets, head-on along z, an equal
    sphere without spin; the surfaces slide throughout (R w = 6 m/s against the
    7 J_t / m = 0.25 m/s that friction can take away), so the tangential
    impulse is J_t = mu integral |f_n| dt of the analytic collision
    (:func:`collision_impulses`), along u = w_s x n (n from the spinner s to the
    other sphere o):
      dv_o = J_t u / m,  dv_s = -J_t u / m  (tangential parts),
      dw_o = -R n x J_t u / I,  dw_s = -R n x J_t u / I.
    Run twice in one engine: the spinner owning the pair (its spin is w_i) and
    the spinner as the partner (its spin is w_j, and it gets the partner torque).
    Tolerance dt/t_c: the first-order contact detection error of the normal
    impulse (module docstring of validate_impacts); the normal turns by about
    0.2 % of a radian during contact."""
    r = 2e-3
    dt = contact_time / tc_over_dt
    gap = _gap_for_phase(closing, dt)
    w = np.array([spin, 0.0, 0.0])
    # pair A at x = 0.025: tag 0 spins and owns the pair (lower z, listed first);
    # pair B at x = 0.075: tag 3 spins and is the partner of tag 2
    zlo, zhi = 0.05 - r - gap / 2, 0.05 + r + gap / 2
    pos = [[0.025, 0.05, zlo], [0.025, 0.05, zhi], [0.075, 0.05, zlo], [0.075, 0.05, zhi]]
    vel = [[0, 0, closing / 2], [0, 0, -closing / 2]] * 2
    spins = [w, [0, 0, 0], [0, 0, 0], w]
    p = ParticleArrays(pos, [r] * 4, [K.SMALL] * 4, vel, spins)
    model = ContactModel(contact_time, restitution, friction)
    e = Engine(p, Box(0.1, 0.1, 0.1), model, dt=dt, effects=EFFECTS, density=DENSITY)
    owners = (pair_owner(e, 0, 1), pair_owner(e, 2, 3))
    v0, w0 = e.velocities(), e.angular_velocities()
    e.step(int(round(3 * contact_time / dt)) + 20)
    dv, dw = e.velocities() - v0, e.angular_velocities() - w0
    e.close()
    m = float(_mass(r))
    inertia = 0.4 * m * r * r
    _, abs_impulse, _ = collision_impulses(contact_time, restitution, closing, m / 2)
    checks = []
    for (s, o), owner, role in (((0, 1), owners[0], "owns the pair"), ((3, 2), owners[1], "is the partner")):
        name = f"spin transfer, spinner {role}"
        n = np.asarray(pos[o]) - np.asarray(pos[s])
        n /= np.linalg.norm(n)
        u = np.cross(w, n)
        u /= np.linalg.norm(u)
        jt = friction * abs_impulse * u

        def tangential(x):
            return x - (x @ n) * n

        expected = {"tangential dv of the other sphere": (tangential(dv[o]), jt / m),
                    "tangential dv of the spinner": (tangential(dv[s]), -jt / m),
                    "dw of the other sphere": (dw[o], -r * np.cross(n, jt) / inertia),
                    "dw of the spinner": (dw[s], -r * np.cross(n, jt) / inertia)}
        checks.append(flag(name, "ownership as intended", owner == (s if role == "owns the pair" else o)))
        for quantity, (got, want) in expected.items():
            err = np.linalg.norm(got - want) / np.linalg.norm(want)
            checks.append(Check(name, quantity + ": |measured - analytic| / |analytic|", 0.0, float(err),
                                1.0 / tc_over_dt, absolute=True))
    return checks
