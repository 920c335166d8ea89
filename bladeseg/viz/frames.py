"""Frames of a run while it runs: numbered PNGs and their index, written by a
:class:`~bladeseg.sim.writer.Writer` on a trigger.

During a run
------------
With ``run.frames_every = DT`` in the scene (``bladeseg run --frames-every DT``),
the run attaches a :class:`FrameWriter` on :func:`frames_trigger` (the blade
start and every ``DT`` simulated seconds after it): each firing writes
``frames/frame_NNNNNN.png`` (numbered from 0) into the run directory and a line
of ``frames/index.csv`` (``frame, step, time, pass, blade_z,
segregation_index``). The frames are side views of the bed
(:class:`bladeseg.viz.renderer.FrameRenderer`) with the run's name, the pass
number (passes completed), the simulated time, the current ``Y_CM`` and the
blade marked; what they show and their shared framing are
:mod:`bladeseg.viz.run_view`.

Writing frames only reads the engine, so the trajectory is bit for bit the
same with frames on or off (tested). When the run is resumed, frames written
after its checkpoint are removed (:meth:`FrameWriter.rollback`,
:func:`rollback_frames`) and the numbering continues, so a resumed run's
frames are those of an uninterrupted one. At the end of a run with frames,
``movie.mp4`` is assembled from them (:class:`bladeseg.viz.movie.MovieWriter`;
``bladeseg run --no-movie`` skips it).

Cost (measured on the ``demo`` preset, 3881 spheres, over one pass, on 2 CPU
cores in f64 with GGUI on Mesa's software Vulkan, 1280x544 frames,
``frames_every = 0.1`` s, i.e. 5.7 frames per 0.57 s pass): 0.14-0.16 s per
frame (drawing and read-back ~0.11 s, PNG at zlib level 1 ~0.03 s; the first
frame, with the window, ~0.25 s), which slows the run by about 7 % (two
paired one-pass runs, frames off / on: 12.55 / 13.28 s and 11.02 / 11.95 s of
wall time, +5.8 % and +8.5 %; the machine was shared with another process).
On a GPU the drawing is far cheaper. ``FrameWriter.timing`` and the run log
("frames: N written ..., X ms each") report it for each run.

For frames in a notebook see :mod:`bladeseg.viz.notebook`.
"""
from __future__ import annotations

import csv
import io
import math
import time
from pathlib import Path
from typing import Optional

import numpy as np

from bladeseg.io.atomic import atomic_text, atomic_write, remove_temporaries
from bladeseg.sim.triggers import EverySimSeconds, Never, Trigger
from bladeseg.sim.writer import Writer
from bladeseg.viz.renderer import FrameRenderer, FrameTiming
from bladeseg.viz.run_view import DEFAULT_WIDTH, framing, overlays_for, reference_state, scene_box, side_view

__all__ = ["FRAMES_DIR", "INDEX_NAME", "FRAME_PATTERN", "INDEX_COLUMNS", "FrameWriter", "frames_trigger",
           "frame_path", "frame_number", "read_index", "next_frame_number", "rollback_frames", "clear_frames", "is_frame_file"]

FRAMES_DIR = "frames"
INDEX_NAME = "index.csv"
FRAME_PATTERN = "frame_*.png"
INDEX_COLUMNS = ("frame", "step", "time", "pass", "blade_z", "segregation_index")
PNG_COMPRESS_LEVEL = 1


def frame_path(directory, number: int) -> Path:
    """``directory/frame_NNNNNN.png``."""
    return Path(directory) / f"frame_{int(number):06d}.png"


def frame_number(path: Path) -> Optional[int]:
    """The number of a ``frame_NNNNNN.png`` path, None for other names."""
    stem = Path(path).stem
    if not stem.startswith("frame_"):
        return None
    try:
        return int(stem[len("frame_"):])
    except ValueError:
        return None


def frames_trigger(scene, blade_start_step: Optional[int]) -> Trigger:
    """The run's frame schedule: every ``scene.run.frames_every`` simulated
    seconds (in whole steps) from the blade start; :class:`Never` when the
    scene sets no ``frames_every``."""
    every = scene.run.frames_every
    if not every:
        return Never()
    trigger = EverySimSeconds(every, scene.dt)
    trigger.start_at(blade_start_step)
    return trigger


# ---------------------------------------------------------------------------- the writer

