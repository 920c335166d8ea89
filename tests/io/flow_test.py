"""flow/ files: written and read back exactly, absent files read as None."""
import math

import numpy as np
import pytest

from bladeseg.io import flow as F

SCALARS = {"h_b": 0.018, "v_b": 0.4, "h": 0.0456, "L_z": 0.228, "d_S": 0.004, "d_mean": 0.006}


def test_absent_files_read_as_none(tmp_path):
    for reader in (F.read_velocity_field, F.read_trajectories, F.read_bump, F.read_layer, F.read_mean_speed,
                   F.read_displacement):
        assert reader(tmp_path) is None


def test_npz_round_trip_keeps_arrays_and_scalars(tmp_path):
    v = np.arange(6.0).reshape(2, 3) / 7.0
    F.write_npz(tmp_path, F.VELOCITY_FIELD, {"v_z": v, "passes": np.array([3, 4])}, SCALARS)
    got = F.read_velocity_field(tmp_path)
    assert np.array_equal(got["v_z"], v) and list(got["passes"]) == [3, 4]
    assert all(float(got[k]) == SCALARS[k] for k in F.SCALARS)


def test_npz_without_the_scalars_is_refused(tmp_path):
    with pytest.raises(ValueError, match="scalars"):
        F.write_npz(tmp_path, F.BUMP_NPZ, {}, {"h_b": 1.0})


def test_csv_round_trip_is_exact_and_nan_is_empty(tmp_path):
    rows = [{"pass": 1, "mean_speed_over_vb": 1 / 3, "z_rel_min": -0.1, "z_rel_max": 0.1, "samples": 57},
            {"pass": 2, "mean_speed_over_vb": math.nan, "z_rel_min": -0.1, "z_rel_max": 0.1, "samples": 0}]
    F.write_csv(tmp_path, F.MEAN_SPEED, F.MEAN_SPEED_COLUMNS, rows)
    got = F.read_mean_speed(tmp_path)
    assert got["pass"].dtype == np.int64 and list(got["samples"]) == [57, 0]
    assert got["mean_speed_over_vb"][0] == 1 / 3 and math.isnan(got["mean_speed_over_vb"][1])


def test_trajectories_are_read_by_pass(tmp_path):
    for n in (7, 5):
        F.write_npz(tmp_path, F.trajectory_name(n), {"t": np.arange(n)}, SCALARS)
    got = F.read_trajectories(tmp_path)
    assert list(got) == [5, 7] and len(got[7]["t"]) == 7
    assert F.trajectory_pass("trajectories_pass0012.npz") == 12 and F.trajectory_pass("x.npz") is None


def test_bump_reader_joins_the_table(tmp_path):
    F.write_npz(tmp_path, F.BUMP_NPZ, {"passes": np.array([0, 1]), "level": np.array([0.04, 0.041])}, SCALARS)
    F.write_csv(tmp_path, F.BUMP_CSV, F.BUMP_COLUMNS,
                [{"pass": p, "bump_height": 0.01 * p, "bump_z_rel": 0.02, "level": lv}
                 for p, lv in ((0, 0.04), (1, 0.041))])
    got = F.read_bump(tmp_path)
    assert list(got["bump_height"]) == [0.0, 0.01] and list(got["passes"]) == [0, 1]
