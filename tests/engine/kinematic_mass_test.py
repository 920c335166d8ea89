"""``contact.kinematic_mass``: a free sphere hitting a frozen wall sphere, with
the wall sphere counted as infinitely heavy (the default) or by its own mass.

From the spec's normal law f_n = k_n zeta - 2 gamma_n m_eff zeta' with
k_n = [(pi/t_c)^2 + gamma_n^2] m_eff and gamma_n = -ln(epsilon)/t_c, the free
sphere (mass m) against a wall sphere that never moves obeys

    m zeta'' = -k_n zeta - 2 gamma_n m_eff zeta'.

With a = m_eff / m this is a damped oscillator of natural frequency
w0^2 = a [(pi/t_c)^2 + gamma_n^2] and damping rate a gamma_n, so the contact
lasts T = pi / w_d with w_d = sqrt(w0^2 - (a gamma_n)^2) and the rebound speed
is exp(-a gamma_n T) times the impact speed. "infinite": m_eff = m, a = 1,
T = t_c and restitution epsilon. "sphere": m_eff = m m_w / (m + m_w),
a = m_w / (m + m_w), a longer and more elastic contact.
"""
import numpy as np
import pytest

from bladeseg import kinds as K
from bladeseg.contact import ContactModel
from bladeseg.effects import Effects
from bladeseg.engine import Engine
from bladeseg.particles import ParticleArrays
from bladeseg.space import Box

TC, EPS, V0 = 2e-3, 0.8, 0.5
R_FREE, R_WALL = 2e-3, 1.1e-3  # a small bed sphere on a wall sphere, as in the scene
DENSITY = 2500.0


def analytic(mass_ratio_term):
    """(duration, restitution) for a = m_eff / m."""
    a = mass_ratio_term
    gamma = -np.log(EPS) / TC
    w_d = np.sqrt(a * ((np.pi / TC) ** 2 + gamma ** 2) - (a * gamma) ** 2)
    duration = np.pi / w_d
    return duration, np.exp(-a * gamma * duration)


def impact(kinematic_mass, steps_per_tc=200):
    """Duration (interpolated zero crossings of the overlap) and restitution
    of a head-on impact at V0 on a frozen wall sphere, gravity off."""
    dt = TC / steps_per_tc
    gap = 10.37 * V0 * dt  # contact starts 0.37 of a step after a step boundary
    x, z = 0.01, 0.01
    pos = [[x, R_WALL, z], [x, 2 * R_WALL + R_FREE + gap, z]]
    p = ParticleArrays(pos, [R_WALL, R_FREE], [K.WALL, K.SMALL], [[0, 0, 0], [0, -V0, 0]])
    model = ContactModel(contact_time=TC, restitution=EPS, friction=0.4, kinematic_mass=kinematic_mass)
    e = Engine(p, Box(0.02, 0.02, 0.02), model, dt=dt, density=DENSITY, effects=Effects(gravity=False))
    overlaps = []
    for _ in range(10 * steps_per_tc):
        e.step(1)
        xs = e.positions()
        overlaps.append(R_WALL + R_FREE - np.linalg.norm(xs[1] - xs[0]))
        if overlaps[-1] < 0 < max(overlaps):
            break
    ov = np.array(overlaps)
    inside = np.nonzero(ov > 0)[0]
    first, last = inside[0], inside[-1]
    start = first - ov[first] / (ov[first] - ov[first - 1])  # in steps
    end = last + ov[last] / (ov[last] - ov[last + 1])
    v_out = e.velocities()[1]
    assert np.all(e.positions()[0] == pos[0])  # the wall sphere stayed frozen
    e.close()
    return (end - start) * dt, v_out[1] / V0


@pytest.mark.physics
@pytest.mark.parametrize("kinematic_mass", ["infinite", "sphere"])
def test_impact_on_a_frozen_wall_sphere_follows_its_effective_mass(kinematic_mass):
    m = DENSITY * 4 / 3 * np.pi * R_FREE ** 3
    m_w = DENSITY * 4 / 3 * np.pi * R_WALL ** 3
    a = 1.0 if kinematic_mass == "infinite" else m_w / (m + m_w)
    duration, restitution = analytic(a)
    measured_duration, measured_restitution = impact(kinematic_mass)
    # symplectic Euler: the error is first order in dt / T; in the worst step
    # phase it is 0.77 % at t_c/50 (docs/validation.md), so 0.19 % at t_c/200
    assert measured_duration == pytest.approx(duration, rel=0.003)
    assert measured_restitution == pytest.approx(restitution, rel=0.003)


def test_the_two_choices_differ_as_docs_accuracy_states():
    """docs/accuracy.md: own-mass wall spheres make a small sphere's impact on
    the wall nearly elastic, restitution 15 % off epsilon and the contact 160 %
    longer (4 mm sphere on a 2.2 mm wall sphere, equal densities)."""
    m, m_w = R_FREE ** 3, R_WALL ** 3
    duration, restitution = analytic(m_w / (m + m_w))
    assert round(restitution / EPS - 1, 2) == 0.15
    assert round((duration / TC - 1) * 100, -1) == 160
