"""Flow recorders in a tiny run: every recorder on, the documented shapes, and
a kill mid-pass (after a mid-pass checkpoint, with files written after it)
resumed bit for bit; the in-pass sampling schedule on its own.

The tiny preset: 1000 steps per pass of dt = 0.2 ms (0.2 s), L_z = 80 mm,
d_S = 4 mm; samples every 0.01 s = 50 steps.
"""
import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from bladeseg.io import flow as F
from bladeseg.sim import run as R
from bladeseg.sim.recorders import PassSampling
from bladeseg.sim.triggers import Moment
from support import same_metrics, tiny_scene

pytestmark = pytest.mark.filterwarnings("ignore:.*measured settled depth:UserWarning")

RECORD = ("record.mean_speed=true", "record.displacement=true", "record.velocity_field_passes=[1,2]",
          "record.trajectory_passes=[2]", "record.layer_passes=[0,2]",
          "record.trajectory_bands=[[0.2,0.5],[0.5,0.9]]", "run.frames_every=0.05",
          "run.checkpoint_every_passes=0")
FILES = ("velocity_field.npz", "mean_speed.csv", "displacement.csv", "bump.npz", "bump.csv", "layer.npz",
         "layer.csv", "trajectories_pass0002.npz")


def flow_files(run_dir):
    d = F.flow_dir(run_dir)
    return sorted(p.name for p in d.iterdir() if not p.name.startswith("."))


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    out = tmp_path_factory.mktemp("flow_straight")
    run = R.Run.create(tiny_scene(*RECORD), out, passes=2, console=False, frames=False)
    run.run()
    result = {"dir": out, "positions": run.engine.positions(), "metrics": R.read_metrics(out), "scene": run.scene}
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
    # samples at the pass start, every 50 steps inside (19), and at its end
    assert list(ms["pass"]) == [1, 2] and list(ms["samples"]) == [21, 21]
    assert ms["z_rel_max"][0] == pytest.approx(1.55 * sc.h) and (ms["mean_speed_over_vb"] > 0).all()
    d = F.read_displacement(out)
    assert len(d["pass"]) == 2 * 2 * 2  # passes x bands x species
    assert d["n_tracers"].sum() > 0
    tr = F.read_trajectories(out)[2]
    n_tr = len(tr["particle"])
    assert n_tr > 0 and tr["t"].shape == (21,) and tr["z"].shape == (21, n_tr) and tr["y"].shape == (21, n_tr)
    assert tr["t"][-1] == pytest.approx(sc.pass_time) and tr["bands"].shape == (2, 2)
    np.testing.assert_array_equal(tr["z"][0], tr["z0"])
    # unwrapped: consecutive samples never jump by a period
    assert np.abs(np.diff(tr["z"], axis=0)).max() < 0.5 * sc.L_z
    b = F.read_bump(out)
    assert list(b["passes"]) == [0, 1, 2] and b["height"].shape == (3, n_z) and b["z_rel"].shape == (n_z,)
    assert b["bump_height"].shape == (3,)
    lay = F.read_layer(out)
    assert list(lay["passes"]) == [0, 2] and lay["thickness"].shape == (2, len(lay["z"]))
    rows = straight["metrics"]
    assert {r["region_rule"] for r in rows} == {"blade window 0.5 h behind to 1 h ahead of the blade, every record"}
    assert {r["region_method"] for r in rows} == {"window"}
    assert len({round(r["region_length"], 12) for r in rows}) == 1  # the same window at N = 0 and later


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
