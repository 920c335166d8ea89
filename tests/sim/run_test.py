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

from bladeseg import analysis as A
from bladeseg import kinds as K
from bladeseg.sim import run as R
from bladeseg.sim.measure import blade_region, blade_z_of
from bladeseg import config as S
from support import same_metrics, tiny_scene

# tiny (seed 0) settles about 8 % shallower than its target h: the runner warns (tested below)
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
        # the run's one blade window, (behind + ahead) h long at every record
        rec = run.scene.record
        assert r["region_method"] == "window"
        assert r["region_length"] == pytest.approx((rec.region_behind + rec.region_ahead) * run.scene.h)
        assert r["n_large"] > 0 and r["n_small"] > 0
        # the blade is back where it started after each pass (an integer number of steps)
        assert r["blade_z"] == pytest.approx(rows[0]["blade_z"], abs=1e-9)
    assert rows[0]["region_method"] == "window"  # the same rule before the blade moves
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


def assert_settled_like_a_random_packing(scene, settle):
    """What a settled bed must be, from physics: a random packing of
    frictional spheres, no looser than random loose packing (phi ~ 0.55,
    Onoda & Liniger 1990) and no denser than the random close packing of a
    2:1 size mixture (below ~0.70); its depth follows from mass conservation,
    depth phi_measured = h phi_target (phi_target sets the particle count), to
    within a small radius (the free surface of a random packing is rough on
    the particle scale)."""
    assert 0.55 <= settle["packing_fraction"] <= 0.70, settle
    mass_conserving = scene.bed.packing_fraction / settle["packing_fraction"] * scene.h
    assert abs(settle["measured_depth"] - mass_conserving) < scene.bed.d_small / 2, settle


def test_create_reports_the_settled_bed_and_warns_about_its_depth(straight, tmp_path):
    """A particle count set for phi_target = 0.45 gives a depth of at most
    0.45/0.55 = 0.82 h plus the surface roughness (d_S/2 = 0.125 h here), more
    than 5 % shallower than h: the runner must warn."""
    assert_settled_like_a_random_packing(straight["scene"], straight["run"].settle)
    with pytest.warns(UserWarning, match="from the target h"):
        run = R.Run.create(tiny_scene("bed.packing_fraction=0.45"), tmp_path / "loose", passes=0,
                           console=False)
    run.run()
    assert_settled_like_a_random_packing(run.scene, run.settle)
    assert run.settle["depth_relative_error"] < -R.DEPTH_TOLERANCE
    assert [r["pass"] for r in R.read_metrics(tmp_path / "loose")] == [0]
    assert "WARNING" in (tmp_path / "loose" / "run.log").read_text()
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

def mixed_bed_spread(scene, particles, rng, draws=1000):
    """Standard deviation of Y_CM in a mixed bed of this size: the sizes (radius
    and kind together) shuffled over the particles' places outside the run's
    blade window (the particles Y_CM counts)."""
    bed = particles.kind < K.FIRST_KINEMATIC
    pos, rad, kind = particles.position[bed], particles.radius[bed], particles.kind[bed]
    window, _, _, _ = blade_region(scene, particles, blade_z_of(particles, scene.L_z))
    outside = window.outside(pos)
    pos, rad, kind = pos[outside], rad[outside], kind[outside]
    draws_y = []
    for _ in range(draws):
        o = rng.permutation(len(rad))
        draws_y.append(A.segregation_index(pos, rad[o], kind[o], scene.wall_top).segregation_index)
    return float(np.std(draws_y))


@pytest.mark.long  # beyond CI's time budget: ten passes of the tiny preset
def test_tiny_run_segregates(tmp_path):
    """Large particles rise, tested against the null hypothesis that the blade
    does not sort by size. Without a size-selective mechanism the blade could
    at most stir the bed towards a mixed state, whose Y_CM scatters about 0
    by finite-size sampling alone, with a spread sigma_0 computed here by
    shuffling the sizes over the final particles' places (0.19 for tiny's
    ~200 bed particles outside the blade window). Over n independent seeds, with Y_late the mean over
    passes 5-8 (treated as one draw, conservatively):

    * mean(Y_late) > z sigma_0 / sqrt(n): the end state is more segregated
      than a mixed bed of this size shows by chance;
    * mean(Y_late - Y_0) > z sqrt(2) sigma_0 / sqrt(n): the rise exceeds the
      sampling noise of two independent configurations;

    z = 3.09 is the one-sided normal quantile for p = 0.001. n = 4 seeds so
    that the rise test has power: measured (2 threads, f64) the per-seed rise
    was 0.30-0.52 (seeds 0-4) against sqrt(2) sigma_0 = 0.27; seeds 0-3 gave
    mean(Y_late) = 0.64 (threshold 0.29) and mean rise 0.49 (threshold 0.42)."""
    z = 3.09
    rng = np.random.default_rng(12345)
    late, rise, spread = [], [], []
    for seed in (0, 1, 2, 3):
        run = R.run_scene(tiny_scene(f"seed={seed}"), tmp_path / f"seed{seed}", passes=8, console=False)
        y = run.metrics_arrays()["segregation_index"]
        assert len(y) == 9 and np.all(np.isfinite(y))
        late.append(y[5:].mean())
        rise.append(y[5:].mean() - y[0])
        spread.append(mixed_bed_spread(run.scene, run.engine.particles(), rng))
        run.close()
    n = len(late)
    sigma0 = float(np.sqrt(np.mean(np.square(spread))))
    print(f"tiny: Y_late {np.round(late, 3).tolist()}, rise {np.round(rise, 3).tolist()}, "
          f"mixed-bed sigma_0 {sigma0:.3f}")
    assert np.mean(late) > z * sigma0 / np.sqrt(n), (late, sigma0)
    assert np.mean(rise) > z * np.sqrt(2) * sigma0 / np.sqrt(n), (rise, sigma0)
