"""Blade-frame velocity field, mean speed, tracers and trajectories with exact answers."""
import numpy as np
import pytest

from bladeseg import analysis as A
from bladeseg import kinds as K

MM = 1e-3
Y_WALL = 0.013  # arbitrary wall-top height


# ----------------------------------------------------------------------------- velocity field, speed, trajectories

def test_velocity_field_returns_uniform_velocity_exactly():
    L_z, y_max = 0.2, 0.04
    field = A.BladeFrameVelocityField(L_z, y_max, cell=4 * MM, window=0.1, y_wall_top=Y_WALL)
    rng = np.random.default_rng(0)
    v0 = np.array([0.5, -0.25, 0.125])  # dyadic: sums and means are exact
    n_inside = 0
    for step in range(25):
        t = 0.02 * step
        p = np.column_stack([rng.uniform(0, 0.05, 300), Y_WALL + rng.uniform(-0.005, 0.05, 300),
                             rng.uniform(-0.1, 0.3, 300)])
        k = np.where(np.arange(300) < 280, K.SMALL, K.WALL).astype(np.int32)
        h = p[:, 1] - Y_WALL
        n_inside += int(np.count_nonzero((k != K.WALL) & (h >= 0) & (h < y_max)))
        field.add(p, np.tile(v0, (300, 1)), k, blade_z=(0.1 * t) % L_z, t=t)
    z_edges, y_edges, v, counts, windows = field.result()
    assert v.shape == (50, 10, 3) and counts.shape == (50, 10)
    np.testing.assert_allclose(z_edges, np.linspace(-0.1, 0.1, 51), atol=1e-15)
    np.testing.assert_allclose(y_edges, np.linspace(0, 0.04, 11), atol=1e-15)
    seen = counts > 0
    assert seen.all()
    assert np.array_equal(v[seen], np.tile(v0, (seen.sum(), 1)))
    assert counts.sum() == n_inside
    assert windows.max() == 5  # 25 samples 0.02 s apart in 0.1 s windows


def test_velocity_field_bins_in_blade_frame_and_averages_windows_equally():
    L_z = 0.2
    field = A.BladeFrameVelocityField(L_z, 0.02, cell=4 * MM, window=0.1)
    k = np.array([K.LARGE], dtype=np.int32)
    # One particle kept 6 mm ahead of the moving blade, 2 mm up; it crosses z = L_z.
    samples = [(0.00, 1.0), (0.11, 0.0), (0.15, 0.0)]  # (t, v_z): window 0 once, window 1 twice
    for t, vz in samples:
        blade_z = (0.19 + 0.1 * t) % L_z
        p = np.array([[0.0, 2 * MM, (blade_z + 6 * MM) % L_z]])
        field.add(p, np.array([[0.0, 0.0, vz]]), k, blade_z, t)
    z_edges, y_edges, v, counts, windows = field.result()
    iz = int(np.searchsorted(z_edges, 6 * MM, side="right") - 1)
    assert counts[iz, 0] == 3 and windows[iz, 0] == 2
    assert v[iz, 0, 2] == 0.5  # (1 + 0)/2 windows, not 1/3 samples
    assert np.isnan(v[counts == 0]).all()
    with pytest.raises(ValueError, match="backwards"):
        field.add(p, np.zeros((1, 3)), k, 0.0, 0.0)


def test_mean_speed_window_wraps():
    L_z, h, v_b = 0.4, 0.04, 0.1
    blade_z = 0.39
    # Window 3.1 h = 0.124 m: |z - blade| <= 0.062.
    p = np.array([[0, 0.01, 0.38], [0, 0.03, 0.02], [0, 0.01, 0.2], [0, 0.0, 0.39]])
    v = np.array([[0.03, 0, 0.04], [0, 0.02, 0], [1, 1, 1], [9, 9, 9]])
    k = np.array([K.SMALL, K.LARGE, K.SMALL, K.BLADE], dtype=np.int32)
    assert A.mean_speed(p, v, k, blade_z, L_z, h, v_b) == pytest.approx((0.05 + 0.02) / 2 / v_b, rel=1e-12)
    acc = A.MeanSpeedAccumulator(L_z, h, v_b)
    acc.add(p, v, k, blade_z)
    acc.add(p, 2 * v, k, blade_z)
    assert acc.n_samples == 2 and acc.value() == pytest.approx(1.5 * 0.035 / v_b, rel=1e-12)


