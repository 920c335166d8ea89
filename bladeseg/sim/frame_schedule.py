"""The frame schedule of a run: which writers fire on simulated time (the
frame writer, the movie at the end, the user's frame callbacks) and when."""
from __future__ import annotations

from typing import Optional

from bladeseg.errors import RunError
from bladeseg.sim.outputs import FrameCallbackWriter
from bladeseg.sim.triggers import EverySimSeconds, Never

__all__ = ["RunFrames", "enable_frames", "set_frames_every"]

SCHEDULED = ("frames", "frame_callbacks")
"""Writers on the frame schedule."""


def enable_frames(run, **options):
    """Attach a :class:`bladeseg.viz.FrameWriter` (``options``: its width,
    height, mode, color_by, backend) and a movie writer to ``run``, replacing
    any it has; returns the frame writer."""
    from bladeseg.viz import FrameWriter, MovieWriter
    from bladeseg.viz.frames import frames_trigger
    if not run.scene.run.frames_every:
        raise RunError("enable_frames needs run.frames_every (simulated seconds between frames)")
    run.remove_writer("frames")
    run.remove_writer("movie")
    trigger = frames_trigger(run.scene, run.blade_start_step if run.passes_done == 0 else None)
    # frames before the user's frame callbacks, as a callback may stop the run
    callbacks = run.writer("frame_callbacks")
    index = run.writers.index(callbacks) if callbacks is not None else None
    writer = run.add_writer(FrameWriter(trigger, **options), index=index)
    run.add_writer(MovieWriter())
    return writer


def set_frames_every(run, seconds: Optional[float]):
    """Fire ``run``'s frame writers every ``seconds`` of simulated time from
    its current step on (None: never)."""
    if seconds is not None and not seconds > 0:
        raise ValueError(f"frames_every must be a positive time in seconds, got {seconds!r}")
    if seconds is not None and run.writer("frame_callbacks") is None:
        run.add_writer(FrameCallbackWriter(Never()))
    for name in SCHEDULED:
        w = run.writer(name)
        if w is None:
            continue
        if seconds is None:
            w.trigger = Never()
        else:
            w.trigger = EverySimSeconds(seconds, run.scene.dt)
            w.trigger.start_at(run.engine.step_count)


class RunFrames:
    """What a :class:`bladeseg.sim.run.Run` offers about its frames: the frame
    and movie writers, the frame schedule, the current frame."""

    @property
    def frame_writer(self):
        return self.writer("frames")

    @property
    def movie_fps(self) -> int:
        """Frames per second of ``movie.mp4`` (the movie writer's; 20 without frames)."""
        movie = self.writer("movie")
        return movie.fps if movie is not None else 20

    @movie_fps.setter
    def movie_fps(self, fps: int):
        movie = self.writer("movie")
        if movie is None:
            raise RunError("this run writes no movie (no frames: set run.frames_every)")
        movie.fps = fps

    @property
    def last_fit(self) -> Optional[dict]:
        fit = self.writer("fit")
        return fit.last if fit is not None else None

    @property
    def frame_steps(self) -> Optional[int]:
        """Steps between frames (None: no frame schedule)."""
        for name in ("frames", "frame_callbacks"):
            w = self.writer(name)
            if w is not None and isinstance(w.trigger, EverySimSeconds):
                return w.trigger.every_steps
        return None

    def enable_frames(self, **options):
        """Write frames into ``frames/`` every ``run.frames_every`` simulated
        seconds: attaches a :class:`bladeseg.viz.FrameWriter` (``options``: its
        width, height, mode, color_by, backend) and the movie writer. Done by
        :meth:`create` and :meth:`resume` when the scene sets ``frames_every``."""
        return enable_frames(self, **options)

    def set_frames_every(self, seconds: Optional[float]):
        """Fire the frame writers every ``seconds`` of simulated time from now
        on (None: never), in steps of ``round(seconds / dt)``. Overrides
        ``scene.run.frames_every`` for this process (not saved in scene.toml)."""
        set_frames_every(self, seconds)

    def current_frame(self, **options):
        """The current state as a frame ((H, W, 3) uint8); see :func:`bladeseg.viz.current_frame`."""
        from bladeseg.viz import current_frame
        return current_frame(self, **options)

    def show_frame(self, **options):
        """Show the current frame inline (Jupyter); returns PNG bytes outside IPython."""
        from bladeseg.viz import show
        return show(self.current_frame(**options))
