"""Helpers shared by the test modules (one home for each): the tiny scene the
run tests use, and the comparison of two metric series."""
import functools
import math

import numpy as np

from bladeseg import kinds as K
from bladeseg import config as S
from bladeseg.contact import ContactModel
from bladeseg.particles import ParticleArrays
from bladeseg.space import Box
from bladeseg.io.metrics import TIMING_COLUMNS

TIMING = set(TIMING_COLUMNS)


@functools.lru_cache(maxsize=None)
def validation_checks(case: str) -> tuple:
    """The checks of validation case ``case`` in this session's runtime, computed
    once per session: the per-case test and the f32-against-f64 comparison read
    the same run instead of simulating each case twice."""
    from bladeseg.studies import validate as V
    return tuple(V.CASES[case]())


def tiny_scene(*overrides):
    """The ``tiny`` preset with ``overrides`` (its own box height: not a multiple
    of the neighbour cutoff, the case the y-cell sizing must get right)."""
    return S.preset("tiny").with_overrides(list(overrides))


def same_metrics(a, b):
    """Assert two metric series are identical in every non-timing column (NaN == NaN)."""
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        for key in ra:
            if key in TIMING:
                continue
            va, vb = ra[key], rb[key]
            if isinstance(va, float) and math.isnan(va):
                assert isinstance(vb, float) and math.isnan(vb), key
            else:
                assert va == vb, (ra["pass"], key, va, vb)


