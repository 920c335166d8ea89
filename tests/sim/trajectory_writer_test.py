"""The trajectory of a run (``run.dump_every``): the dump and the VTK series
hold the engine's state at every dump step, the image flags unwrap the
periodic paths the engine followed, a resumed run writes the uninterrupted
run's files byte for byte, and a scene without a trajectory compiles no
counter and writes no file.

Runs of the ``tiny`` preset (603 particles, dt = 0.2 ms, 1000 steps per
pass, blade at 0.4 m/s), the settled-bed cache shared within this module.
The dump is read by the parser of ``tests/io/trajectory_test.py``, written
from the LAMMPS dump format, not by the project's reader.
"""
import shutil
from pathlib import Path

import numpy as np
import pytest

from bladeseg import kinds as K
from bladeseg.engine.images import image_flags
from bladeseg.io import trajectory as T
from bladeseg.sim import run as R
from bladeseg.sim.rundir import project_files
from bladeseg.sim.triggers import EverySimSeconds, Trigger
from bladeseg.sim.writer import Writer
from lammps_dump import parse_lammps_dump
from support import same_metrics, tiny_scene

# xdist_group: every test of the module on one worker, so its module fixture (real runs) is computed once
pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore:.*measured settled depth:UserWarning"),
              pytest.mark.xdist_group("trajectory_writer")]

DUMP_EVERY = 0.005   # s: 25 steps of 0.2 ms, 40 frames per pass
SAMPLE_STEPS = 5     # the test's own record of the engine: every 5 steps (<= 1 mm of travel at 1 m/s)
PASSES = 2


def trajectory_files(out: Path) -> dict:
    """Every trajectory file of a run directory: relative name -> bytes."""
    files = [out / T.DUMP_FILE, out / T.SERIES_FILE] + sorted((out / T.FRAMES_DIR).iterdir())
    return {str(f.relative_to(out)): f.read_bytes() for f in files}


class EngineRecord(Writer):
    """Reads the engine every ``SAMPLE_STEPS`` steps from the blade start:
    keeps its unwrapped positions (the sum of minimum-image displacements
    between samples, continuous by construction) and, at the dump steps, the
    state the trajectory must hold."""
    name = "engine_record"

    def __init__(self, scene, dump_steps):
        super().__init__(EverySimSeconds(SAMPLE_STEPS * scene.dt, scene.dt))
        self.dump_steps, self.prev, self.unwrapped, self.at, self.largest_step = dump_steps, None, None, {}, 0.0

    def attach(self, run):
        self.trigger.start_at(run.blade_start_step)
        self.start, self.box = run.blade_start_step, run.engine.box.lengths

    def write(self, run, moment, record):
        e = run.engine
        p = e.positions()
        if self.prev is None:
            self.unwrapped = p.copy()
        else:
            d = p - self.prev
            d[:, [0, 2]] -= self.box[[0, 2]] * np.round(d[:, [0, 2]] / self.box[[0, 2]])
            self.largest_step = max(self.largest_step, float(np.abs(d).max()))
            self.unwrapped = self.unwrapped + d
        self.prev = p
        if (e.step_count - self.start) % self.dump_steps == 0:
            self.at[e.step_count] = {"position": p, "velocity": e.velocities(), "omega": e.angular_velocities(),
                                     "image": image_flags(e), "unwrapped": self.unwrapped.copy()}


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """Two passes uninterrupted, checkpoints after each; the pass-1 checkpoint
    is kept aside (copied while pass 2 is recorded, before it is replaced)."""
    base = tmp_path_factory.mktemp("trajectory")
    out = base / "straight"
    scene = tiny_scene(f"run.dump_every={DUMP_EVERY}", "run.checkpoint_every_passes=1")
    run = R.Run.create(scene, out, passes=PASSES, console=False, frames=False)
    dump_steps = int(round(DUMP_EVERY / scene.dt))
    record = run.add_writer(EngineRecord(scene, dump_steps))

    def keep_checkpoint(run, row):
        # the checkpoint writer fires after the pass callbacks: at pass 2's the file is pass 1's
        if row["pass"] == 2:
            shutil.copy(out / "checkpoint.npz", base / "pass1_checkpoint.npz")

    run.pass_callbacks.append(keep_checkpoint)
    run.run()
    result = {"out": out, "base": base, "record": record, "dump_steps": dump_steps, "scene": run.scene,
              "start": run.blade_start_step, "dt": run.engine.dt, "box": run.engine.box.lengths,
              "kind": run.engine.particles().kind, "radius": run.engine.particles().radius,
              "fields": run.engine.memory_fields(), "files": trajectory_files(out), "metrics": R.read_metrics(out)}
    run.close()
    yield result


