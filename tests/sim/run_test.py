"""Runs: passes, records, run directory, checkpoints and resume, a real tiny run.

Every run here uses the ``tiny`` preset (softened contacts, ~600 particles,
1000 steps per pass) on the session's runtime (cpu, f64, 2 threads), with the
settled-bed cache in a temporary directory.
"""
import json
import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from bladeseg import kinds as K
from bladeseg.sim import run as R
from bladeseg import config as S
from support import same_metrics, tiny_scene

# tiny settles about 8 % shallower than its target h: the runner warns (tested once below)
pytestmark = pytest.mark.filterwarnings("ignore:.*measured settled depth:UserWarning")


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """Two passes without interruption; checkpoints only at N = 0 and at the end
    (so comparing with the resumed runs, which checkpoint more, also shows that
    checkpoints do not change the trajectory)."""
    out = tmp_path_factory.mktemp("straight")
    scene = tiny_scene("run.checkpoint_every_passes=0")
    run = R.Run.create(scene, out, passes=2, console=False)
    run.run()
    result = {"dir": out, "positions": run.engine.positions(), "velocities": run.engine.velocities(),
              "metrics": R.read_metrics(out), "run": run, "scene": run.scene}
    yield result
    run.close()


# ---------------------------------------------------------------- directory and formats

