"""The accuracy study (``bladeseg study accuracy --quick``) on a subset of
knobs and one pass (the analytic impacts and the statistics' plumbing need
no second): one real run per variant plus two reference seeds, then the
table, the files and the trends that must hold."""
import csv
import json
import math

import pytest

from bladeseg.studies import accuracy as study

TC = (40.0, 20.0, 10.0)
PASSES = 1
PLAN = dict(quick=True, knobs=["tc_over_dt", "normal_clamp"], values={"tc_over_dt": list(TC)}, passes=PASSES)
"""The study every test here plans (the fixture runs it; the others rerun or share it)."""


# every test of the module on one worker: its module fixture (real runs) is computed once
pytestmark = pytest.mark.xdist_group("accuracy")


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("accuracy")
    cache = tmp_path_factory.mktemp("cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("BLADESEG_CACHE", str(cache))
        res = study.accuracy_study(**PLAN, out=out, log=None)
    return res


def _rows(res, knob=None, role="variant"):
    return [r for r in res.rows if r["role"] == role and (knob is None or r["knob"] == knob)]


def test_one_row_per_variant_plus_reference_seeds(result):
    refs = _rows(result, role="reference")
    assert [r["label"] for r in refs] == ["reference-seed0", "reference-seed1"]
    assert [r["seed"] for r in refs] == [0, 1]
    assert [r["value"] for r in _rows(result, "tc_over_dt")] == ["20", "10"]
    assert [r["value"] for r in _rows(result, "normal_clamp")] == ["true"]
    assert len(result.rows) == 2 + 2 + 1
    for r in result.rows:
        assert r["passes"] == PASSES
        assert (result.out_dir / "runs" / r["label"] / "metrics.csv").exists()


def test_cost_per_pass_falls_with_tc_over_dt(result):
    # the cost is counted in steps, not timed: wall times belong to benchmarks
    steps = [r["steps_per_pass"] for r in _rows(result, role="reference")] + \
        [r["steps_per_pass"] for r in _rows(result, "tc_over_dt")]
    assert steps == [8000, 8000, 4000, 2000]
    for r in result.rows:
        assert r["wall_per_pass"] > 0


def clamped_restitution(eps):
    """Restitution of the clamped linear spring-dashpot (t_c = 1): with
    zeta = e^(-g t) sin(w t) / w (w = pi, g = -ln eps, w0^2 = w^2 + g^2) the
    force w0^2 zeta + 2 g zeta' reaches zero at tan(w t) = -2 g w / (w^2 - g^2),
    before the overlap does; the spheres leave with the velocity they have then."""
    g, w = -math.log(eps), math.pi
    t = (math.pi - math.atan(2 * g * w / (w * w - g * g))) / w
    return -math.exp(-g * t) * (math.cos(w * t) - g / w * math.sin(w * t))


def test_analytic_errors_grow_as_tc_over_dt_falls(result):
    ref = _rows(result, role="reference")[0]
    v20, v10 = _rows(result, "tc_over_dt")
    for q in ("impact_restitution_error", "impact_duration_error", "wall_impact_restitution_error"):
        assert ref[q] < v20[q] < v10[q], q
    # the errors are first order in dt: 4x the reference's step, at least half of 4x the error
    assert v10["impact_restitution_error"] > 2 * ref["impact_restitution_error"]
    # the clamp ends contacts early, at the analytic restitution of the clamped
    # law (eps = 0.8: 0.8081, +1.0 %), to within the discretisation error the
    # unclamped reference shows at the same dt (twice it, for the clamped end)
    clamp = _rows(result, "normal_clamp")[0]
    from bladeseg import config as S
    eps = S.preset("tiny").with_overrides(study.QUICK_BASE_OVERRIDES).contact.restitution
    analytic = clamped_restitution(eps) / eps - 1
    print(f"clamped restitution error {clamp['impact_restitution_error']:.4f}, analytic {analytic:.4f}, "
          f"reference's {ref['impact_restitution_error']:.4f}")
    assert clamp["impact_restitution_error"] == pytest.approx(analytic,
                                                              abs=2 * ref["impact_restitution_error"])


def test_reference_seeds_give_a_noise_floor(result):
    ref = result.reference
    assert ref["seeds"] == 2
    for name in ("ycm_rise_per_pass", "ycm_last", "packing_fraction", "profile_rms"):
        assert ref[name]["std"] > 0 and math.isfinite(ref[name]["floor"]), name
        # the floor is s sqrt(1 + 1/n) for n = 2 reference seeds (module docstring)
        assert ref[name]["floor"] == pytest.approx(ref[name]["std"] * math.sqrt(1.5), rel=1e-12), name
    a, b = _rows(result, role="reference")
    assert a["ycm_last"] != b["ycm_last"]
    for name in ("ycm_rise_per_pass", "ycm_last", "packing_fraction", "settled_depth"):
        # mean and spread of the reference seeds only (variants excluded); the
        # ddof = 1 standard deviation of two values is |a - b| / sqrt(2)
        assert ref[name]["mean"] == pytest.approx((a[name] + b[name]) / 2, rel=1e-12), name
        assert ref[name]["std"] == pytest.approx(abs(a[name] - b[name]) / math.sqrt(2), rel=1e-12), name
    for r in result.rows:
        assert 0.5 < r["packing_fraction"] < 0.75
        assert 0 < r["max_overlap_over_d_small"] < 0.5
        assert r["wall_per_pass"] > 0 and r["particle_steps_per_second"] > 0
        assert r["profile_rms"] >= 0
        # errors are distances to the reference mean
        assert r["ycm_last_error"] == pytest.approx(abs(r["ycm_last"] - ref["ycm_last"]["mean"]))
    # a reference seed's error is half the seed-to-seed difference: 1/sqrt(6) of
    # the floor (|a - b|/2 against |a - b| sqrt(3)/2), so it is within noise
    assert a["ycm_last_error"] == pytest.approx(abs(a["ycm_last"] - b["ycm_last"]) / 2, rel=1e-12)
    assert a["ycm_last_within_noise"] and b["ycm_last_within_noise"]


def test_outputs_exist_and_parse(result):
    p = result.paths
    with open(p["csv"], newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(result.rows)
    assert list(rows[0]) == list(study.CSV_COLUMNS)
    assert float(rows[0]["wall_per_pass"]) > 0
    doc = json.loads(p["json"].read_text())
    assert len(doc["rows"]) == len(result.rows)
    assert doc["settings"]["knobs"]["tc_over_dt"] == list(TC)
    assert doc["reference"]["ycm_last"]["std"] > 0
    png = p["png"].read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    md = p["md"].read_text()
    assert md.count("\n| ") == len(result.rows) + 1  # rows + noise floor (after the header)
    assert "noise floor" in md and "tc_over_dt-10" in md


def test_bad_requests_are_refused():
    with pytest.raises(ValueError, match="unknown knob"):
        study.accuracy_study(quick=True, knobs=["nope"], log=None, write=False)
    with pytest.raises(ValueError, match="2 seeds"):
        study.accuracy_study(quick=True, seeds=1, log=None, write=False)
    with pytest.raises(ValueError, match="at least one variant"):
        study.accuracy_study(quick=True, knobs=["tc_over_dt"], values={"tc_over_dt": [40]}, log=None,
                             write=False)


@pytest.mark.long  # CI: the worker protocol in the bench test, f32 physics in CI's f32 pass
def test_single_precision_variant_runs_in_a_worker(tmp_path, monkeypatch):
    """A variant in another precision than this process's runs through
    ``python -m bladeseg.studies.variant worker`` and comes back as the same statistics."""
    from bladeseg import runtime
    from bladeseg import config as S
    monkeypatch.setenv("BLADESEG_CACHE", str(tmp_path / "cache"))
    assert runtime.current().precision == "f64"
    base = S.preset("tiny").with_overrides(study.QUICK_BASE_OVERRIDES)
    scene = study.scene_for(base, {"numerics.tc_over_dt": 10.0, "numerics.precision": "f32"}, 0,
                             "precision-f32", 1, "cpu")
    stats = study.run_variant(scene, tmp_path / "f32")
    assert S.Scene.from_toml(tmp_path / "f32" / "scene.toml").numerics.precision == "f32"
    assert stats["passes"] == 1 and stats["wall_per_pass"] > 0
    assert 0.5 < stats["packing_fraction"] < 0.75 and len(stats["profile"]) > 3
    f64 = study.impact_accuracy(scene.with_overrides({"numerics.precision": "f64"}))
    for k, v in f64.items():  # f32 velocities and forces: the same impact to ~1e-4
        assert stats[k] == pytest.approx(v, abs=2e-4), k


def _command(argv):
    """``bladeseg <argv>`` through the study's own command module."""
    from bladeseg.cli import study as study_cli
    from bladeseg.cli.common import ArgumentParser
    parser = ArgumentParser(prog="bladeseg")
    study_cli.register(parser.add_subparsers(dest="command", parser_class=ArgumentParser))
    args = parser.parse_args(argv)
    return args.handler(args)


def test_main_refuses_unknown_knob(capsys):
    assert _command(["study", "accuracy", "--quick", "--knobs", "nope"]) == 2
    assert "unknown knob" in capsys.readouterr().err


def test_command_refuses_bad_values_and_a_missing_study():
    from bladeseg.errors import UsageError
    with pytest.raises(UsageError, match="KNOB=V1,V2"):
        _command(["study", "accuracy", "--values", "tc_over_dt"])
    assert _command(["study"]) == 2  # without its subcommand: the help, listing the studies


def test_rerunning_the_study_measures_its_finished_runs_without_running_them(result):
    again = study.accuracy_study(**PLAN, out=result.out_dir, log=None, write=False, only=["normal_clamp-true"])
    assert [r["continued"] for r in again.rows] == ["done"] * len(result.rows)
    for a, b in zip(result.rows, again.rows):
        assert a["label"] == b["label"] and a["ycm_last"] == b["ycm_last"] and a["y0"] == b["y0"]


def test_an_unknown_only_label_names_the_plan(result):
    with pytest.raises(ValueError, match="no planned run is labelled tc_over_dt-7.*reference-seed0"):
        study.accuracy_study(quick=True, knobs=["tc_over_dt"], values={"tc_over_dt": list(TC)},
                             out=result.out_dir, log=None, write=False, only=["tc_over_dt-7"])


def test_an_interrupted_variant_continues_from_its_checkpoint(tmp_path, monkeypatch):
    from bladeseg import config as S
    from bladeseg.sim.run import Run
    from bladeseg.studies.variant import run_here, run_state
    monkeypatch.setenv("BLADESEG_CACHE", str(tmp_path / "cache"))
    scene = S.preset("tiny").with_overrides(study.QUICK_BASE_OVERRIDES).with_overrides({"run.passes": 2})
    out = tmp_path / "run"
    assert run_state(scene, out) == "new"
    run = Run.create(scene, out, progress=False, console=False, frames=False)
    run.run(1)  # stopped after one of its two passes, checkpointed
    run.close()
    assert run_state(scene, out) == "interrupted"
    assert run_state(scene.with_overrides({"seed": 5}), out) == "new"  # another scene: afresh
    stats = run_here(scene, out)
    assert stats["continued"] == "interrupted" and stats["passes"] == 2
    assert run_state(scene, out) == "done"


@pytest.mark.long  # CI: the executor's plumbing with an in-process executor (below)
def test_variants_run_through_a_sweep_executor_give_the_bits_of_this_process(result, tmp_path, monkeypatch):
    from bladeseg.sweep.executors import LocalExecutor
    monkeypatch.setenv("BLADESEG_CACHE", str(tmp_path / "cache"))
    lines = []
    part = study.accuracy_study(**PLAN, out=tmp_path / "study", log=lines.append, write=False,
                                only=["normal_clamp-true"], executor=LocalExecutor(workers=1))
    assert any("1 runs on local processes" in line for line in lines)
    assert any("normal_clamp-true: done" in line for line in lines)
    (row,) = part.rows  # only this share is finished: no comparison yet
    assert part.reference == {} and row["continued"] == "done"
    assert (tmp_path / "study" / "scenes" / "normal_clamp-true.toml").exists()
    (same,) = [r for r in result.rows if r["label"] == "normal_clamp-true"]
    for key in ("y0", "ycm_last", "ycm_rise_per_pass", "packing_fraction", "max_overlap_over_d_small"):
        assert row[key] == same[key], key


class InProcessExecutor:
    """A sweep executor that runs each spec's scene in this process (no child
    processes: the plumbing of ``executor=`` without their start-up cost)."""
    name = "in-process"

    def __init__(self):
        self.specs = []

    def describe(self):
        return "this process"

    def run(self, specs, started, finished):
        from pathlib import Path
        from bladeseg import config as S
        from bladeseg.studies.variant import run_here
        for spec in specs:
            self.specs.append(spec)
            started(spec)
            root = Path(spec["sweep_dir"])
            run_here(S.Scene.from_toml(root / spec["scene"]), root / spec["dir"])
            finished({"id": spec["id"], "state": "done", "wall_seconds": 0.0})


def test_an_executor_gets_one_spec_per_run_left_and_the_study_measures_what_it_ran(result, tmp_path, monkeypatch):
    monkeypatch.setenv("BLADESEG_CACHE", str(tmp_path / "cache"))
    ex, lines = InProcessExecutor(), []
    part = study.accuracy_study(**PLAN, out=tmp_path / "study", log=lines.append, write=False, only=["tc_over_dt-10"],
                                executor=ex)
    (spec,) = ex.specs
    assert (spec["id"], spec["dir"], spec["passes"], spec["precision"]) == ("tc_over_dt-10", "runs/tc_over_dt-10",
                                                                           PASSES, "f64")
    assert (tmp_path / "study" / spec["scene"]).exists()
    assert "1 runs on this process" in lines and "    tc_over_dt-10: done (0.0 s)" in lines
    (row,) = part.rows
    assert row["continued"] == "done"  # the executor ran it; the study only measured it
    (same,) = [r for r in result.rows if r["label"] == "tc_over_dt-10"]
    assert row["ycm_last"] == same["ycm_last"] and row["y0"] == same["y0"]
    # a second time nothing is left for the executor
    again = InProcessExecutor()
    study.accuracy_study(**PLAN, out=tmp_path / "study", log=None, write=False, only=["tc_over_dt-10"],
                         executor=again)
    assert again.specs == []
