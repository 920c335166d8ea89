"""The frame schedule of a run: which writers fire on simulated time (the
frame writer, the movie at the end, the user's frame callbacks) and when."""
from __future__ import annotations

from typing import Optional

from bladeseg.errors import RunError
from bladeseg.sim.outputs import FrameCallbackWriter
from bladeseg.sim.triggers import EverySimSeconds, Never

__all__ = ["enable_frames", "set_frames_every"]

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
