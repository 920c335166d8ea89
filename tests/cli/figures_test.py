"""``bladeseg figures`` on run directories built with the repo's own writers
(``support.fake_run_dir``, no simulation): the files it writes, what it
prints, the comparison of several runs, and one-line errors with exit code 2."""
import subprocess
import sys
import xml.etree.ElementTree as ET

import imageio.v3 as iio
import pytest

from support import fake_run_dir

from bladeseg import cli

ALL = ["ycm", "profiles", "velocity_field", "trajectories_pass0002", "bump", "mean_speed", "layer"]


def test_writes_every_figure_as_png_and_svg_and_says_so(tmp_path, capsys):
    run = tmp_path / "run"
    fake_run_dir(run)
    assert cli.main(["figures", str(run)]) == 0
    out = capsys.readouterr().out
    files = sorted(p.name for p in (run / "figures").iterdir())
    assert files == sorted(f"{n}.{fmt}" for n in ALL for fmt in ("png", "svg"))
    for name in files:
        assert f"wrote {run / 'figures' / name}" in out
        if name.endswith(".png"):
            assert iio.imread(run / "figures" / name).ndim == 3
        else:
            assert ET.parse(run / "figures" / name).getroot().tag.endswith("svg")
    assert "skipped" not in out


def test_only_format_and_skips(tmp_path, capsys):
    run = tmp_path / "run"
    fake_run_dir(run, flow=False)
    assert cli.main(["figures", str(run), "--format", "svg", "--only", "ycm", "bump"]) == 0
    out = capsys.readouterr().out
    assert sorted(p.name for p in (run / "figures").iterdir()) == ["ycm.svg"]
    assert "skipped bump: no flow/bump.npz" in out


def test_several_runs_each_get_figures_and_one_comparison(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    fake_run_dir(a, passes=3, flow=False)
    fake_run_dir(b, passes=4, flow=False)
    assert cli.main(["figures", str(a), str(b), "--format", "png", "--only", "ycm"]) == 0
    out = capsys.readouterr().out
    assert (a / "figures" / "ycm.png").exists() and (b / "figures" / "ycm.png").exists()
    assert (tmp_path / "ycm_comparison.png").exists() and f"wrote {tmp_path / 'ycm_comparison.png'}" in out
    elsewhere = tmp_path / "cmp"
    elsewhere.mkdir()
    assert cli.main(["figures", str(a), str(b), "--format", "svg", "--only", "ycm", "--compare-dir",
                     str(elsewhere)]) == 0
    assert (elsewhere / "ycm_comparison.svg").exists()


@pytest.mark.parametrize("make, argv, expect", [
    (None, ["figures", "{tmp}/missing"], "is not a directory"),
    ("empty", ["figures", "{tmp}/empty"], "not a bladeseg run directory"),
    ("run", ["figures", "{tmp}/run", "--format", "png,bmp"], "bmp"),
    ("run", ["figures", "{tmp}/run", "--only", "nope"], "invalid choice: 'nope'"),
    ("run", ["figures", "{tmp}/run", "{tmp}/missing"], "missing is not a directory"),
])
def test_bad_input_is_one_line_and_exit_code_2(tmp_path, capsys, make, argv, expect):
    if make == "empty":
        (tmp_path / "empty").mkdir()
    elif make == "run":
        fake_run_dir(tmp_path / "run", passes=2, flow=False)
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("bladeseg: error:") and expect in lines[0], err
    assert not (tmp_path / "run" / "figures").exists()        # nothing drawn before the check


def test_console_script_exit_status(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "bladeseg", "figures", str(tmp_path / "missing")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "is not a directory" in proc.stderr
