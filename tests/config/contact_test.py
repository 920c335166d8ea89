"""The pure contact laws of kernels/contact.py, on two particles, against
hand-computed values."""
import math

import numpy as np
import pytest
import taichi as ti

from bladeseg.contact import ContactModel, damping_rate, stiffness_per_mass
from bladeseg.kernels import contact as C

vec3 = ti.types.vector(3, ti.f64)


@ti.kernel
def _normal(overlap: ti.f64, vn: ti.f64, kn: ti.f64, gn: ti.f64, m: ti.f64, clamp: ti.template()) -> ti.f64:
    return C.normal_force(overlap, vn, kn, gn, m, clamp)


@ti.kernel
def _rotate(beta: vec3, n: vec3) -> vec3:
    return C.rotate_history(beta, n)


@ti.kernel
def _tangential(beta: vec3, vt: vec3, dt: ti.f64, kt: ti.f64, gt: ti.f64, m: ti.f64, mu: ti.f64,
                fn: ti.f64) -> ti.types.vector(6, ti.f64):
    f, b = C.tangential_force(beta, vt, dt, kt, gt, m, mu, fn)
    return ti.Vector([f[0], f[1], f[2], b[0], b[1], b[2]])


@ti.kernel
def _relvel(vi: vec3, vj: vec3, wi: vec3, wj: vec3, ri: ti.f64, rj: ti.f64, n: vec3) -> vec3:
    return C.surface_relative_velocity(vi, vj, wi, wj, ri, rj, n)


def test_coefficients_give_tc_and_restitution():
    tc, eps = 0.5e-3, 0.8
    g = damping_rate(tc, eps)
    omega_d = math.sqrt(stiffness_per_mass(tc, eps) - g * g)
    assert math.pi / omega_d == pytest.approx(tc, rel=1e-12)
    assert math.exp(-g * math.pi / omega_d) == pytest.approx(eps, rel=1e-12)


def test_normal_force_is_not_clamped_unless_asked():
    # separating fast with a small overlap: spring < damping -> attractive
    f = _normal(1e-7, -1.0, 1e4, 400.0, 1e-4, False)
    assert f == pytest.approx(1e4 * 1e-7 + 2 * 400 * 1e-4 * 1.0, rel=1e-12)  # approaching: repulsive
    f = _normal(1e-7, 1.0, 1e4, 400.0, 1e-4, False)
    assert f == pytest.approx(1e-3 - 0.08, rel=1e-12) and f < 0
    assert _normal(1e-7, 1.0, 1e4, 400.0, 1e-4, True) == 0.0


def test_rotate_history_keeps_length_in_tangent_plane():
    beta = np.array([1e-6, 2e-6, -0.5e-6])
    n = np.array([0.0, 1.0, 0.0])
    out = np.array(_rotate(beta, n))
    assert abs(out @ n) < 1e-20
    assert np.linalg.norm(out) == pytest.approx(np.linalg.norm(beta), rel=1e-12)
    assert np.allclose(out / np.linalg.norm(out), np.array([1, 0, -0.5]) / np.linalg.norm([1, 0, -0.5]))


def test_tangential_sticks_below_and_slides_at_the_coulomb_limit():
    kt, gt, m, dt = 1e3, 100.0, 1e-4, 1e-5
    vt = np.array([0.01, 0.0, 0.0])
    beta = np.array([1e-7, 0.0, 0.0])
    out = np.array(_tangential(beta, vt, dt, kt, gt, m, 0.4, 1.0))
    stretched = beta + vt * dt
    trial = -kt * stretched - 2 * gt * m * vt
    assert np.allclose(out[:3], trial, rtol=1e-12)          # |trial| < mu fn: sticks
    assert np.allclose(out[3:], stretched, rtol=1e-12)
    out = np.array(_tangential(beta, vt, dt, kt, gt, m, 0.4, 1e-5))  # tiny normal force: slides
    f, b = out[:3], out[3:]
    assert np.linalg.norm(f) == pytest.approx(0.4e-5, rel=1e-12)
    assert np.allclose(f / np.linalg.norm(f), trial / np.linalg.norm(trial))
    assert np.allclose(-kt * b - 2 * gt * m * vt, f, rtol=1e-10, atol=1e-18)  # spring agrees with the cone


