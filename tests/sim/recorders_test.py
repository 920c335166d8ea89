"""Flow recorders in a tiny run: every recorder on, the documented shapes, the
recorded numbers against an independent recomputation from the run's own
states (captured at every frame), and a kill mid-pass (after a mid-pass
checkpoint, with files written after it) resumed bit for bit; the in-pass
sampling schedule on its own; a tracer band nobody starts in.

The tiny preset: 1000 steps per pass of dt = 0.2 ms (0.2 s) from step 3000,
L_z = 80 mm = 5 h, d_S = 4 mm, d_L = 8 mm; mean-speed and velocity-field
samples every 0.05 s = 250 steps, on the frames (every 0.05 s from the blade
start), trajectory samples every 0.01 s = 50 steps.
"""
import os
import signal
import subprocess
import sys
import textwrap
from types import SimpleNamespace

import numpy as np
import pytest

from bladeseg import analysis as A
from bladeseg import kinds as K
from bladeseg.io import flow as F
from bladeseg.particles import ParticleArrays
from bladeseg.sim import run as R
from bladeseg.sim.recorders import PassSampling
from bladeseg.sim.recorders_tracers import DisplacementRecorder, TrajectoryRecorder
from bladeseg.sim.triggers import Moment
from bladeseg.sim.writer import PassRecord
from support import same_metrics, tiny_scene

# xdist_group: every test of the module on one worker, so its module fixture (real runs) is computed once
pytestmark = [pytest.mark.filterwarnings("ignore:.*measured settled depth:UserWarning"),
              pytest.mark.xdist_group("recorders")]

RECORD = ("record.mean_speed=true", "record.displacement=true", "record.velocity_field_passes=[1,2]",
          "record.trajectory_passes=[1,2]", "record.layer_passes=[0,2]",
          "record.trajectory_bands=[[0.2,0.5],[0.5,0.9]]", "run.frames_every=0.05",
          "run.checkpoint_every_passes=0", "record.sample_interval=0.05")
FILES = ("velocity_field.npz", "mean_speed.csv", "displacement.csv", "bump.npz", "bump.csv", "layer.npz",
         "layer.csv", "trajectories_pass0001.npz", "trajectories_pass0002.npz")


def flow_files(run_dir):
    d = F.flow_dir(run_dir)
    return sorted(p.name for p in d.iterdir() if not p.name.startswith("."))


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    out = tmp_path_factory.mktemp("flow_straight")
    run = R.Run.create(tiny_scene(*RECORD), out, passes=2, console=False, frames=False)
    states = {}
    run.frame_callbacks.append(lambda engine: states.setdefault(engine.step_count, engine.particles()))
    run.run()
    result = {"dir": out, "positions": run.engine.positions(), "metrics": R.read_metrics(out), "scene": run.scene,
              "states": states, "start": run.blade_start_step, "steps_per_pass": run.steps_per_pass}
    run.close()
    return result


def test_every_recorder_writes_its_documented_shapes(straight):
    out, sc = straight["dir"], straight["scene"]
    assert flow_files(out) == sorted(FILES)
    n_z = round(sc.L_z / sc.bed.d_small)  # 20 cells of d_S tile L_z
    v = F.read_velocity_field(out)
    n_y = len(v["y"])
    assert v["z_rel"].shape == (n_z,) and n_y == int(np.ceil(2 * sc.h / sc.bed.d_small - 1e-9))
    for key in ("v_x", "v_y", "v_z", "count"):
        assert v[key].shape == (n_y, n_z), key
    assert list(v["passes"]) == [1, 2] and float(v["window_seconds"]) == 0.1
    # 2 passes of 0.2 s in 0.1 s windows: 4 windows
    assert int(v["windows"]) == 4
    assert np.isnan(v["v_z"][v["count"] == 0]).all() and np.isfinite(v["v_z"][v["count"] > 0]).all()
    assert all(float(v[k]) == pytest.approx(x) for k, x in (("h_b", sc.h_b), ("v_b", sc.blade.speed),
                                                             ("h", sc.h), ("L_z", sc.L_z)))
    ms = F.read_mean_speed(out)
    # samples at the pass start and every 250 steps inside (3); the end state opens the next pass
    assert list(ms["pass"]) == [1, 2] and list(ms["samples"]) == [4, 4]
    assert ms["z_rel_max"][0] == pytest.approx(1.55 * sc.h)
    d = F.read_displacement(out)
    assert len(d["pass"]) == 2 * 2 * 2  # passes x bands x species
    for n, tr in F.read_trajectories(out).items():
        n_tr = len(tr["particle"])
        assert tr["t"].shape == (21,) and tr["z"].shape == (21, n_tr) and tr["y"].shape == (21, n_tr), n
        assert tr["t"][-1] == pytest.approx(sc.pass_time) and tr["bands"].shape == (2, 2)
        np.testing.assert_array_equal(tr["z"][0], tr["z0"])
        # unwrapped: consecutive samples never jump by a period
        assert n_tr == 0 or np.abs(np.diff(tr["z"], axis=0)).max() < 0.5 * sc.L_z
    b = F.read_bump(out)
    assert list(b["passes"]) == [0, 1, 2] and b["height"].shape == (3, n_z) and b["z_rel"].shape == (n_z,)
    assert b["bump_height"].shape == (3,)
    lay = F.read_layer(out)
    assert list(lay["passes"]) == [0, 2] and lay["thickness"].shape == (2, len(lay["z"]))
    rows = straight["metrics"]
    assert {r["region_rule"] for r in rows} == {"blade window 0.5 h behind to 1 h ahead of the blade, every record"}
    assert {r["region_method"] for r in rows} == {"window"}
    assert len({round(r["region_length"], 12) for r in rows}) == 1  # the same window at N = 0 and later