def test_tracer_selection_and_unwrapped_trajectories():
    L_z, h, h_b = 0.3, 0.05, 0.01
    p = np.array([[0, Y_WALL + 0.044, 0.295],   # y0/h = 0.88, 5 mm behind z = 0 -> 15 mm ahead of blade at 0.28
                  [0, Y_WALL + 0.044, 0.010],   # 30 mm ahead
                  [0, Y_WALL + 0.044, 0.270],   # behind the blade
                  [0, Y_WALL + 0.030, 0.295]])  # wrong band
    k = np.array([K.LARGE, K.LARGE, K.LARGE, K.LARGE], dtype=np.int32)
    idx = A.select_tracers(p, k, Y_WALL, h, band=(0.877, 0.885), z_window=(0.0, 0.04), blade_z=0.28, L_z=L_z,
                           species="large")
    assert idx.tolist() == [0, 1]
    assert A.select_tracers(p, k, Y_WALL, h, (0.877, 0.885), (0.0, 0.04), 0.28, L_z, "small").size == 0
    with pytest.raises(ValueError):
        A.select_tracers(p, k, Y_WALL, h, (0, 1), (0, 1), 0.28, L_z, "wall")
    # Particle 0 crosses z = L_z going +z, then comes back.
    z0 = [0.298, 0.299, 0.0005, 0.0015, 0.299]
    y0 = [0.05, 0.051, 0.052, 0.051, 0.05]
    traj = np.zeros((5, 4, 3))
    traj[:, :, 2] = 0.1
    traj[:, :, 1] = 0.03
    traj[:, 0, 2], traj[:, 0, 1] = z0, y0
    dz, dy = A.trajectory_displacements(traj, [0, 2], L_z, h_b)
    np.testing.assert_allclose(dz[:, 0], np.array([0, 1, 2.5, 3.5, 1]) * MM / h_b, atol=1e-9)
    np.testing.assert_allclose(dy[:, 0], np.array([0, 1, 2, 1, 0]) * MM / h_b, atol=1e-9)
    np.testing.assert_array_equal(dz[:, 1], 0.0)


# ---------------------------------------------------------------- exact answers of prescribed motions

def rigid_bed(L_z, cell, n_y, v_b):
    """One particle at every cell centre of a blade-frame grid, and a blade at z = 0."""
    n_z = int(round(L_z / cell))
    iz, iy = np.meshgrid(np.arange(n_z), np.arange(n_y), indexing="ij")
    p = np.stack([np.full(iz.size, 1e-3), (iy.ravel() + 0.5) * cell, (iz.ravel() + 0.5) * cell], axis=1)
    return p, np.full(len(p), K.SMALL)


def test_rigid_motion_with_the_blade_gives_the_exact_blade_frame_field():
    """The whole bed translates with the blade at v_b (z advected, wrapped): in the
    blade frame every particle keeps its cell, so every cell's lab-frame mean is
    exactly (0, 0, v_b) and holds one sample per snapshot; 0.1 s windows over
    0.35 s of samples every 0.0125 s: 28 samples in 4 windows (the last one partial)."""
    L_z, cell, v_b, dt = 0.064, 0.004, 0.25, 0.0125
    p0, kind = rigid_bed(L_z, cell, 3, v_b)
    acc = A.BladeFrameVelocityField(L_z, y_max=3 * cell, cell=cell, window=0.1)
    v = np.tile([0.0, 0.0, v_b], (len(p0), 1))
    for k in range(28):
        t = k * dt
        p = p0.copy()
        p[:, 2] = (p0[:, 2] + v_b * t) % L_z
        acc.add(p, v, kind, blade_z=(v_b * t) % L_z, t=t)
    r = acc.result()
    assert r.velocity.shape == (16, 3, 3)
    np.testing.assert_array_equal(r.counts, 28)
    np.testing.assert_array_equal(r.windows, 4)
    np.testing.assert_allclose(r.velocity[..., 2], v_b, rtol=1e-15)
    np.testing.assert_array_equal(r.velocity[..., :2], 0.0)
    assert acc.windows == 4