def test_relative_velocity_includes_surface_rotation():
    # sphere i above j (n = +y), i spinning about x: surface point at -R n moves with w x (-R n)
    w = np.array([10.0, 0, 0])
    v = np.array(_relvel([0, 0, 0], [0, 0, 0], w, [0, 0, 0], 0.002, 0.002, [0, 1.0, 0]))
    expected = np.cross(w, -0.002 * np.array([0, 1.0, 0]))
    assert np.allclose(v, expected, rtol=1e-12)


def _distinct_pair_model():
    """A model whose every kind pair has its own t_c and epsilon (0.3 .. 0.9)."""
    from bladeseg import kinds as K
    model = ContactModel()
    pairs = [(a, b) for a in range(K.N_KINDS) for b in range(a, K.N_KINDS)]
    for n, (a, b) in enumerate(pairs):
        model.contact_time_of[K.NAMES[a], K.NAMES[b]] = 0.4e-3 + 0.05e-3 * n
        model.restitution_of[K.NAMES[a], K.NAMES[b]] = 0.3 + 0.6 * n / (len(pairs) - 1)
    return model


@pytest.mark.physics
def test_stiffness_table_matches_the_formula_for_every_pair():
    """k_n / m_eff = (pi / t_c)^2 + (ln eps / t_c)^2 and gamma_n = -ln eps / t_c
    (spec section 2: the damped oscillator m_eff zeta'' + 2 gamma_n m_eff zeta' +
    k_n zeta = 0 then has half-period t_c and restitution eps), written here
    independently of bladeseg, to round-off, for all kind pairs; the scene's
    copy (stiffness_per_mass, damping_rate) agrees too."""
    from bladeseg import kinds as K
    model = _distinct_pair_model()
    kn, gamma, _ = model.tables()
    for a in range(K.N_KINDS):
        for b in range(K.N_KINDS):
            tc = model.contact_time_of.values[a, b]
            eps = model.restitution_of.values[a, b]
            expected = (math.pi / tc) ** 2 + (math.log(eps) / tc) ** 2
            assert kn[a, b] == pytest.approx(expected, rel=1e-14), (a, b)
            assert gamma[a, b] == pytest.approx(-math.log(eps) / tc, rel=1e-14), (a, b)
            assert stiffness_per_mass(tc, eps) == pytest.approx(expected, rel=1e-14)
            assert damping_rate(tc, eps) == pytest.approx(-math.log(eps) / tc, rel=1e-14)


@pytest.mark.physics
def test_engine_holds_the_pair_tables_the_kernels_read(tolerance):
    """The fields the force kernel indexes (kn_per_mass[k_i, k_j], gamma_n[k_i, k_j])
    hold the formula's values for every pair; f32 fields round them to 2^-24."""
    from bladeseg import kinds as K
    from bladeseg.engine import Engine
    from bladeseg.particles import ParticleArrays
    from bladeseg.space import Box
    model = _distinct_pair_model()
    p = ParticleArrays([[0.01, 0.01, 0.01], [0.03, 0.01, 0.03]], [2e-3, 4e-3], [K.SMALL, K.LARGE])
    e = Engine(p, Box(0.05, 0.05, 0.05), model, dt=1e-5)
    kn_field, gamma_field = e.state.kn_per_mass.to_numpy(), e.state.gamma_n.to_numpy()
    e.close()
    tc, eps = model.contact_time_of.values, model.restitution_of.values
    rel = tolerance(f64=1e-14, f32=1e-7)
    assert np.allclose(kn_field, (np.pi / tc) ** 2 + (np.log(eps) / tc) ** 2, rtol=rel, atol=0)
    assert np.allclose(gamma_field, -np.log(eps) / tc, rtol=rel, atol=0)


def test_pair_tables_are_symmetric_and_validated():
    model = ContactModel()
    model.friction_of["large", "wall"] = 0.5
    kn, gn, mu = model.tables()
    assert mu[1, 2] == mu[2, 1] == 0.5 and mu[0, 0] == 0.4
    assert np.allclose(kn, kn.T) and np.allclose(gn, gn.T)
    for bad in (dict(contact_time=0.0), dict(contact_time=-1.0), dict(restitution=0.0),
                dict(restitution=1.2), dict(friction=-0.1), dict(contact_time=float("nan"))):
        with pytest.raises(ValueError):
            ContactModel(**bad)