def periodic(dz, L_z):
    """Minimum-image streamwise distance (the test's own, not the package's)."""
    return (np.asarray(dz) + 0.5 * L_z) % L_z - 0.5 * L_z


def blade_z(p):
    return float(p.position[p.kind == K.BLADE, 2][0])


def tracers(sc, p, band, code):
    """Indices starting in ``band`` (y0/h) and the trajectory window ahead of the blade, by plain numpy."""
    y_rel = (p.position[:, 1] - sc.wall_top) / sc.h
    z_rel = periodic(p.position[:, 2] - blade_z(p), sc.L_z)
    lo, hi = sc.record.trajectory_window
    return np.flatnonzero((p.kind == code) & (y_rel >= band[0]) & (y_rel <= band[1])
                          & (z_rel >= lo * sc.h) & (z_rel <= hi * sc.h))


def pass_states(straight, n):
    """The run's states at the frames of pass ``n``: its start and every 250 steps up to its end."""
    first = straight["start"] + (n - 1) * straight["steps_per_pass"]
    steps = range(first, first + straight["steps_per_pass"] + 1, 250)
    return [straight["states"][s] for s in steps]


def test_mean_speed_is_the_mean_over_the_pass_samples_each_state_once(straight):
    """mean_speed.csv = the mean of analysis.mean_speed over the states at the
    pass start, +250, +500 and +750 steps (the frames, captured by the test);
    the end state belongs to the next pass, so including it (the earlier
    double count) would shift the value."""
    sc, ms = straight["scene"], F.read_mean_speed(straight["dir"])
    for n, got in zip(ms["pass"], ms["mean_speed_over_vb"]):
        states = pass_states(straight, n)[:-1]
        expected = np.mean([A.mean_speed(p.position, p.velocity, p.kind, blade_z(p), sc.L_z, sc.h, sc.blade.speed)
                            for p in states])
        assert got == pytest.approx(expected, rel=1e-12), n


