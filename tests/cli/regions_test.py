"""``bladeseg regions`` on a fake run directory whose snapshots are built so
that every rule's excluded set, the detected bumps and Y_CM are known exactly.

The bed (the tiny scene: L_z = 80 mm in 20 surface bins of d_S = 4 mm, 5
columns across L_x, h = 16 mm, blade at z = 40 mm) is one small and one large
sphere (equal radii, so equal weights) per bin and column, at z = bin centre
+ 1.2 mm, so no particle sits on a window edge. Heights above the wall top:
small ``3 + 0.1 i`` mm in bin i (every rule then gives its own Y_CM), large
9 mm, or 15 mm in the bins of a bump (6 mm > the detection threshold of half
the mean diameter, 3 mm). With equal weights and c_L = 1/2, Y_CM of a set of
bins is ``2 (y_L - y_S) / (y_L + y_S)`` with y_L, y_S the means over those
bins (the study's definition with y_CM = (y_L + y_S)/2).

Windows (bins excluded, z of their particles 4 i + 3.2 mm):
run window [32, 56] mm: bins 8-13; fixed L_z/20, L_z/10 [36, 48]: bins 9-11.
Pass 1, bump in bins 12-15: detected [40, 66] (from the blade to the centre of
the first bin back at the level), 0 behind, 26 mm ahead, 10 mm beyond the run
window. Pass 2, bump in bins 9-12: detected [34, 54], 6 behind, 14 ahead,
inside the window. Largest-bump window: 6 mm behind, 26 ahead, [34, 66]:
bins 8-15. N = 0 flat: no bump.
"""
import json

import numpy as np
import pytest

from bladeseg import kinds as K
from bladeseg.cli import main
from bladeseg.cli.regions import RULES, compare_rules
from bladeseg.io.metrics import METRICS, MetricsFile
from bladeseg.io.snapshot import SnapshotInfo, snapshot_path, write_npz
from bladeseg.particles import ParticleArrays
from bladeseg.sim.outputs import fit_series
from bladeseg.space import Box
from support import tiny_scene

BLADE_Z = 0.040
BUMPS = {0: (), 1: (12, 13, 14, 15), 2: (9, 10, 11, 12)}
EXCLUDED = {RULES[0]: range(8, 14), RULES[1]: range(8, 16), RULES[2]: (), RULES[3]: range(9, 12)}


def small_height(i):
    return 3e-3 + 1e-4 * i


def large_height(i, bump):
    return 15e-3 if i in bump else 9e-3


def expected_y(rule, bump):
    bins = [i for i in range(20) if i not in EXCLUDED[rule]]
    y_l = np.mean([large_height(i, bump) for i in bins])
    y_s = np.mean([small_height(i) for i in bins])
    return 2 * (y_l - y_s) / (y_l + y_s)


def write_run(path, metrics_offset=0.0):
    sc = tiny_scene()
    path.mkdir(parents=True, exist_ok=True)
    sc.to_toml(path / "scene.toml")
    n_z, n_x = round(sc.L_z / sc.bed.d_small), 5
    assert n_z == 20 and round(sc.L_x / sc.bed.d_small) == n_x and sc.h == pytest.approx(0.016)
    dz = sc.L_z / n_z
    (path / "snapshots").mkdir(exist_ok=True)
    rows = []
    for n, bump in BUMPS.items():
        pos, kind = [], []
        for i in range(n_z):
            for j in range(n_x):
                z, x = (i + 0.8) * dz, (j + 0.5) * sc.L_x / n_x
                pos += [(x, sc.wall_top + small_height(i), z), (x, sc.wall_top + large_height(i, bump), z)]
                kind += [K.SMALL, K.LARGE]
        p = ParticleArrays(np.array(pos), np.full(len(pos), 2e-3), np.array(kind))
        write_npz(snapshot_path(path / "snapshots", n, "npz"), p, Box(sc.L_x, sc.ly, sc.L_z),
                  SnapshotInfo(n, 0.1 * n, 10 * n, 0.0, BLADE_Z, sc.wall_top))
        row = {m.name: (0 if m.type is int else np.nan if m.type is float else "") for m in METRICS}
        row.update({"pass": n, "segregation_index": expected_y(RULES[0], bump) + (metrics_offset if n == 2 else 0),
                    "segregation_index_whole_bed": expected_y(RULES[2], bump)})
        rows.append(row)
    metrics = MetricsFile(path)
    metrics.start()
    for row in rows:
        metrics.append(row)
    return sc


def test_every_rule_gives_the_exact_y_cm_and_its_fit(tmp_path):
    sc = write_run(tmp_path)
    report = compare_rules(tmp_path)
    assert report["passes"] == [0, 1, 2]
    by_rule = {e["rule"]: e for e in report["rules"]}
    assert list(by_rule) == list(RULES)
    sizes = {RULES[0]: (0.5 * sc.h, 1.0 * sc.h), RULES[1]: (6e-3, 26e-3), RULES[2]: (0.0, 0.0),
             RULES[3]: (sc.L_z / 20, sc.L_z / 10)}
    for rule, e in by_rule.items():
        assert (e["behind"], e["ahead"]) == pytest.approx(sizes[rule], abs=1e-12), rule
        want = [expected_y(rule, BUMPS[n]) for n in (0, 1, 2)]
        assert e["Y_CM"] == pytest.approx(want, rel=1e-12), rule
        # the fit is the one fit.json holds, on these values
        assert e["fit"]["Y_CM"] == pytest.approx(fit_series([0, 1, 2], want)["Y_CM"], rel=1e-12)
    # the four rules really differ (else the table could not tell them apart)
    assert len({round(e["Y_CM"][1], 12) for e in by_rule.values()}) == 4
    b = report["bump"]
    assert b["behind"][0] is None and b["behind"][1:] == pytest.approx([0.0, 6e-3], abs=1e-12)
    assert b["ahead"][1:] == pytest.approx([26e-3, 14e-3], abs=1e-12)
    assert b["beyond_run_window"] == pytest.approx([0.0, 10e-3, 0.0], abs=1e-12)
    assert b["passes_beyond"] == [1] and b["largest_from"] == {"behind": 2, "ahead": 1}
    for check in report["metrics_check"].values():
        assert check["records"] == 3 and check["max_abs_difference"] < 1e-12


def test_a_metrics_mismatch_is_reported_and_json_written(tmp_path, capsys):
    write_run(tmp_path, metrics_offset=0.01)
    assert main(["regions", str(tmp_path), "--json"]) == 0
    out = capsys.readouterr().out
    assert "| run window | 8.0 mm (0.50 h) behind, 16.0 mm (1.00 h) ahead |" in out
    assert "beyond the run window at 1 of 3 records (passes 1): by 10.0 mm" in out
    saved = json.loads((tmp_path / "regions.json").read_text())
    assert saved["metrics_check"]["segregation_index"]["max_abs_difference"] == pytest.approx(0.01, rel=1e-9)
    assert saved["metrics_check"]["segregation_index_whole_bed"]["max_abs_difference"] < 1e-12


def test_a_run_without_snapshots_is_refused_in_one_line(tmp_path, capsys):
    tiny_scene().to_toml(tmp_path / "scene.toml")
    assert main(["regions", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pass_0000.npz" in err and "snapshot_every_passes" in err