class FrameWriter(Writer):
    """Writes ``frames/frame_NNNNNN.png`` and a line of ``frames/index.csv``
    each time its trigger fires.

    ``trigger``: when to write (None: :func:`frames_trigger` of the run's
    scene, set when attached). ``directory``: where (default
    ``RUN_DIR/frames``). ``width``/``height``: frame size (height None:
    fitted to the bed strip for the side view, 16:9 for the perspective
    view); ``mode``, ``color_by``, ``backend``: as
    :class:`~bladeseg.viz.renderer.FrameRenderer` (``color_by="displacement"``
    is the vertical displacement since the N = 0 snapshot). The run (given to
    :meth:`attach`) provides ``scene``, ``out_dir``, ``engine``,
    ``blade_start_step``, ``steps_per_pass`` and ``log``. Numbering continues
    after the frames already listed in ``frames/index.csv``. ``timing``
    (:class:`~bladeseg.viz.renderer.FrameTiming`) holds seconds per frame,
    PNG writing included. Calling the writer with an engine (``writer(engine)``)
    writes a frame of it now.
    """

    name = "frames"

    def __init__(self, trigger: Optional[Trigger] = None, directory=None, *, width=DEFAULT_WIDTH, height=None,
                 mode="side", color_by="species", backend="auto"):
        if trigger is None:
            self.trigger = None          # set by attach() unless the run sets it first
        else:
            super().__init__(trigger)
        self.requested_directory = None if directory is None else Path(directory)
        self.width, self.height = int(width), None if height is None else int(height)
        self.mode, self.color_by, self.backend = mode, color_by, backend
        self.run = None
        self.scene = None
        self.directory = self.requested_directory
        self.renderer = None
        self.y_range = None
        self.reference = None
        self.last_overlays = None
        self.timing = FrameTiming()
        self.next_number = 0

    def attach(self, run) -> None:
        self.run = run
        self.scene = run.scene
        self.directory = self.requested_directory or Path(run.out_dir) / FRAMES_DIR
        self.directory.mkdir(parents=True, exist_ok=True)
        self.next_number = next_frame_number(self.directory)
        if self.trigger is None:
            self.trigger = frames_trigger(run.scene, run.blade_start_step)

    @property
    def count(self) -> int:
        """Frames in the directory's index (this process's and earlier ones')."""
        return self.next_number

    def _setup(self, particles):
        ref = reference_state(self.run.out_dir)
        if ref is None:
            ref = dict(position=particles.position, radius=particles.radius, kind=particles.kind)
        self.reference = ref
        self.y_range, size = framing(ref["position"], ref["radius"], ref["kind"], scene_box(self.scene),
                                     self.width, self.height, self.mode, scene=self.scene)
        self.renderer = FrameRenderer(*size, mode=self.mode, color_by=self.color_by, backend=self.backend,
                                      y_range=self.y_range)

    def render(self, engine) -> np.ndarray:
        """The frame of ``engine``'s current state (not written)."""
        if self.run is None:
            raise RuntimeError("attach the FrameWriter to a run first (run.add_writer or writer.attach(run))")
        p = side_view(self.scene, engine.particles())  # the annulus: unrolled, side walls hidden
        if self.renderer is None:
            self._setup(p)
        overlays = overlays_for(p, self.scene, time_s=engine.time, step=engine.step_count,
                                blade_start_step=self.run.blade_start_step,
                                steps_per_pass=self.run.steps_per_pass, label=self.scene.name)
        displacement = None
        if self.color_by == "displacement":
            displacement = p.position[:, 1] - np.asarray(self.reference["position"])[:, 1]
        self.last_overlays = overlays
        return self.renderer.render(p.position, p.radius, p.kind, scene_box(self.scene), overlays=overlays,
                                    velocity=p.velocity, displacement=displacement)

    def write(self, run, moment, record) -> None:
        self.write_frame(run.engine)

    def write_frame(self, engine) -> Path:
        """Render ``engine`` and write the next frame and its index line; returns the PNG path."""
        from PIL import Image
        start = time.perf_counter()
        image = self.render(engine)
        number = self.next_number
        path = frame_path(self.directory, number)
        # zlib level 1: a third of the default level's time for files ~15 % larger
        atomic_write(path, lambda f: Image.fromarray(image).save(f, format="PNG",
                                                                 compress_level=PNG_COMPRESS_LEVEL))
        o = self.last_overlays
        index = self.directory / INDEX_NAME
        new = not index.exists()
        with open(index, "a", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            if new:
                w.writerow(INDEX_COLUMNS)
            w.writerow([number, engine.step_count, repr(float(engine.time)), o.get("pass_number", ""),
                        repr(o["blade_z"]) if "blade_z" in o else "",
                        repr(o["y_cm_index"]) if "y_cm_index" in o else ""])
        self.next_number = number + 1
        self.timing.add(time.perf_counter() - start)
        return path

    def __call__(self, engine) -> Path:
        return self.write_frame(engine)

    def rollback(self, run_dir, checkpoint) -> list:
        step = int(checkpoint.step)
        removed = rollback_frames(run_dir, step, directory=self.requested_directory)
        if self.directory is not None and self.directory.is_dir():
            self.next_number = next_frame_number(self.directory)
        return [f"removed {removed} frames written after the checkpoint (step {step})"] if removed else []

    def finish(self, run, interrupted: bool) -> None:
        t = self.timing
        if t.frames:
            run.log(f"frames: {t.frames} written in this process, {t.seconds_per_frame * 1e3:.0f} ms each "
                    f"({self.renderer.backend if self.renderer else '-'} backend)")

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None

    def __repr__(self):
        return f"FrameWriter({self.trigger!r}, {self.width}x{self.height or 'fitted'}, {self.mode})"


# ---------------------------------------------------------------------------- the index, rollback

def read_index(directory) -> list[dict]:
    """Rows of ``frames/index.csv`` (frame, step as int; time, blade_z, Y_CM as float)."""
    path = Path(directory) / INDEX_NAME
    if not path.exists():
        return []
    rows = []
    with open(path, newline="", encoding="utf-8") as f:
        for r in csv.DictReader(f):
            try:
                rows.append({"frame": int(r["frame"]), "step": int(r["step"]), "time": float(r["time"]),
                             "pass": int(r["pass"]) if r["pass"] else None,
                             "blade_z": float(r["blade_z"]) if r["blade_z"] else math.nan,
                             "segregation_index": float(r["segregation_index"]) if r["segregation_index"]
                             else math.nan})
            except (KeyError, ValueError):
                break  # a line cut short by a kill: it and what follows are dropped by rollback
    return rows


def next_frame_number(directory) -> int:
    """The number the next frame in ``directory`` gets (after the last one indexed)."""
    rows = read_index(directory)
    return rows[-1]["frame"] + 1 if rows else 0


def rollback_frames(run_dir, step: int, directory=None) -> int:
    """Remove the frames of ``run_dir/frames`` (or ``directory``) written
    after engine step ``step`` (a checkpoint's), and any frame file the index
    does not list; rewrite the index. Returns the number of files removed."""
    directory = Path(directory) if directory is not None else Path(run_dir) / FRAMES_DIR
    if not directory.is_dir():
        return 0
    rows = read_index(directory)
    keep = [r for r in rows if r["step"] <= int(step)]
    kept = {r["frame"] for r in keep}
    removed = 0
    for f in directory.glob(FRAME_PATTERN):
        number = frame_number(f)
        if number is not None and number not in kept:
            f.unlink()
            removed += 1
    remove_temporaries(directory, is_frame_file)  # of a write cut short; no other hidden file
    index = directory / INDEX_NAME
    if rows or index.exists():
        text = io.StringIO()
        w = csv.writer(text)
        w.writerow(INDEX_COLUMNS)
        for r in keep:
            w.writerow([r["frame"], r["step"], repr(r["time"]), "" if r["pass"] is None else r["pass"],
                        "" if math.isnan(r["blade_z"]) else repr(r["blade_z"]),
                        "" if math.isnan(r["segregation_index"]) else repr(r["segregation_index"])])
        atomic_text(index, text.getvalue())
    return removed


def is_frame_file(name: str) -> bool:
    """Whether ``name`` is a file :class:`FrameWriter` writes (``frame_NNNNNN.png``, ``index.csv``)."""
    return name == INDEX_NAME or (name.endswith(".png") and frame_number(Path(name)) is not None)


def clear_frames(run_dir) -> int:
    """Delete a run directory's frames (``bladeseg run --overwrite``): the
    frame writer's own files only. Returns how many."""
    directory = Path(run_dir) / FRAMES_DIR
    removed = 0
    if directory.is_dir():
        for f in sorted(directory.iterdir()):
            if f.is_file() and is_frame_file(f.name):
                f.unlink()
                removed += 1
        removed += len(remove_temporaries(directory, is_frame_file))
    return removed