def test_displacement_and_trajectories_follow_the_tracers_of_the_saved_states(straight):
    """Tracers chosen from the pass-start state by the band and window rules
    (recomputed here); displacement.csv's counts, mean and std of
    (y_end - y0)/h_b over them; the trajectories' samples at the frames are
    those particles' positions in the saved states (z unwrapped: equal modulo L_z)."""
    sc, out = straight["scene"], straight["dir"]
    d = F.read_displacement(out)
    trajectories = F.read_trajectories(out)
    assert sorted(trajectories) == [1, 2]
    for n in (1, 2):
        states = pass_states(straight, n)
        start, end = states[0], states[-1]
        tr = trajectories[n]
        for b, band in enumerate(sc.record.trajectory_bands):
            for code in (K.SMALL, K.LARGE):
                idx = tracers(sc, start, band, code)
                row = (d["pass"] == n) & (d["band"] == b) & (d["species"] == code)
                assert row.sum() == 1 and int(d["n_tracers"][row][0]) == len(idx), (n, b, code)
                sel = (tr["band"] == b) & (tr["species"] == code)
                assert sorted(tr["particle"][sel]) == sorted(idx), (n, b, code)
                if len(idx):
                    dy = (end.position[idx, 1] - start.position[idx, 1]) / sc.h_b
                    assert d["mean_dy_over_hb"][row][0] == pytest.approx(dy.mean(), rel=1e-12, abs=1e-15)
                    assert d["std_dy_over_hb"][row][0] == pytest.approx(dy.std(), rel=1e-12, abs=1e-15)
                else:
                    assert np.isnan(d["mean_dy_over_hb"][row][0])
        assert (d["n_tracers"][d["pass"] == n] > 0).any(), "the bands hold no tracer: the test checks nothing"
        # samples every 50 steps: every fifth is a frame
        for j, p in enumerate(states):
            np.testing.assert_array_equal(tr["y"][5 * j], p.position[tr["particle"], 1])
            np.testing.assert_allclose(periodic(tr["z"][5 * j] - p.position[tr["particle"], 2], sc.L_z), 0.0,
                                       atol=1e-12)


def test_bump_height_is_one_definition_in_metrics_and_bump_csv(straight):
    """metrics.csv's bump_height and flow/bump.csv's are the same number at
    every record: the highest surface bin within L_z/8 behind to L_z/4 ahead
    of the blade, above the level (the blade raises it; a bin far from the
    blade is not the bump)."""
    sc, rows = straight["scene"], straight["metrics"]
    b = F.read_bump(straight["dir"])
    assert list(b["passes"]) == [r["pass"] for r in rows]
    for r, bump, where in zip(rows, b["bump_height"], b["bump_z_rel"]):
        assert r["bump_height"] == bump, r["pass"]
        assert -sc.L_z / 8 <= where <= sc.L_z / 4


def test_layer_statistics_leave_out_the_blade_window(straight):
    """layer.csv's mean thickness is the mean over the d_L columns whose
    centre lies outside the run's blade window (0.5 h behind to 1 h ahead
    of the blade, recomputed here); the columns are d_L wide."""
    sc = straight["scene"]
    lay = F.read_layer(straight["dir"])
    assert len(lay["z"]) == round(sc.L_z / sc.bed.d_large)
    for n, bz, thickness, mean in zip(lay["passes"], lay["blade_z"], lay["thickness"], lay["mean_thickness"]):
        rel = periodic(lay["z"] - bz, sc.L_z)
        outside = (rel < -sc.record.region_behind * sc.h) | (rel > sc.record.region_ahead * sc.h)
        assert 0 < outside.sum() < len(outside), n
        assert mean == pytest.approx(thickness[outside].mean(), rel=1e-12, abs=1e-15), n


def test_tracer_bands_nobody_starts_in_record_empty_tracks(tmp_path):
    """A band above the bed's surface (y0/h from 3 to 4) selects no tracer:
    the pass's trajectory file holds (n_t, 0) arrays and the displacement rows
    say 0 tracers, NaN mean; the run is not stopped."""
    sc = tiny_scene("record.trajectory_bands=[[3.0,4.0]]")
    n_bed = 30
    rng = np.random.default_rng(0)
    position = np.column_stack([rng.uniform(0, sc.L_x, n_bed), sc.wall_top + rng.uniform(0, sc.h, n_bed),
                                rng.uniform(0, sc.L_z, n_bed)])
    position = np.vstack([position, [0.5 * sc.L_x, sc.wall_top + 0.5 * sc.h_b, 0.01]])
    kind = np.r_[np.full(n_bed, K.SMALL), K.BLADE]
    p = ParticleArrays(position, np.full(n_bed + 1, 2e-3), kind, np.zeros_like(position))
    engine = SimpleNamespace(time=0.0, particles=lambda: p)
    run = SimpleNamespace(engine=engine, out_dir=tmp_path, blade_start_step=0, steps_per_pass=100)
    recorders = (TrajectoryRecorder(sc, [1], interval=50 * sc.dt), DisplacementRecorder(sc))
    for rec in recorders:
        rec.attach(run)
    # the pass-0 record (pass 1 starts), a sampling step, the pass-1 record (pass 1 ends)
    for step, moment_, record in ((0, Moment("pass", 0, 0.0, 0, 1, sc.dt), PassRecord(0, p, {}, {})),
                                  (50, Moment("step", 50, 50 * sc.dt, 0, 1, sc.dt), None),
                                  (100, Moment("pass", 100, 100 * sc.dt, 1, 1, sc.dt), PassRecord(1, p, {}, {}))):
        engine.time = step * sc.dt
        for rec in recorders:
            rec.write(run, moment_, record)
    tr = F.read_trajectories(tmp_path)[1]
    assert tr["t"].shape == (3,) and tr["z"].shape == (3, 0) and tr["y"].shape == (3, 0)
    assert tr["particle"].shape == (0,) and tr["z0"].shape == (0,)
    d = F.read_displacement(tmp_path)
    assert list(d["n_tracers"]) == [0, 0] and np.isnan(d["mean_dy_over_hb"]).all()


