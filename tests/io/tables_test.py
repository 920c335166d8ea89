"""Tables for notebooks: metrics as a DataFrame, profiles and flow files as
xarray Datasets with named dimensions and units; a clear error without the extra."""
import math
import sys

import numpy as np
import pytest

from bladeseg.errors import UsageError
from bladeseg.io import flow as F
from bladeseg.io import tables as T
from bladeseg.io.metrics import COLUMN_NAMES, MetricsFile
from bladeseg.io.profiles import ProfileSeries

SCALARS = {"h_b": 0.018, "v_b": 0.4, "h": 0.0456, "L_z": 0.228, "d_S": 0.004, "d_mean": 0.006}


def metrics_row(n):
    row = {name: 0.0 for name in COLUMN_NAMES}
    row.update({"pass": n, "step": 100 * n, "n_large": 3, "n_small": 5, "segregation_index": 0.1 * n,
                "region_method": "window", "region_rule": "blade window, every record", "region_note": ""})
    return row


def test_without_the_extra_a_usage_error_names_it(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas raises ImportError
    monkeypatch.setitem(sys.modules, "xarray", None)
    with pytest.raises(UsageError, match=r"pandas.*pip install -e '\.\[tables\]'"):
        T.metrics_frame(tmp_path)
    with pytest.raises(UsageError, match=r"xarray.*tables"):
        T.flow_dataset(tmp_path)


def test_metrics_frame_is_indexed_by_pass_with_units(tmp_path):
    pytest.importorskip("pandas", reason="the tables extra (pandas) is not installed")
    f = MetricsFile(tmp_path)
    f.start()
    for n in range(3):
        f.append(metrics_row(n))
    frame = T.metrics_frame(tmp_path)
    assert list(frame.index) == [0, 1, 2] and frame.index.name == "N"
    assert list(frame["segregation_index"]) == [0.0, 0.1, 0.2]
    assert frame.attrs["units"]["time"] == "s" and frame.attrs["units"]["blade_z"] == "m"
    assert set(COLUMN_NAMES) <= set(frame.columns)


def test_profiles_dataset_has_named_dimensions_and_units(tmp_path):
    pytest.importorskip("xarray", reason="the tables extra (xarray) is not installed")
    s = ProfileSeries(4, 0.004, 5, 0.02)
    for n in range(2):
        s.append({"pass": n, "c_large": np.full(4, 0.5 + n), "solid_volume": np.ones(4), "surface_height": np.arange(5.0),
                  "z_centres": None, "blade_z": 0.001, "region_z_min": 0.0, "region_z_max": 0.01})
    s.save(tmp_path)
    ds = T.profiles_dataset(tmp_path)
    assert ds["c_large"].dims == ("pass", "y") and ds["surface_height"].dims == ("pass", "z")
    assert ds["c_large"].attrs["units"] == "1" and ds["y"].attrs["units"] == "m"
    np.testing.assert_array_equal(ds["y"].values, [0.002, 0.006, 0.01, 0.014])
    assert float(ds["c_large"].sel({"pass": 1}).values[0]) == 1.5


def test_flow_dataset_gathers_the_recorders_files(tmp_path):
    pytest.importorskip("xarray", reason="the tables extra (xarray) is not installed")
    n_y, n_z = 3, 4
    v = np.arange(n_y * n_z, dtype=float).reshape(n_y, n_z)
    F.write_npz(tmp_path, F.VELOCITY_FIELD, {"z_rel": np.linspace(-0.1, 0.1, n_z), "y": np.arange(n_y) * 0.004,
                                             "v_x": v, "v_y": -v, "v_z": 2 * v, "count": np.ones((n_y, n_z), int),
                                             "windows": 6, "passes": np.array([5]), "window_seconds": 0.1}, SCALARS)
    F.write_csv(tmp_path, F.DISPLACEMENT, F.DISPLACEMENT_COLUMNS,
                [{"pass": p, "species": s, "band": b, "band_lo": 0.1 * b, "band_hi": 0.1 * b + 0.05, "n_tracers": 2,
                  "mean_dy_over_hb": p + 10 * s + 100 * b, "std_dy_over_hb": 0.0}
                 for p in (1, 2) for b in (0, 1) for s in (0, 1)])
    F.write_csv(tmp_path, F.MEAN_SPEED, F.MEAN_SPEED_COLUMNS,
                [{"pass": 1, "mean_speed_over_vb": 0.3, "z_rel_min": -0.07, "z_rel_max": 0.07, "samples": 57}])
    ds = T.flow_dataset(tmp_path)
    assert ds["velocity_v_z"].dims == ("y_cell", "z_rel_cell") and ds["velocity_v_z"].attrs["units"] == "m/s"
    np.testing.assert_array_equal(ds["velocity_v_z"].values, 2 * v)
    d = ds["displacement_mean_dy_over_hb"]
    assert d.dims == ("displacement_pass", "species", "band")
    assert float(d.sel(displacement_pass=2, species=1, band=1)) == 112.0
    assert list(ds["band_lo"].values) == [0.0, 0.1]
    assert float(ds["mean_speed_over_vb"].sel(speed_pass=1)) == 0.3
    assert ds.attrs["h_b"] == 0.018 and "bump_height" not in ds  # no bump file: no bump variables
    assert math.isclose(ds.attrs["velocity_window_seconds"], 0.1)
