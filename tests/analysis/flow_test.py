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