@pytest.mark.long  # CI: resume bit-exact in run_test, the trajectory writer's crash and Ctrl-C resumes
def test_kill_mid_pass_and_resume_is_bit_exact_for_every_flow_file(straight, tmp_path):
    """In another process: a checkpoint in the middle of pass 1 (step +500, a
    sampling step), then SIGKILL in the middle of pass 2 (step +1500), after
    pass 1's rows and files were written. The resume rolls them back, restores
    the accumulators of half a pass, and every flow file ends identical (bytes
    of the CSVs, arrays of the npz) to the uninterrupted run's."""
    out = tmp_path / "killed"
    tiny_scene(*RECORD).to_toml(tmp_path / "scene.toml")
    script = textwrap.dedent(f"""
        import os, signal
        from bladeseg import runtime
        runtime.init(arch="cpu", precision="f64", threads=2)
        from bladeseg.sim import run as R
        from bladeseg import config as S
        run = R.Run.create(S.Scene.from_toml({str(tmp_path / 'scene.toml')!r}), {str(out)!r}, passes=2,
                           console=False, frames=False)
        frames = []
        def frame(engine):
            frames.append(engine.step_count)
            if len(frames) == 3:
                run.checkpoint()
            if len(frames) == 7:
                os.kill(os.getpid(), signal.SIGKILL)
        run.frame_callbacks.append(frame)
        run.run()
    """)
    proc = subprocess.run([sys.executable, "-c", script], env=dict(os.environ), capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]
    assert F.read_mean_speed(out)["pass"].tolist() == [1]  # written after the checkpoint
    resumed = R.Run.resume(out, console=False, frames=False)
    assert resumed.passes_done == 0
    assert F.read_mean_speed(out) is not None and len(F.read_mean_speed(out)["pass"]) == 0
    resumed.run()
    np.testing.assert_array_equal(resumed.engine.positions(), straight["positions"])
    same_metrics(R.read_metrics(out), straight["metrics"])
    resumed.close()
    assert flow_files(out) == flow_files(straight["dir"])
    for name in FILES:
        a, b = F.flow_dir(out) / name, F.flow_dir(straight["dir"]) / name
        if name.endswith(".csv"):
            assert a.read_bytes() == b.read_bytes(), name
        else:
            za, zb = F.load_npz(a), F.load_npz(b)
            assert sorted(za) == sorted(zb), name
            for k in za:
                np.testing.assert_array_equal(za[k], zb[k], err_msg=f"{name}:{k}")


def moment(kind, step, n_done=0):
    return Moment(kind, step, 0.0, n_done, 10, 1e-3)


def test_pass_sampling_fires_inside_chosen_passes_only():
    """Blade start at step 100, 40 steps per pass, every 15 steps, passes 2 and 4:
    inside pass 2 (steps 140-180) at 155 and 170; inside pass 4 at 235 and 250;
    at the records ending passes 1-4 (starting or ending a chosen pass)."""
    t = PassSampling([2, 4], 15)
    t.configure(100, 40)
    fired = [s for s in range(100, 300) if t(moment("step", s))]
    assert fired == [155, 170, 235, 250]
    assert [n for n in range(6) if t(moment("pass", 0, n))] == [1, 2, 3, 4]
    nxt, s = [], 100
    while True:
        s = t.next_step(moment("step", s))
        if s is None:
            break
        nxt.append(s)
    assert nxt == fired
    every_pass = PassSampling(None, 15)
    every_pass.configure(0, 40)
    assert [s for s in range(0, 81) if every_pass(moment("step", s))] == [15, 30, 55, 70]
    assert not every_pass(moment("start", 15))
