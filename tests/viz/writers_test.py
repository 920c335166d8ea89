"""Frames, movie and notebook writers driven directly (no run loop): a run
stand-in holds a settled ``tiny`` engine (frames every 0.05 s = 250 steps of
0.2 ms), the moments are built by hand, frames are 320 px wide (numpy backend)."""
from pathlib import Path

import imageio.v3 as iio
import pytest

from bladeseg import config as S
from bladeseg.runtime import ensure_init
from bladeseg.sim.triggers import EverySimSeconds, Moment, Never
from bladeseg.sim.writer import CheckpointView, PassRecord
from bladeseg.viz import frames as F
from bladeseg.viz import movie, notebook

pytestmark = pytest.mark.filterwarnings("ignore:.*measured settled depth:UserWarning")
EVERY_STEPS = 250


class RunStandIn:
    """What writers read of a :class:`bladeseg.sim.run.Run`."""

    def __init__(self, scene, engine, out_dir):
        self.scene, self.engine, self.out_dir = scene, engine, Path(out_dir)
        self.blade_start_step = engine.step_count
        self.steps_per_pass = scene.steps_per_pass
        self.lines = []

    def log(self, message):
        self.lines.append(message)


def moment(run, kind="step", pass_number=0):
    e = run.engine
    return Moment(kind, e.step_count, e.time, pass_number, 2, run.scene.dt)


@pytest.fixture(scope="module")
def engine():
    from bladeseg.sim import settle
    ensure_init()
    scene = S.preset("tiny").with_overrides(["run.frames_every=0.05"])
    engine, _ = settle.settled_engine(scene, log=lambda m: None)
    return scene, engine


def test_frame_writer_schedule_files_index_rollback_and_numbering(engine, tmp_path):
    scene, eng = engine
    run = RunStandIn(scene, eng, tmp_path)
    start = eng.step_count
    writer = F.FrameWriter(width=320, backend="numpy")
    assert writer.trigger is None
    writer.attach(run)
    assert isinstance(writer.trigger, EverySimSeconds) and writer.trigger.every_steps == EVERY_STEPS
    assert writer.trigger.next_step(moment(run)) == start
    for _ in range(3):
        now = moment(run)
        assert writer.trigger(now)
        writer.write(run, now, None)
        assert writer.trigger(moment(run))            # still due until the run marks it written
        writer.trigger.fired(now)                     # (the run loop does so after write)
        assert not writer.trigger(moment(run))        # once per step it fires at
        eng.step(EVERY_STEPS)
    names = sorted(p.name for p in (tmp_path / "frames").glob("frame_*.png"))
    assert names == [f"frame_{k:06d}.png" for k in range(3)]
    rows = F.read_index(tmp_path / "frames")
    assert [r["frame"] for r in rows] == [0, 1, 2]
    assert [r["step"] for r in rows] == [start + EVERY_STEPS * k for k in range(3)]
    assert [r["pass"] for r in rows] == [0, 0, 0]
    assert iio.imread(tmp_path / "frames" / names[0]).shape[1] == 320
    assert writer.timing.frames == 3 and writer.count == 3

    # A resume from a checkpoint at the second frame's step drops the third frame.
    notes = writer.rollback(tmp_path, CheckpointView(passes_done=0, step=start + EVERY_STEPS, n_records=1,
                                                     state={}))
    assert notes == [f"removed 1 frames written after the checkpoint (step {start + EVERY_STEPS})"]
    assert writer.next_number == 2 and len(F.read_index(tmp_path / "frames")) == 2
    assert writer.rollback(tmp_path, CheckpointView(0, start + EVERY_STEPS, 1, {})) == []
    again = F.FrameWriter(F.frames_trigger(scene, start), width=320, backend="numpy")
    again.attach(run)
    assert again.next_number == 2                     # numbering continues after the index
    assert again(eng) == F.frame_path(tmp_path / "frames", 2)      # a frame of the engine now
    again.close()

    writer.finish(run, interrupted=False)
    assert run.lines[-1].startswith("frames: 3 written in this process") and "numpy backend" in run.lines[-1]
    writer.close()
    assert writer.renderer is None


def test_frames_trigger_without_frames_every_never_fires():
    scene = S.preset("tiny")
    assert not scene.run.frames_every
    assert isinstance(F.frames_trigger(scene, 0), Never)
    with pytest.raises(TypeError):
        F.FrameWriter("not a trigger")


def test_movie_writer_at_the_end_of_a_run_with_frames(engine, tmp_path):
    scene, eng = engine
    run = RunStandIn(scene, eng, tmp_path)
    writer = movie.MovieWriter(fps=10)
    assert isinstance(writer.trigger, Never) and writer.name == "movie"
    writer.finish(run, interrupted=False)              # no frames: no movie
    assert not (tmp_path / "movie.mp4").exists() and run.lines == []
    frames = F.FrameWriter(width=320, backend="numpy")
    frames.attach(run)
    for _ in range(2):
        frames.write_frame(eng)
    frames.close()
    writer.finish(run, interrupted=True)
    assert not (tmp_path / "movie.mp4").exists()
    run.make_movie = False                             # bladeseg run --no-movie
    writer.finish(run, interrupted=False)
    assert not (tmp_path / "movie.mp4").exists()
    run.make_movie = True
    writer.finish(run, interrupted=False)
    assert iio.imread(tmp_path / "movie.mp4").shape[0] == 2
    assert run.lines[-1].startswith("movie: movie.mp4 from 2 frames at 10 fps")
    with pytest.raises(ValueError, match="fps"):
        movie.MovieWriter(fps=0)


def test_notebook_watcher_as_writer_and_as_callable(engine, tmp_path, capsys):
    scene, eng = engine
    run = RunStandIn(scene, eng, tmp_path)
    watcher = notebook.NotebookWatcher(every=2, width=320, keep=True)
    row = {"pass": 2, "segregation_index": 0.125, "wall_seconds": 1.5}
    assert not watcher.trigger(moment(run, "pass", 1)) and watcher.trigger(moment(run, "pass", 2))
    watcher.write(run, moment(run, "pass", 2), PassRecord(2, None, row, {}))
    assert "pass 2: Y_CM = +0.1250" in capsys.readouterr().out and len(watcher.frames) == 1
    watcher(run, dict(row, **{"pass": 1}))             # not a pass it shows
    assert capsys.readouterr().out == "" and len(watcher.frames) == 1
    watcher(run, row)
    assert "pass 2: Y_CM" in capsys.readouterr().out and len(watcher.frames) == 2