def test_run_directory_holds_every_record(straight):
    out, run = straight["dir"], straight["run"]
    for name in ("scene.toml", "metrics.csv", "profiles.npz", "fit.json", "run.log", "checkpoint.npz"):
        assert (out / name).is_file(), name
    # scene.toml is the resolved scene
    assert S.Scene.from_toml(out / "scene.toml") == run.scene
    # metrics.csv: documented header, one row per record, passes 0..3
    header = (out / "metrics.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == R.COLUMN_NAMES
    rows = straight["metrics"]
    assert [r["pass"] for r in rows] == [0, 1, 2]
    same_metrics(run.metrics, rows)  # in memory as on disk
    steps = run.steps_per_pass
    assert steps == round(run.scene.L_z / (run.scene.blade.speed * run.scene.dt)) == 1000
    assert [r["step"] - rows[0]["step"] for r in rows] == [0, steps, 2 * steps]
    for r in rows[1:]:
        assert r["wall_seconds"] > 0 and r["particle_steps_per_second"] > 0
        assert r["kinetic_energy"] > 0 and 0 < r["max_overlap"] < run.scene.bed.d_small
        assert r["region_method"] in ("surface", "fixed")
        assert 0 < r["region_length"] < run.scene.L_z / 2
        assert r["n_large"] > 0 and r["n_small"] > 0
        # the blade is back where it started after each pass (an integer number of steps)
        assert r["blade_z"] == pytest.approx(rows[0]["blade_z"], abs=1e-9)
    assert rows[0]["region_method"] == "fixed"  # no bump before the blade moves
    arrays = run.metrics_arrays()
    np.testing.assert_array_equal(arrays["pass"], [0, 1, 2])
    assert arrays["segregation_index"].dtype == np.float64

    # profiles.npz
    prof = R.read_profiles(out)
    n_y, n_z = len(prof["y_centres"]), len(prof["z_centres"])
    np.testing.assert_array_equal(prof["pass"], [0, 1, 2])
    assert prof["c_large"].shape == prof["solid_volume"].shape == (3, n_y)
    assert prof["surface_height"].shape == (3, n_z)
    np.testing.assert_allclose(np.diff(prof["y_centres"]), 4e-3)
    c = prof["c_large"][1]
    assert np.nanmin(c) >= 0 and np.nanmax(c) <= 1
    for key in ("blade_z", "region_z_min", "region_z_max"):
        assert prof[key].shape == (3,)

    # fit.json: refitted after every pass, with an honest verdict
    fit = json.loads((out / "fit.json").read_text())
    assert fit["N"] == [0, 1, 2] and "verdict" in fit and "exponential_ok" in fit
    assert fit["y0"] == rows[0]["segregation_index"]

    # run.log: plain text, one line per pass
    log = (out / "run.log").read_text()
    assert "settled bed: depth" in log and "pass    2" in log and "round(L_z/(v_b dt)) = 1000" in log


def test_snapshots_npz_dump_and_vtk(straight):
    out, run = straight["dir"], straight["run"]
    snap = out / "snapshots"
    for n in range(3):
        for ext in ("npz", "dump", "vtk"):
            assert (snap / f"pass_{n:04d}.{ext}").is_file()
    with np.load(snap / "pass_0002.npz") as z:
        for key in ("position", "velocity", "angular_velocity", "radius", "kind", "box", "time",
                    "pass_number", "segregation_index", "blade_z"):
            assert key in z.files, key
        n = len(z["radius"])
        assert z["position"].shape == z["velocity"].shape == z["angular_velocity"].shape == (n, 3)
        assert set(np.unique(z["kind"])) == {K.SMALL, K.LARGE, K.WALL, K.BLADE}
        assert int(z["pass_number"]) == 2
        assert float(z["segregation_index"]) == straight["metrics"][2]["segregation_index"]
        np.testing.assert_array_equal(z["position"], straight["positions"])
        np.testing.assert_allclose(z["box"], [run.scene.L_x, run.scene.ly, run.scene.L_z])
        dump = R.read_dump(snap / "pass_0002.dump")
        assert dump["columns"] == ["id", "type", "radius", "x", "y", "z", "vx", "vy", "vz"]
        np.testing.assert_array_equal(dump["id"], np.arange(1, n + 1))
        np.testing.assert_array_equal(dump["type"], z["kind"] + 1)
        np.testing.assert_allclose(np.column_stack([dump["x"], dump["y"], dump["z"]]), z["position"],
                                   rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(dump["radius"], z["radius"], rtol=1e-8)
        assert dump["boundary"] == ["pp", "ff", "pp"]
        assert dump["timestep"] == straight["metrics"][2]["step"]
    vtk = (snap / "pass_0002.vtk").read_bytes()
    assert vtk.startswith(b"# vtk DataFile Version 3.0\n")
    assert f"POINTS {n} double".encode() in vtk and b"SCALARS radius double" in vtk


def test_create_reports_the_settled_bed_and_warns_about_its_depth(straight, tmp_path):
    with pytest.warns(UserWarning, match="from the target h"):
        run = R.Run.create(tiny_scene(), tmp_path / "zero", passes=0, console=False)
    run.run()
    settle = run.settle
    assert settle["measured_depth"] == pytest.approx(run.scene.h, rel=0.15)
    assert 0.55 < settle["packing_fraction"] < 0.7
    assert abs(settle["depth_relative_error"]) > R.DEPTH_TOLERANCE
    assert [r["pass"] for r in R.read_metrics(tmp_path / "zero")] == [0]
    assert "WARNING" in (tmp_path / "zero" / "run.log").read_text()
    run.close()


def test_create_refuses_a_directory_that_holds_a_run(straight):
    with pytest.raises(R.RunError, match="bladeseg resume"):
        R.Run.create(straight["scene"], straight["dir"], console=False)


# ---------------------------------------------------------------- checkpoints and resume

class _Crash(Exception):
    pass


def test_resume_after_a_crash_rolls_back_later_records_and_is_bit_exact(straight, tmp_path):
    """Crash right after pass 2 is recorded (its checkpoint not yet written; the
    last one is after pass 1), then append junk rows as if more records had been
    written after the checkpoint: resume drops them and pass 2's records, redoes
    pass 2, and ends exactly where the uninterrupted run does."""
    out = tmp_path / "crashed"
    run = R.Run.create(tiny_scene(), out, passes=2, console=False)  # checkpoint every pass

    def crash(r, row):
        if row["pass"] == 2:
            raise _Crash()

    run.pass_callbacks.append(crash)
    with pytest.raises(_Crash):
        run.run()
    run.close()
    assert len(R.read_metrics(out)) == 3  # N = 0, 1, 2 on disk; checkpoint at pass 1
    with open(out / "metrics.csv", "a") as f:
        f.write("3,999,1.0,junk\n")
        f.write("4," + ",".join(["0"] * (len(R.COLUMN_NAMES) - 1)) + "\n")
    assert (out / "snapshots" / "pass_0002.npz").exists()

    resumed = R.Run.resume(out, console=False)
    assert resumed.passes_done == 1 and len(resumed.metrics) == 2
    assert not (out / "snapshots" / "pass_0002.npz").exists()
    assert [r["pass"] for r in R.read_metrics(out)] == [0, 1]
    resumed.run()
    np.testing.assert_array_equal(resumed.engine.positions(), straight["positions"])
    np.testing.assert_array_equal(resumed.engine.velocities(), straight["velocities"])
    rows = R.read_metrics(out)
    assert [r["pass"] for r in rows] == [0, 1, 2]
    same_metrics(rows, straight["metrics"])
    prof, ref = R.read_profiles(out), R.read_profiles(straight["dir"])
    np.testing.assert_array_equal(prof["pass"], ref["pass"])
    np.testing.assert_array_equal(prof["surface_height"], ref["surface_height"])
    np.testing.assert_array_equal(prof["c_large"], ref["c_large"])
    assert "rolled back" in (out / "run.log").read_text()
    resumed.close()


def test_ctrl_c_checkpoints_mid_pass_and_resume_is_bit_exact(straight, tmp_path):
    """KeyboardInterrupt from a frame callback in the middle of pass 2: the run
    writes a valid checkpoint there and raises RunInterrupted; resuming finishes
    bit for bit like the uninterrupted run."""
    out = tmp_path / "interrupted"
    run = R.Run.create(tiny_scene("run.frames_every=0.05"), out, passes=2, console=False)
    assert run.frame_steps == 250
    frames = []

    def frame(engine):
        frames.append(engine.step_count)
        if len(frames) == 7:  # blade time 0.3 s: half way through pass 2
            raise KeyboardInterrupt

    run.frame_callbacks.append(frame)
    with pytest.raises(R.RunInterrupted) as info:
        run.run()
    assert info.value.checkpointed
    start = run.blade_start_step
    assert frames == [start + 250 * k for k in range(7)]
    run.close()
    with np.load(out / "checkpoint.npz") as z:
        meta = json.loads(str(z["run_meta"]))
        assert int(z["engine.step"]) == start + 1500
    assert meta["passes_done"] == 1 and meta["step"] == start + 1500
    assert [r["pass"] for r in R.read_metrics(out)] == [0, 1]

    resumed = R.Run.resume(out, console=False)
    later = []
    resumed.frame_callbacks.append(lambda engine: later.append(engine.step_count))
    resumed.run()
    # the interrupted frame is redone, none is skipped
    assert later == [start + 250 * k for k in range(6, 9)]
    np.testing.assert_array_equal(resumed.engine.positions(), straight["positions"])
    same_metrics(R.read_metrics(out), straight["metrics"])
    resumed.close()


def test_resume_after_sigkill_is_bit_exact(straight, tmp_path):
    """A real SIGKILL in another process right after pass 2 is recorded."""
    out = tmp_path / "killed"
    scene = tiny_scene()
    scene.to_toml(tmp_path / "scene.toml")
    script = textwrap.dedent(f"""
        import os, signal
        from bladeseg import runtime
        runtime.init(arch="cpu", precision="f64", threads=2)
        from bladeseg.sim import run as R
        from bladeseg import config as S
        run = R.Run.create(S.Scene.from_toml({str(tmp_path / 'scene.toml')!r}), {str(out)!r}, passes=2,
                           console=False)
        def kill(r, row):
            if row["pass"] == 2:
                os.kill(os.getpid(), signal.SIGKILL)
        run.pass_callbacks.append(kill)
        run.run()
    """)
    proc = subprocess.run([sys.executable, "-c", script], env=dict(os.environ), capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]
    assert [r["pass"] for r in R.read_metrics(out)] == [0, 1, 2]
    resumed = R.Run.resume(out, console=False)
    assert resumed.passes_done == 1
    resumed.run()
    np.testing.assert_array_equal(resumed.engine.positions(), straight["positions"])
    same_metrics(R.read_metrics(out), straight["metrics"])
    resumed.close()


def test_resume_refuses_an_edited_scene(straight, tmp_path):
    import shutil
    out = tmp_path / "copy"
    shutil.copytree(straight["dir"], out)
    text = (out / "scene.toml").read_text().replace("friction = 0.4", "friction = 0.5")
    (out / "scene.toml").write_text(text)
    with pytest.raises(R.RunError, match="contact.friction"):
        R.Run.resume(out, console=False)


def test_resume_extends_a_finished_run(straight, tmp_path):
    import shutil
    out = tmp_path / "more"
    shutil.copytree(straight["dir"], out)
    run = R.Run.resume(out, passes=3, console=False)
    assert run.passes_done == 2
    run.run()
    assert [r["pass"] for r in R.read_metrics(out)] == [0, 1, 2, 3]
    assert S.Scene.from_toml(out / "scene.toml").run.passes == 3
    run.close()


# ---------------------------------------------------------------- a real tiny run: large particles rise

def test_tiny_run_segregates(tmp_path):
    """Measured (8 passes, seeds 0-4, 2 CPU threads): Y_CM starts at 0.08-0.27
    in the settled tiny bed (two large diameters deep, so the wall and the
    surface already sort by size a little) and reaches 0.6-0.7 over passes
    5-8; the rise mean(Y_CM, N = 5..8) - Y_CM(0) was 0.35-0.51, 2.6 to 7.4
    times the pass-to-pass noise (std of successive differences / sqrt 2 over
    N = 1..8, an overestimate since it includes the trend). The mean of
    seeds 0 and 1 rose by 0.36 with a noise of 0.12 (3.2 times). The test asks
    the mean of seeds 0 and 1 for a rise of at least 0.25, at least 2.5 times
    the per-pass noise and at least 5 times the standard error of the late
    mean (noise / 2)."""
    series = []
    for seed in (0, 1):
        run = R.run_scene(tiny_scene(f"seed={seed}"), tmp_path / f"seed{seed}", passes=8, console=False)
        y = run.metrics_arrays()["segregation_index"]
        assert len(y) == 9 and np.all(np.isfinite(y))
        series.append(y)
        run.close()
    y = np.mean(series, axis=0)
    rise = y[5:].mean() - y[0]
    noise = np.std(np.diff(y[1:]), ddof=1) / np.sqrt(2)
    print(f"tiny Y_CM (mean of seeds 0, 1): {np.round(y, 3).tolist()}; rise {rise:.3f}, noise {noise:.3f}")
    assert rise >= 0.25, y
    assert rise >= 2.5 * noise, (rise, noise, y)
    assert rise >= 5 * noise / np.sqrt(len(y[5:])), (rise, noise, y)
