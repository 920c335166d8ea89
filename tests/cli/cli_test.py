"""The bladeseg command line: presets, errors, fit, validate/bench forwarding, run and resume."""
import json
import subprocess
import sys

import numpy as np
import pytest

from bladeseg import cli
from bladeseg.sim import run as R
from bladeseg import config as S

pytestmark = pytest.mark.filterwarnings("ignore:.*measured settled depth:UserWarning")


@pytest.fixture(autouse=True)
def bed_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("BLADESEG_CACHE", str(tmp_path / "bed-cache"))


def test_presets_lists_all_eighteen(capsys):
    # the study's twelve cases, demo, tiny, the annulus experiment and a tiny annulus, two inclined blades
    assert cli.main(["presets"]) == 0
    out = capsys.readouterr().out
    listed = [line.split()[0] for line in out.splitlines()[2:] if line.strip() and not line.startswith("wall")]
    listed = [name for name in listed if name in S.PRESETS]
    assert listed == S.list_presets() and len(listed) == 18
    assert "particle-steps/s" in out
    tiny = next(line for line in out.splitlines() if line.startswith("tiny ")).split()
    scene = S.preset("tiny")
    # total particles and steps per pass: the scene's own counts, and round(L_z / (v_b dt))
    assert int(tiny[5]) == S.estimate_counts(scene).total
    assert int(tiny[6]) == round(scene.L_z / (scene.blade.speed * scene.dt))


def test_console_script_module_runs():
    proc = subprocess.run([sys.executable, "-m", "bladeseg", "presets"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and "h16.3-r10" in proc.stdout


@pytest.mark.parametrize("argv, expect", [
    (["run", "--preset", "tiny", "--set", "blade.heigth_ratio=5"], "did you mean 'blade.height_ratio'"),
    (["run", "--preset", "tiny", "--set", "blade.height_ratio=0.5"], "blade.height_ratio"),
    (["run", "--preset", "tinny"], "did you mean 'tiny'"),
    (["run", "no-such-scene.toml"], "does not exist"),
    (["run"], "name a scene"),
    (["resume", "no-such-dir"], "not a bladeseg run directory"),
    (["fit", "no-such-dir"], "no metrics.csv"),
    (["run", "--preset", "tiny", "--set", "blade.height_ratio"], "not key=value"),
    (["nonsense"], "invalid choice"),
])
def test_bad_input_is_one_line_and_exit_code_2(argv, expect, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("bladeseg: error:")]
    assert len(lines) == 1, err
    assert expect in lines[0]
    assert "Traceback" not in err


def test_fit_writes_fit_json_and_plot(tmp_path, capsys):
    N = np.arange(13)
    rng = np.random.default_rng(1)
    Y = 0.05 + (0.8 - 0.05) * (1 - np.exp(-N / 3.0)) + rng.normal(0, 0.01, N.size)
    Y[0] = 0.05
    with open(tmp_path / "metrics.csv", "w") as f:
        f.write("pass,segregation_index\n")
        for n, y in zip(N, Y):
            f.write(f"{n},{float(y)!r}\n")
    assert cli.main(["fit", str(tmp_path)]) == 0
    fit = json.loads((tmp_path / "fit.json").read_text())
    assert fit["tau"] == pytest.approx(3.0, rel=0.2) and fit["y_max"] == pytest.approx(0.8, abs=0.05)
    assert fit["exponential_ok"] is True
    assert (tmp_path / "ycm.png").stat().st_size > 1000
    assert "describes the series" in capsys.readouterr().out


class _Check:
    def __init__(self, case, passed):
        self.case, self.quantity, self.expected, self.measured = case, "q", 1.0, 1.0 if passed else 2.0
        self.error, self.tolerance, self.passed = (0.0 if passed else 1.0), 0.1, passed

    def to_dict(self):
        return {"case": self.case, "quantity": self.quantity, "expected": self.expected,
                "measured": self.measured, "error": self.error, "tolerance": self.tolerance,
                "passed": self.passed}


def test_validate_runs_a_real_case(capsys):
    from bladeseg import runtime
    rt = runtime.current()
    assert cli.main(["validate", "--json", "--case", "blade-kinematics", "--precision", rt.precision]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data and all(d["case"] == "blade kinematics" and d["passed"] for d in data)
    # the blade is placed from the step count (anchor + v t, f64): no drift at all
    assert data[0]["measured"] == 0.0


def test_validate_reports_and_sets_the_exit_code(monkeypatch, capsys):
    from bladeseg.studies import validate
    seen = []

    def fake(names=None):
        seen.append(names)
        return [_Check("impact", True), _Check("momentum", False)]

    monkeypatch.setattr(validate, "run_all", fake)
    assert cli.main(["validate"]) == 1
    out = capsys.readouterr().out
    assert "FAIL" in out and "pass" in out and "1/2 checks passed" in out
    assert cli.main(["validate", "--json", "--case", "momentum"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert [d["case"] for d in data] == ["impact", "momentum"]
    assert seen == [None, ["momentum"]]
    monkeypatch.setattr(validate, "run_all", lambda names=None: [_Check("impact", True)])
    assert cli.main(["validate"]) == 0
    assert cli.main(["validate", "--case", "no-such-case"]) == 2


def test_bench_forwards_its_arguments(monkeypatch):
    # only the parser's forwarding: the real command runs in tests/studies/bench_test.py
    from bladeseg.studies import bench
    seen = []
    monkeypatch.setattr(bench, "bench_engine", lambda *a, **k: seen.append(a) or 0)
    assert cli.main(["bench", "engine", "--steps", "10", "--threads", "1"]) == 0
    assert len(seen) == 1 and seen[0][1] == 10 and list(seen[0][4]) == ["1"]


def test_render_commands_refuse_a_missing_run_directory_in_one_line(capsys):
    # render and movie are registered subcommands of the one parser tree; a
    # directory that is not a run gives one line and exit 2, never a traceback
    for command in ("render", "movie"):
        assert cli.main([command, "somewhere-that-does-not-exist"]) == 2
        err = capsys.readouterr().err
        assert err.startswith("bladeseg: error:") and len(err.strip().splitlines()) == 1


def test_run_and_resume_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "cli-run"
    argv = ["run", "--preset", "tiny", "--passes", "1", "--out", str(out), "--threads", "2", "--no-progress"]
    assert cli.main(argv) == 0
    assert [r["pass"] for r in R.read_metrics(out)] == [0, 1]
    assert S.Scene.from_toml(out / "scene.toml").numerics.threads == 2
    assert cli.main(argv) == 2  # the directory holds a run: refuse, point to resume
    assert "bladeseg resume" in capsys.readouterr().err
    assert cli.main(["resume", str(out), "--passes", "2", "--no-progress"]) == 0
    assert [r["pass"] for r in R.read_metrics(out)] == [0, 1, 2]
    assert cli.main(["fit", str(out)]) == 0
    assert (out / "ycm.png").exists()