def test_frames_hold_the_engine_state_at_every_dump_step(straight):
    s = straight
    frames = parse_lammps_dump((s["out"] / T.DUMP_FILE).read_text())
    steps = [s["start"] + k * s["dump_steps"] for k in range(PASSES * 1000 // s["dump_steps"] + 1)]
    assert s["dump_steps"] == 25 and len(steps) == 81
    assert [f["timestep"] for f in frames] == steps
    assert [f["time"] for f in frames] == [step * s["dt"] for step in steps]
    assert sorted(s["record"].at) == steps
    n = len(s["kind"])
    for f, step in zip(frames, steps):
        want = s["record"].at[step]
        assert f["n"] == n and f["boundary"] == ["pp", "ff", "pp"]
        np.testing.assert_array_equal(f["box"], np.column_stack([np.zeros(3), s["box"]]))
        np.testing.assert_array_equal(f["id"], np.arange(1, n + 1))
        np.testing.assert_array_equal(f["type"], s["kind"] + 1)
        # 9 significant digits: within half a unit of the 9th digit of each value
        for cols, value in ((("x", "y", "z"), want["position"]), (("vx", "vy", "vz"), want["velocity"]),
                            (("omegax", "omegay", "omegaz"), want["omega"]), (("radius",), s["radius"][:, None])):
            np.testing.assert_allclose(np.column_stack([f[c] for c in cols]), value, rtol=5e-9, atol=0)
        np.testing.assert_array_equal(np.column_stack([f[c] for c in ("ix", "iy", "iz")]), want["image"])


def test_vtk_series_lists_every_frame_with_its_time_and_meshio_reads_them(straight):
    import json
    meshio = pytest.importorskip("meshio", reason="meshio reads the legacy VTK frames independently")
    s = straight
    series = json.loads((s["out"] / T.SERIES_FILE).read_text())
    steps = sorted(s["record"].at)
    assert series["file-series-version"] == "1.0"
    assert series["files"] == [{"name": f"trajectory/frame_{k:06d}.vtk", "time": step * s["dt"]}
                               for k, step in enumerate(steps)]
    for entry, step in zip(series["files"][::10], steps[::10]):
        mesh = meshio.read(s["out"] / entry["name"])
        want = s["record"].at[step]
        np.testing.assert_array_equal(mesh.points, want["position"])  # binary f64: exact
        np.testing.assert_array_equal(mesh.point_data["velocity"], want["velocity"])
        np.testing.assert_array_equal(mesh.point_data["angular_velocity"], want["omega"])
        np.testing.assert_array_equal(mesh.point_data["image"], want["image"])
        np.testing.assert_array_equal(mesh.point_data["kind"].ravel(), s["kind"])


def test_image_flags_unwrap_the_paths_the_engine_followed(straight):
    s = straight
    record, box = s["record"], s["box"]
    # the record's own unwrapping is sound: no particle moves near half a box between its samples
    assert record.largest_step < 0.25 * box[0]
    frames = parse_lammps_dump((s["out"] / T.DUMP_FILE).read_text())
    wrapped = np.array([np.column_stack([f["x"], f["y"], f["z"]]) for f in frames])
    image = np.array([np.column_stack([f["ix"], f["iy"], f["iz"]]) for f in frames])
    unwrapped = wrapped + image * box
    free = s["kind"] < K.FIRST_KINEMATIC
    # the run does cross the periodic boundaries: free spheres wrap in x and z, the blade in z
    assert np.any(image[-1][free][:, 0] != 0) and np.any(image[-1][free][:, 2] != 0)
    assert np.all(image[-1][s["kind"] == K.BLADE][:, 2] != 0) and not np.any(image[:, :, 1])
    jumps = np.abs(np.diff(wrapped, axis=0))
    assert jumps[:, :, [0, 2]].max() > 0.5 * box[0]  # the wrapped paths jump by about a box length
    assert np.abs(np.diff(unwrapped, axis=0)).max() < 0.25 * box[0]  # the unwrapped ones do not
    # and they are the engine's displacements: two printed positions (<= 0.08 m, 9 digits) apart
    tracked = np.array([record.at[step]["unwrapped"] for step in sorted(record.at)])
    np.testing.assert_allclose(unwrapped - unwrapped[0], tracked - tracked[0], rtol=0, atol=1e-9)


def test_a_resume_after_a_crash_cuts_the_trajectory_back_and_writes_it_again(straight):
    """The pass-1 checkpoint put back over a finished run (what a kill during
    pass 2 leaves, plus a frame cut short at the end of the dump): the resume
    removes the later frames and the run ends with the uninterrupted files."""
    s = straight
    out = s["base"] / "crashed"
    shutil.copytree(s["out"], out)
    shutil.copy(s["base"] / "pass1_checkpoint.npz", out / "checkpoint.npz")
    with open(out / T.DUMP_FILE, "ab") as f:
        f.write(b"ITEM: TIME\n0.9\nITEM: TIMESTEP\n45")
    resumed = R.Run.resume(out, console=False, frames=False)
    assert resumed.writer("trajectory").frames == 41  # frames 0..40: steps up to the end of pass 1
    assert len(list((out / T.FRAMES_DIR).iterdir())) == 41
    assert len(parse_lammps_dump((out / T.DUMP_FILE).read_text())) == 41
    resumed.run()
    resumed.close()
    assert trajectory_files(out) == s["files"]


class AtStep(Trigger):
    """Fires once, at ``step``."""

    def __init__(self, step):
        self.step, self.done = step, False

    def __call__(self, moment):
        return moment.kind == "step" and moment.step >= self.step and not self.done

    def next_step(self, moment):
        return None if self.done else self.step

    def fired(self, moment):
        self.done = True


class CtrlC(Writer):
    name = "ctrl_c"

    def write(self, run, moment, record):
        raise KeyboardInterrupt


def test_ctrl_c_at_a_dump_step_and_resume_give_the_uninterrupted_trajectory(straight, tmp_path):
    """Ctrl-C right after the frame of step 1500 (blade time 0.3 s) is written:
    the checkpoint counts it, the resume does not write it twice."""
    s = straight
    out = tmp_path / "interrupted"
    run = R.Run.create(s["scene"], out, console=False, frames=False)
    run.add_writer(CtrlC(AtStep(run.blade_start_step + 1500)))
    with pytest.raises(R.RunInterrupted):
        run.run()
    assert run.writer("trajectory").frames == 61
    run.close()
    resumed = R.Run.resume(out, console=False, frames=False)
    resumed.run()
    resumed.close()
    assert trajectory_files(out) == s["files"]


def test_the_trajectory_files_are_the_projects(straight, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(straight["out"], out)
    (out / T.FRAMES_DIR / "notes.txt").write_text("mine")
    names = {str(f.relative_to(out)) for f in project_files(out)}
    assert {T.DUMP_FILE, T.SERIES_FILE, "trajectory/frame_000000.vtk", "trajectory/frame_000080.vtk"} <= names
    assert "trajectory/notes.txt" not in names


def test_without_dump_every_no_counter_is_compiled_and_no_file_written(straight, tmp_path):
    """And the counter changes nothing else: the same records with it or without."""
    assert "image" in straight["fields"]  # the switch on allocates it
    run = R.Run.create(tiny_scene(), tmp_path / "plain", passes=PASSES, console=False, frames=False)
    run.run()
    same_metrics(R.read_metrics(tmp_path / "plain"), straight["metrics"])
    assert "image" not in run.engine.memory_fields()
    assert "state.image" not in run.engine.state_dict()
    assert run.writer("trajectory") is None
    with pytest.raises(ValueError, match="counts no periodic wraps"):
        image_flags(run.engine)
    run.close()
    left = [f.name for f in (tmp_path / "plain").iterdir()]
    assert not {T.DUMP_FILE, T.SERIES_FILE, T.FRAMES_DIR} & set(left)


def test_a_resume_whose_dump_lost_frames_is_refused_and_changes_nothing(straight):
    """A dump shorter than the checkpoint counts (cut by hand, restored from an
    old copy): the resume refuses in one message naming it, before any writer
    rolled anything back."""
    s = straight
    out = s["base"] / "short_dump"
    shutil.copytree(s["out"], out)
    shutil.copy(s["base"] / "pass1_checkpoint.npz", out / "checkpoint.npz")  # metrics.csv has a pass to cut
    dump = out / T.DUMP_FILE
    with open(dump, "r+b") as f:
        f.truncate(1000)
    before = {f: f.read_bytes() for f in project_files(out)}
    with pytest.raises(R.RunError, match=r"cannot resume .*trajectory\.dump holds 1000 bytes.*nothing was changed"):
        R.Run.resume(out, console=False, frames=False)
    assert {f: f.read_bytes() for f in project_files(out)} == before