def fake_run_dir(path, passes=6, flow=True):
    """A run directory written with the repo's own writers, without a
    simulation, for the figures: the ``tiny`` scene, ``metrics.csv`` with the
    exact series Y_CM(N) = 0.05 + 0.7 (1 - exp(-N / 2.5)), ``fit.json``,
    ``profiles.npz`` and (``flow``) every ``flow/`` file with known content.
    Returns the inputs written (``scene``, ``N``, ``Y``, ``y``, ``c_large``,
    ``field``, ``tracks``, ``bump``, ``layer``, ``speed``)."""
    from pathlib import Path

    import numpy as np
    from bladeseg.io import flow as F
    from bladeseg.io.metrics import METRICS, MetricsFile
    from bladeseg.io.profiles import ProfileSeries
    from bladeseg.sim.outputs import refit

    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    scene = S.preset("tiny")
    scene.to_toml(path / "scene.toml")
    N = np.arange(passes + 1)
    Y = 0.05 + 0.7 * (1.0 - np.exp(-N / 2.5))
    metrics = MetricsFile(path)
    metrics.start()
    for n, value in zip(N, Y):
        row = {m.name: (0 if m.type is int else math.nan if m.type is float else "") for m in METRICS}
        row.update({"pass": int(n), "segregation_index": float(value)})
        metrics.append(row)
    refit(path)
    n_y, n_z = 5, 8
    series = ProfileSeries(n_y, 4e-3, n_z, scene.L_z)
    y = (np.arange(n_y) + 0.5) * 4e-3
    c_large = np.array([0.5 + (y / y[-1] - 0.5) * 0.8 * (1 - np.exp(-n / 2.5)) for n in N])
    for n, c in zip(N, c_large):
        series.append({"pass": int(n), "c_large": c, "solid_volume": np.ones(n_y), "surface_height": np.ones(n_z),
                       "z_centres": None, "blade_z": 0.0, "region_z_min": 0.0, "region_z_max": 0.01})
    series.save(path)
    out = {"scene": scene, "N": N, "Y": Y, "y": y, "c_large": c_large}
    if not flow:
        return out
    scalars = {"h_b": scene.h_b, "v_b": scene.blade.speed, "h": scene.h, "L_z": scene.L_z, "d_S": 4e-3,
               "d_mean": 6e-3}
    # velocity field: a rigid rotation about (0, h_b) at omega = v_b / h_b; two empty cells
    z_rel = (np.arange(-6, 6) + 0.5) * 4e-3
    yc = (np.arange(5) + 0.5) * 4e-3
    omega = scene.blade.speed / scene.h_b
    v_z = -omega * (yc[:, None] - scene.h_b) * np.ones_like(z_rel)[None, :]
    v_y = omega * z_rel[None, :] * np.ones_like(yc)[:, None]
    count = np.full(v_z.shape, 7)
    count[0, 0] = count[4, 11] = 0
    for v in (v_z, v_y):
        v[count == 0] = np.nan
    F.write_npz(path, F.VELOCITY_FIELD, {"z_rel": z_rel, "y": yc, "v_z": v_z, "v_y": v_y, "v_x": 0.0 * v_z,
                                        "count": count, "windows": 9, "passes": np.array([2]),
                                        "window_seconds": 0.1}, scalars)
    speed = 0.1 + 0.01 * N[1:]
    F.write_csv(path, F.MEAN_SPEED, F.MEAN_SPEED_COLUMNS,
                [{"pass": int(n), "mean_speed_over_vb": float(s), "z_rel_min": -1.55 * scene.h,
                  "z_rel_max": 1.55 * scene.h, "samples": 100} for n, s in zip(N[1:], speed)])
    # trajectories of pass 2: six tracers (2 species x 3 bands); tracer 5 crosses z = L_z (unwrapped)
    t = np.linspace(0.0, 1.0, 21)
    bands = np.array([[0.877, 0.885], [0.614, 0.622], [0.177, 0.185]])
    z0 = np.array([0.01, 0.02, 0.03, 0.04, 0.05, scene.L_z - 0.002])
    y0 = bands[[0, 0, 1, 1, 2, 2], 0] * scene.h
    z = z0[None, :] + 0.01 * np.sin(np.pi * t)[:, None] + 0.004 * t[:, None]
    yy = y0[None, :] + 0.002 * np.sin(np.pi * t)[:, None] * np.array([1, -1, 1, -1, 1, -1])[None, :]
    tracks = {"t": t, "z": z, "y": yy, "particle": np.arange(6) + 100, "species": np.array([0, 1, 0, 1, 0, 1]),
              "band": np.array([0, 0, 1, 1, 2, 2]), "bands": bands, "z0": z0, "y0": y0}
    F.write_npz(path, F.trajectory_name(2), tracks, scalars)
    # the bump: a Gaussian above the blade growing with N
    bz = (np.arange(-10, 10) + 0.5) * 2e-3
    level = np.full(N.size, 0.9 * scene.h)
    height = level[:, None] + 0.3 * scene.h_b * (1 + 0.2 * N[:, None]) * np.exp(-(bz[None, :] / 4e-3) ** 2)
    F.write_npz(path, F.BUMP_NPZ, {"passes": N, "z_rel": bz, "height": height, "level": level}, scalars)
    bump_height = height.max(axis=1) - level
    F.write_csv(path, F.BUMP_CSV, F.BUMP_COLUMNS, [{"pass": int(n), "bump_height": float(b), "bump_z_rel": 1e-3,
                                                    "level": float(lv)} for n, b, lv in zip(N, bump_height, level)])
    # the layer: a sinusoid of wavelength L_z / 2 growing with N
    lz = (np.arange(16) + 0.5) * scene.L_z / 16
    thickness = 4e-3 + 1e-3 * (N[:, None] / N[-1]) * np.sin(4 * np.pi * lz[None, :] / scene.L_z)
    blade_z = np.mod(0.003 * N, scene.L_z)
    F.write_npz(path, F.LAYER_NPZ, {"passes": N, "z": lz, "blade_z": blade_z, "thickness": thickness}, scalars)
    F.write_csv(path, F.LAYER_CSV, F.LAYER_COLUMNS,
                [{"pass": int(n), "mean_thickness": 4e-3, "wavelength": scene.L_z / 2, "amplitude": 1e-3 * n / N[-1]}
                 for n in N])
    out.update(field={"z_rel": z_rel, "y": yc, "v_z": v_z, "v_y": v_y, "count": count}, speed=speed,
               tracks=tracks, bump={"z_rel": bz, "height": height, "level": level, "bump_height": bump_height},
               layer={"z": lz, "thickness": thickness, "blade_z": blade_z})
    return out


# a pile of free spheres over a floor of frozen ones (the engine's unit tests)
SOFT = ContactModel(contact_time=2e-3, restitution=0.8, friction=0.4)


def small_pile(n_side=4, seed=0, jitter=0.3):
    rng = np.random.default_rng(seed)
    r = 2e-3
    s = 2.05 * r
    L = 6 * s
    idx = np.array([(i, j, k) for i in range(n_side) for j in range(n_side) for k in range(n_side)], float)
    pos = (idx + 0.5) * s + rng.uniform(-jitter, jitter, idx.shape) * 0.02 * r
    pos[:, 1] += 2 * r
    rad = r * rng.uniform(0.9, 1.0, len(pos))
    kind = np.where(rng.random(len(pos)) < 0.5, K.SMALL, K.LARGE)
    # a floor of frozen spheres
    fx, fz = np.meshgrid((np.arange(12) + 0.5) * L / 12, (np.arange(12) + 0.5) * L / 12)
    floor = np.stack([fx.ravel(), np.full(fx.size, 1e-3), fz.ravel()], 1)
    p = ParticleArrays(np.vstack([pos, floor]), np.concatenate([rad, np.full(len(floor), 1e-3)]),
                       np.concatenate([kind, np.full(len(floor), K.WALL)]))
    return p, Box(L, 0.1, L)
