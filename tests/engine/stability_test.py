"""Hard cases stay numerically stable: no NaN, bounded energy, bounded overlap.

Scenes are small and contacts softened wherever stiffness is not the point.
Bounds: the kinetic energy may never exceed what the particles could gain
from their initial kinetic energy, gravity over the box height and the blade's
push (a generous multiple), and overlaps stay a small fraction of the
smallest diameter. Piles must also lose their energy: without dissipation the
potential energy released by the fall would stay split between kinetic and
elastic energy, the kinetic part of the order of half its peak, so a final
kinetic energy below 5 % of the peak (DISSIPATED) shows that the dampers
work (measured 3e-4 and 7e-3 of the peak).
"""
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from bladeseg import kinds as K
from bladeseg.sim import settle as prepare
from bladeseg import config as S
from bladeseg.contact import ContactModel
from bladeseg.effects import Effects
from bladeseg.engine import Engine
from bladeseg.particles import ParticleArrays
from bladeseg.space import Box


DISSIPATED = 0.05


def run_checked(e: Engine, steps: int, chunks: int = 20):
    """Step in chunks; return (max kinetic energy, max overlap) seen."""
    ke_max, ov_max = e.kinetic_energy(), e.max_overlap()
    for _ in range(chunks):
        e.step(max(1, steps // chunks))
        assert np.all(np.isfinite(e.positions())) and np.all(np.isfinite(e.velocities()))
        ke_max = max(ke_max, e.kinetic_energy())
        ov_max = max(ov_max, e.max_overlap())
    return ke_max, ov_max


def impact_overlap_bound(e: Engine, tc: float):
    """Largest overlap of a linear spring-dashpot collision at the free-fall speed
    from the box top, v t_c / pi (the undamped peak), with 50 % margin for
    several partners loading one contact."""
    return 1.5 * np.sqrt(2 * 9.8 * e.box.ly) * tc / np.pi


def potential_scale(p: ParticleArrays, e: Engine):
    free = ~p.is_kinematic
    m = e.density * 4 / 3 * np.pi * p.radius[free] ** 3
    return float((m * 9.8 * e.box.ly).sum())


def column(n_side=4, layers=10, d=4e-3, ratio=1.0, seed=0, gap=1.05):
    """A loose column of spheres on a wall of frozen 2.2 mm spheres."""
    rng = np.random.default_rng(seed)
    s = gap * d * max(1.0, ratio)
    L = n_side * s
    nw = int(L / 2.2e-3)
    wx, wz = np.meshgrid((np.arange(nw) + 0.5) * L / nw, (np.arange(nw) + 0.5) * L / nw)
    wall = np.stack([wx.ravel(), np.full(wx.size, 1.1e-3), wz.ravel()], 1)
    idx = np.array([(i, j, k) for j in range(layers) for i in range(n_side) for k in range(n_side)], float)
    pos = (idx + 0.5) * s
    pos[:, 1] += 2.2e-3
    pos += rng.uniform(-0.02, 0.02, pos.shape) * d
    rad = np.full(len(pos), d / 2) * rng.uniform(0.95, 1.0, len(pos))
    kind = np.full(len(pos), K.SMALL)
    if ratio > 1.0:  # one large sphere per layer, the rest small
        big = np.arange(0, len(pos), n_side * n_side)
        rad[big] = ratio * d / 2 * 0.98
        kind[big] = K.LARGE
    ly = pos[:, 1].max() + 6 * d * max(1, ratio)
    return ParticleArrays(np.vstack([pos, wall]), np.concatenate([rad, np.full(len(wall), 1.1e-3)]),
                          np.concatenate([kind, np.full(len(wall), K.WALL)])), Box(L, ly, L)


@pytest.mark.physics
def test_large_time_step_tc_over_10():
    p, box = column()
    model = ContactModel(contact_time=2e-3)
    e = Engine(p, box, model, dt=2e-3 / 10)
    ke, ov = run_checked(e, 3000)
    assert ke < potential_scale(p, e)
    assert ov < impact_overlap_bound(e, 2e-3)
    assert e.kinetic_energy() < DISSIPATED * ke  # damping works at t_c/10
    # and the pile is at rest: less kinetic energy per sphere than lifting one
    # by the overlap its own weight makes on a small-small contact (m g delta_1,
    # k_n / m_eff = (pi/t_c)^2 + gamma_n^2, m_eff = m/2, epsilon = 0.8)
    m = e.density * np.pi / 6 * 4e-3 ** 3
    delta_1 = 9.8 / (((np.pi / 2e-3) ** 2 + (np.log(0.8) / 2e-3) ** 2) / 2)
    assert e.kinetic_energy() / (~p.is_kinematic).sum() < m * 9.8 * delta_1
    e.close()


def test_size_ratio_five():
    p, box = column(n_side=5, layers=6, d=2e-3, ratio=5.0)
    e = Engine(p, box, ContactModel(contact_time=2e-3), dt=2e-3 / 20)
    ke, ov = run_checked(e, 8000)
    assert ke < potential_scale(p, e)
    assert ov < impact_overlap_bound(e, 2e-3)
    assert e.kinetic_energy() < DISSIPATED * ke
    assert e.stats.capacity_growths == 0 or e.rows.capacity > 16
    e.close()


@pytest.mark.physics
def test_deep_bed_overburden():
    # 16.3 d_L = 130 mm of 4 mm spheres over a small footprint
    layers = int(np.ceil(16.3 * 8e-3 / (1.05 * 4e-3)))
    p, box = column(n_side=3, layers=layers, gap=1.05)
    tc = 1e-3
    e = Engine(p, box, ContactModel(contact_time=tc), dt=tc / 25)
    ke, ov = run_checked(e, 8000)
    assert ke < potential_scale(p, e)
    assert ov < impact_overlap_bound(e, tc)
    # settled: a column of `layers` spheres on few contacts, overlap ~ layers m g / k_n
    kn_over_m = (np.pi / tc) ** 2
    assert e.max_overlap() < 3 * layers * 9.8 / kn_over_m
    e.close()


def test_fast_blade_one_metre_per_second():
    # particles the blade throws reach (2 v_b)^2 / 2g = 0.2 m: give them headroom
    sc = S.preset("tiny").with_overrides(["blade.speed=1.0", "domain.headroom=0.3",
                                          "contact.contact_time=1e-3", "numerics.tc_over_dt=25"])
    e = prepare.make_engine(sc)
    e.step(int(0.2 / e.dt))  # let the grid fall in
    e.set_blade_velocity((0, 0, 1.0))
    p = e.particles()
    ke, ov = run_checked(e, int(0.3 / e.dt))
    free = ~p.is_kinematic
    m = e.density * 4 / 3 * np.pi * p.radius[free] ** 3
    # blade-driven bound: every particle at a few times the blade speed, plus gravity
    assert ke < 0.5 * m.sum() * (3 * 1.0) ** 2 + potential_scale(p, e)
    # a collision at twice the blade speed peaks at 2 v_b t_c / pi
    assert ov < 1.5 * 2 * 1.0 * 1e-3 / np.pi
    e.close()


@pytest.mark.physics
def test_fast_periodic_crossing(tolerance):
    rng = np.random.default_rng(3)
    n = 60
    L = 0.03
    pos = np.column_stack([rng.uniform(0, L, n), np.full(n, 0.5) + rng.uniform(-2e-3, 2e-3, n),
                           rng.uniform(0, L, n)])
    # no initial overlaps: keep a sparse random subset
    keep = []
    for i in range(n):
        if all(np.linalg.norm(Box(L, 1, L).minimum_image(pos[i] - pos[j])) > 4.2e-3 for j in keep):
            keep.append(i)
    pos = pos[keep]
    vel = np.column_stack([rng.normal(0, 3, len(pos)), np.zeros(len(pos)), rng.normal(5, 2, len(pos))])
    p = ParticleArrays(pos, np.full(len(pos), 2e-3), np.zeros(len(pos), int), vel)
    tc = 1e-3
    e = Engine(p, Box(L, 1.0, L), ContactModel(contact_time=tc), dt=tc / 20,
               effects=Effects(gravity=False, kinematic=False))
    m = e.density * 4 / 3 * np.pi * (2e-3) ** 3
    p0 = m * e.velocities().sum(0)
    ke0 = e.kinetic_energy()
    ke, ov = run_checked(e, 2000)
    # dissipative collisions never add energy (beyond the round-off of the
    # velocities: relative 1e-16 per step in f64, 6e-8 in f32, over 2000 steps)
    assert ke <= ke0 * (1 + tolerance(1e-9, 1e-4))
    assert ov < 0.2 * 4e-3
    # pair forces act on both partners with opposite signs, exactly: momentum
    # changes only by the round-off of each velocity update, a random walk of
    # at most eps sqrt(steps) relative (5e-15 in f64, 2.7e-6 in f32 for 2000
    # steps; measured 1e-17 and 1e-8)
    drift = np.abs(m * e.velocities().sum(0) - p0).max() / (m * np.abs(vel).sum())
    assert drift < tolerance(1e-12, 3e-6), drift
    e.close()


F32_SCRIPT = textwrap.dedent("""
    import json, numpy as np
    from bladeseg import runtime
    runtime.init(precision="f32", threads=1)
    from bladeseg.contact import ContactModel, stiffness_per_mass
    from bladeseg.engine import Engine
    from bladeseg.particles import ParticleArrays
    from bladeseg.space import Box
    L = 0.85
    tc = 0.5e-3
    sink = 9.8 / stiffness_per_mass(tc, 0.8)       # resting overlap on an infinitely heavy sphere
    r, rw = 2e-3, 1.1e-3
    z = L - 3e-3                                    # far from the origin: an f32 coordinate resolves ~6e-8 m
    pos = [[0.005, rw, z], [0.005, 2 * rw + r - sink, z], [0.02, 0.03, 0.4]]
    p = ParticleArrays(pos, [rw, r, rw], [2, 0, 3])
    e = Engine(p, Box(0.03, 0.05, L), ContactModel(tc), dt=tc / 50, blade_velocity=(0, 0, 0.1))
    e.step(4000)
    x = e.positions()
    overlap = rw + r - np.linalg.norm(x[1] - x[0])
    blade_err = abs(x[2, 2] - (0.4 + 0.1 * 4000 * tc / 50))
    print(json.dumps(dict(overlap=float(overlap), expected=float(sink), blade_err=float(blade_err),
                          finite=bool(np.isfinite(x).all()), ke=e.kinetic_energy())))
""")


def test_f32_in_a_long_domain_keeps_overlaps_resolved():
    out = subprocess.run([sys.executable, "-c", F32_SCRIPT], capture_output=True, text=True,
                         env=dict(os.environ), timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["finite"]
    # the static overlap (~4e-8 m, below an f32 coordinate's resolution at z = 0.85 m)
    # is reproduced within 1 %
    assert r["overlap"] == pytest.approx(r["expected"], rel=0.01)
    assert r["blade_err"] < 1e-12
