"""The flow summary on a fake run directory (tests/support.py fake_run_dir)
whose flow files hold known analytic content:

* mean speed 0.1 + 0.01 N at N = 1..6;
* the velocity field a rigid rotation about (z_rel = 0, y = h_b) at
  omega = v_b / h_b, so v_z/v_b = (h_b - y)/h_b and |v|/v_b =
  sqrt((y - h_b)^2 + z_rel^2)/h_b, cells of 7 samples, two empty;
* the bump 0.3 h_b (1 + 0.2 N) exp(-(z/4 mm)^2) on 2 mm cells centred at
  +-1 mm, so its top is 0.3 (1 + 0.2 N) exp(-1/16) h_b;
* trajectories of pass 2 whose net move is dz = 4 mm, dy = 0;
* the layer: mean 4 mm, wavelength L_z/2, amplitude 1 mm N/6;
* a displacement table written here with chosen tracer counts.
"""
import math

import numpy as np
import pytest

from bladeseg.io import flow as F
from bladeseg.studies import flow_summary as FS
from support import fake_run_dir


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    path = tmp_path_factory.mktemp("flow_summary")
    made = fake_run_dir(path, passes=6)
    # band 0: small -0.5 (10 tracers) and -0.8 (30) -> weighted -0.725; large +0.2 (2), none in pass 2
    rows = []
    for n, small, n_small, large, n_large in ((1, -0.5, 10, 0.2, 2), (2, -0.8, 30, math.nan, 0)):
        for species, mean, count in ((0, small, n_small), (1, large, n_large)):
            rows.append({"pass": n, "species": species, "band": 0, "band_lo": 0.85, "band_hi": 0.91,
                         "n_tracers": count, "mean_dy_over_hb": mean, "std_dy_over_hb": 0.1})
    F.write_csv(path, F.DISPLACEMENT, F.DISPLACEMENT_COLUMNS, rows)
    return path, made, FS.summarize(path)


def test_mean_speed(run):
    _, _, s = run
    ms = s["mean_speed"]
    assert ms["passes"] == [1, 2, 3, 4, 5, 6]
    assert ms["first"] == {"pass": 1, "value": pytest.approx(0.11)}
    assert (ms["others_min"], ms["others_max"]) == pytest.approx((0.12, 0.16))
    assert ms["median"] == pytest.approx(0.135)  # the median of 0.11..0.16


def test_velocity_field_extremes_and_far_speed(run):
    path, made, _ = run
    sc = made["scene"]
    h_b, yc, z_rel = sc.h_b, made["field"]["y"], made["field"]["z_rel"]
    v = FS.velocity_field_summary(F.read_velocity_field(path), window=(-0.01, 0.01))
    # v_z is largest in the lowest row (its first cell is empty: the next one) and smallest in the top row
    assert v["v_z_max_over_vb"] == pytest.approx((h_b - yc[0]) / h_b, rel=1e-12)
    assert v["v_z_max_at"] == {"y": pytest.approx(yc[0]), "z_rel": pytest.approx(z_rel[1])}
    assert v["v_z_min_over_vb"] == pytest.approx((h_b - yc[-1]) / h_b, rel=1e-12)
    assert v["v_z_min_at"]["y"] == pytest.approx(yc[-1])
    # every non-empty cell holds 7 samples: the count-weighted mean is the plain mean over non-empty cells
    speed = np.sqrt((yc[:, None] - h_b) ** 2 + z_rel[None, :] ** 2) / h_b
    count = made["field"]["count"]
    for side, cols in (("behind", z_rel < -0.01), ("ahead", z_rel > 0.01)):
        keep = (count > 0) & cols[None, :]
        assert v[f"speed_{side}_window_over_vb"] == pytest.approx(speed[keep].mean(), rel=1e-12), side
    assert v["windows"] == 9 and v["passes"] == [2]


def test_bump(run):
    _, _, s = run
    b = s["bump"]
    top = 0.3 * math.exp(-1 / 16)
    N = np.arange(1, 7)
    assert b["at_zero"] == pytest.approx(top, rel=1e-12)
    assert b["mean"] == pytest.approx(top * (1 + 0.2 * N.mean()), rel=1e-12)
    assert b["std"] == pytest.approx(top * 0.2 * np.std(N, ddof=1), rel=1e-12)
    assert (b["min"], b["max"]) == pytest.approx((top * 1.2, top * 2.2), rel=1e-12)
    assert b["mean_z_rel_over_h"] == pytest.approx(1e-3 / s["scalars"]["h"], rel=1e-12)


def test_displacement_weighted_by_tracers(run):
    _, _, s = run
    (band,) = s["displacement"]
    assert band["small"]["mean_dy_over_hb"] == pytest.approx((-0.5 * 10 - 0.8 * 30) / 40)
    assert band["large"]["mean_dy_over_hb"] == pytest.approx(0.2)  # the pass without tracers has no weight
    assert (band["small"]["tracers_min"], band["small"]["tracers_max"]) == (10, 30)
    assert band["large_minus_small"] == pytest.approx(0.2 + 0.725)


def test_trajectories_and_layer(run):
    _, made, s = run
    sc = made["scene"]
    tr = s["trajectories"]
    assert len(tr) == 6 and all(e["tracers"] == 1 and e["pass"] == 2 for e in tr)
    for e in tr:
        assert e["mean_dz_over_hb"] == pytest.approx(4e-3 / sc.h_b, rel=1e-9)
        assert e["mean_dy_over_hb"] == pytest.approx(0.0, abs=1e-12)
    lay = s["layer"]
    assert [e["pass"] for e in lay] == list(range(7))
    for e in lay:
        assert e["mean_thickness"] == pytest.approx(4e-3) and e["L_z_over_wavelength"] == pytest.approx(2.0)
        assert e["amplitude"] == pytest.approx(1e-3 * e["pass"] / 6)


def test_printed_summary_quotes_the_numbers(run, capsys):
    path, _, s = run
    assert FS.main([str(path)]) == 0
    out = capsys.readouterr().out
    assert "pass 1: 0.110; later passes 0.120 to 0.160; median over passes 1-6: 0.135" in out
    assert f"mean {s['bump']['mean']:.3f} +- {s['bump']['std']:.3f} (std)" in out
    assert "small -0.725 (10-30 tracers/pass, mean 20.0), large +0.200" in out


def test_a_run_without_flow_files(tmp_path, capsys):
    fake_run_dir(tmp_path, passes=3, flow=False)
    assert FS.main([str(tmp_path)]) == 0
    assert "no flow files" in capsys.readouterr().out
    assert FS.main([str(tmp_path / "absent")]) == 2