def test_rigid_rotation_in_the_blade_frame_gives_each_cell_its_prescribed_velocity():
    """Particles fixed in the blade frame at cell centres (z_rel, y) carry the
    velocity of a rigid rotation about the point (z_rel, y) = (0, 0) at rate
    omega: v_z = -omega y, v_y = omega z_rel. Each cell's mean is that value at
    its centre, exactly, whatever the blade position."""
    L_z, cell, omega = 0.032, 0.004, 3.0
    p_rel, kind = rigid_bed(L_z, cell, 2, 0.0)
    z_rel = p_rel[:, 2] - 0.5 * L_z  # centres in [-L_z/2, L_z/2)
    y = p_rel[:, 1]
    v = np.stack([np.zeros_like(y), omega * z_rel, -omega * y], axis=1)
    acc = A.BladeFrameVelocityField(L_z, y_max=2 * cell, cell=cell, window=0.1)
    for k, blade_z in enumerate((0.0, 0.01, 0.031)):
        p = p_rel.copy()
        p[:, 2] = (blade_z + z_rel) % L_z
        acc.add(p, v, kind, blade_z=blade_z, t=0.05 * k)
    r = acc.result()
    zc = 0.5 * (r.z_edges[:-1] + r.z_edges[1:])
    yc = 0.5 * (r.y_edges[:-1] + r.y_edges[1:])
    np.testing.assert_allclose(r.velocity[..., 1], omega * zc[:, None] * np.ones(2), atol=1e-15)
    np.testing.assert_allclose(r.velocity[..., 2], -omega * yc[None, :] * np.ones((8, 1)), atol=1e-15)


def test_velocity_field_state_round_trip_continues_bit_for_bit():
    """Saving the accumulators mid-way (as JSON, as a checkpoint does) and
    continuing from them gives exactly the uninterrupted result."""
    import json
    rng = np.random.default_rng(3)
    L_z = 0.04
    snaps = [(rng.uniform([0, 0, 0], [0.01, 0.012, L_z], (50, 3)), rng.normal(size=(50, 3)), rng.uniform(0, L_z))
             for _ in range(12)]
    kind = np.full(50, K.LARGE)

    def feed(acc, part, start):
        for k, (p, v, b) in enumerate(part, start=start):
            acc.add(p, v, kind, b, t=0.03 * k)

    whole = A.BladeFrameVelocityField(L_z, 0.012, cell=0.004, window=0.1)
    feed(whole, snaps, 0)
    first = A.BladeFrameVelocityField(L_z, 0.012, cell=0.004, window=0.1)
    feed(first, snaps[:5], 0)
    saved = json.loads(json.dumps(first.state()))
    second = A.BladeFrameVelocityField(L_z, 0.012, cell=0.004, window=0.1)
    second.load_state(saved)
    feed(second, snaps[5:], 5)
    a, b = whole.result(), second.result()
    np.testing.assert_array_equal(a.velocity, b.velocity)
    np.testing.assert_array_equal(a.counts, b.counts)


def test_end_segment_starts_the_windows_again_at_the_next_sample():
    """Two passes of 0.15 s each, 0.05 s apart: with a segment per pass each
    pass has 2 windows (0-0.1, 0.1-0.15), 4 in all; without, windows would
    straddle the passes."""
    acc = A.BladeFrameVelocityField(0.04, 0.008, cell=0.004, window=0.1)
    p = np.array([[0.0, 0.002, 0.01]])
    for start in (0.0, 0.2):
        for t in (0.0, 0.05, 0.12, 0.15):
            acc.add(p, [[0.0, 0.0, 1.0]], [K.SMALL], 0.0, start + t)
        acc.end_segment()
    assert acc.windows == 4
    assert acc.result().windows.max() == 4


def test_unwrap_periodic_recovers_a_trajectory_crossing_the_boundary_exactly():
    """z(t) = z0 + u t, seen wrapped into [0, L_z): unwrapping restores it
    exactly (dyadic numbers, so no rounding), forwards and backwards, across
    several periods, as long as each step is under L_z/2."""
    L_z = 0.25
    t = np.arange(40) * 0.125
    z0 = np.array([0.1875, 0.0625])
    u = np.array([0.5, -0.375])
    true = z0[None, :] + u[None, :] * t[:, None]
    got = A.unwrap_periodic(np.mod(true, L_z), L_z)
    np.testing.assert_array_equal(got - got[0], true - true[0])
    assert true[-1, 0] - true[0, 0] > 4 * L_z  # crossed the boundary several times


def test_band_tracers_pick_both_species_in_each_band():
    h, L_z = 0.04, 0.2
    p = np.array([[0, 0.9 * h, 0.05], [0, 0.9 * h, 0.06], [0, 0.2 * h, 0.05], [0, 0.9 * h, 0.15],
                  [0, 0.5 * h, 0.05]])
    kind = np.array([K.SMALL, K.LARGE, K.LARGE, K.SMALL, K.SMALL])
    particle, species, band = A.band_tracers(p, kind, 0.0, h, [(0.85, 0.95), (0.15, 0.25)], (0.0, 0.1), 0.0, L_z)
    assert particle.tolist() == [0, 1, 2] and species.tolist() == [0, 1, 1] and band.tolist() == [0, 0, 1]
