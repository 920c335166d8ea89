"""The trajectory writer: every particle every ``run.dump_every`` simulated
seconds from the blade start (the clock of ``run.frames_every``), as one
multi-frame LAMMPS dump and/or a VTK series (``run.dump_formats``; the files
are :mod:`bladeseg.io.trajectory`'s).

A scene with ``run.dump_every > 0`` compiles the engine's wrap counter in
(:mod:`bladeseg.engine.images`); the writer sets it to 0 at the blade start,
so the image flags count the wraps since the first frame whether the settled
bed came from the cache or not.

No lost work: each frame is written whole before the writer counts it (the
VTK frame and the series file atomically, the dump appended and fsynced);
its state (frames written, the dump's size) goes into every checkpoint, and
a resume cuts the files back to it, so a resumed run's trajectory is the
uninterrupted one's. A resume whose trajectory files hold less than the
checkpoint counts is refused before anything changes (this writer rolls back
first).
"""
from __future__ import annotations

from pathlib import Path

from bladeseg.engine.images import image_flags, reset_image_flags
from bladeseg.errors import DamagedFileError
from bladeseg.io.trajectory import (DUMP_FILE, FRAMES_DIR, SERIES_FILE, TrajectoryFrame, append_dump,
                                    read_series, truncate_dump, vtk_frame_name, vtk_frame_number,
                                    write_series, write_vtk_frame)
from bladeseg.sim.resume_checks import refusal
from bladeseg.sim.triggers import EverySimSeconds
from bladeseg.sim.writer import Writer

__all__ = ["TrajectoryWriter", "engine_frame"]


def engine_frame(engine) -> TrajectoryFrame:
    """The engine's current state as a :class:`TrajectoryFrame` (original order)."""
    p = engine.particles()
    return TrajectoryFrame(step=engine.step_count, time=engine.time, box=engine.box.lengths,
                           position=p.position, image=image_flags(engine), velocity=p.velocity,
                           angular_velocity=p.angular_velocity, radius=p.radius, kind=p.kind)


class TrajectoryWriter(Writer):
    """``trajectory.dump`` and/or ``trajectory/frame_NNNNNN.vtk`` with
    ``trajectory.vtk.series``, one frame each time the trigger fires."""
    name = "trajectory"

    def __init__(self, scene, formats=None):
        super().__init__(EverySimSeconds(scene.run.dump_every, scene.dt))
        self.formats = tuple(formats if formats is not None else scene.run.dump_formats)
        self.frames = 0          # frames written (and counted in the next checkpoint)
        self.dump_bytes = 0      # size of trajectory.dump after them
        self.entries = []        # the series file's entries, one per frame
        self.run_dir = None

    def attach(self, run):
        self.run_dir = Path(run.out_dir)
        if run.passes_done == 0 and run.engine.step_count == run.blade_start_step:
            self.trigger.start_at(run.blade_start_step)
            reset_image_flags(run.engine)

    def write(self, run, moment, record):
        frame = engine_frame(run.engine)
        out = Path(run.out_dir)
        entries = self.entries
        if "vtk" in self.formats:
            (out / FRAMES_DIR).mkdir(exist_ok=True)
            name = vtk_frame_name(self.frames)
            write_vtk_frame(out / FRAMES_DIR / name, frame)
            entries = self._entries(out) + [{"name": f"{FRAMES_DIR}/{name}", "time": frame.time}]
            write_series(out / SERIES_FILE, entries)
        size = self.dump_bytes
        if "dump" in self.formats:
            size = append_dump(out / DUMP_FILE, frame, self.dump_bytes)
        # counted only once whole: a frame cut short (Ctrl-C, a full disk) is written again
        self.entries, self.frames, self.dump_bytes = entries, self.frames + 1, size

    def _entries(self, out: Path) -> list:
        if len(self.entries) != self.frames:  # resumed: the series file holds them
            self.entries = read_series(out / SERIES_FILE)[:self.frames] if self.frames else []
        return self.entries

    def state(self):
        return {"frames": self.frames, "dump_bytes": self.dump_bytes}

    def load_state(self, state):
        self.frames = int(state.get("frames", 0))
        self.dump_bytes = int(state.get("dump_bytes", 0))
        self.entries = []

    def rollback(self, run_dir, checkpoint):
        out = Path(run_dir)
        frames = int(checkpoint.state.get("frames", 0))
        size = int(checkpoint.state.get("dump_bytes", 0))
        dump, series, folder = out / DUMP_FILE, out / SERIES_FILE, out / FRAMES_DIR
        # every check before any change: a refused resume changes nothing
        if "dump" in self.formats and size and (not dump.exists() or dump.stat().st_size < size):
            raise refusal(out, f"{dump} holds {dump.stat().st_size if dump.exists() else 0} bytes, fewer "
                               f"than the {size} of its {frames} frames at the checkpoint", restore=dump)
        entries = []
        if "vtk" in self.formats and frames:
            try:
                entries = read_series(series)[:frames]
            except DamagedFileError as err:
                raise refusal(out, str(err), restore=series) from None
            missing = [e["name"] for e in entries if not (out / e["name"]).is_file()]
            if len(entries) < frames or missing:
                what = f"lacks {missing[0]}" if missing else f"lists {len(entries)} frames"
                raise refusal(out, f"the VTK series {what}; the checkpoint counts {frames} frames",
                              restore=folder if missing else series)
        notes = []
        if "dump" in self.formats and dump.exists():
            removed = truncate_dump(dump, size)
            if removed:
                notes.append(f"rolled back {removed} bytes of {DUMP_FILE} written after the checkpoint")
            if size == 0:
                dump.unlink()
        if "vtk" in self.formats:
            dropped = 0
            if folder.is_dir():
                for f in sorted(folder.iterdir()):
                    n = vtk_frame_number(f.name)
                    if n is not None and n >= frames and f.is_file():
                        f.unlink()
                        dropped += 1
            if frames:
                write_series(series, entries)
            elif series.exists():
                series.unlink()
            if dropped:
                notes.append(f"removed {dropped} trajectory VTK frames written after the checkpoint")
        self.entries, self.frames, self.dump_bytes = entries, frames, size
        return notes
