"""Frames in a notebook: the current state of a run or an engine, and a
writer that keeps one display area up to date while a run advances. ::

    from bladeseg import Run
    from bladeseg.viz import current_frame, show, NotebookWatcher
    run = Run.create("tiny", "outputs/nb", passes=3)
    show(current_frame(run))                 # the current state, inline
    run.add_writer(NotebookWatcher())        # a frame + Y_CM line after every pass
    run.run()

:func:`current_frame` takes a :class:`~bladeseg.sim.run.Run` or an engine with
its scene; ``Run.show_frame()`` is the same, shown inline.
"""
from __future__ import annotations

import base64

import numpy as np

from bladeseg.sim.triggers import EveryPasses
from bladeseg.sim.writer import Writer
from bladeseg.viz.renderer import FrameRenderer, png_bytes
from bladeseg.viz.run_view import framing, overlays_for, reference_state, scene_box, side_view

__all__ = ["current_frame", "NotebookWatcher"]

# One renderer kept between current_frame calls with the same settings (one GGUI window per process).
_shared = {}


def _shared_renderer(size, mode, color_by, backend, y_range):
    key = (size, mode, color_by, backend, y_range)
    if key not in _shared:
        for old in _shared.values():
            old.close()
        _shared.clear()
        _shared[key] = FrameRenderer(*size, mode=mode, color_by=color_by, backend=backend, y_range=y_range)
    return _shared[key]


def current_frame(run_or_engine, scene=None, *, width=960, height=None, mode="side", color_by="species",
                  backend="auto") -> np.ndarray:
    """The current state as a frame ((H, W, 3) uint8), with the run's overlays.

    ``run_or_engine``: a :class:`~bladeseg.sim.run.Run`, or an engine with its
    ``scene``. Show it with :func:`bladeseg.viz.renderer.show`. The renderer is
    kept between calls with the same settings (one GGUI window per process)."""
    if hasattr(run_or_engine, "engine") and hasattr(run_or_engine, "scene"):
        run = run_or_engine
        engine, scene = run.engine, run.scene
        start, per_pass = run.blade_start_step, run.steps_per_pass
        ref = reference_state(run.out_dir)
    else:
        if scene is None:
            raise ValueError("current_frame(engine, scene): an engine needs its scene")
        engine, start, per_pass, ref = run_or_engine, None, None, None
    p = side_view(scene, engine.particles())  # the annulus: unrolled, side walls hidden
    if ref is None:
        ref = dict(position=p.position, radius=p.radius, kind=p.kind)
    y_range, size = framing(ref["position"], ref["radius"], ref["kind"], scene_box(scene), width, height, mode,
                            scene=scene)
    renderer = _shared_renderer(size, mode, color_by, backend, y_range)
    overlays = overlays_for(p, scene, time_s=engine.time, step=engine.step_count, blade_start_step=start,
                            steps_per_pass=per_pass, label=scene.name)
    displacement = p.position[:, 1] - np.asarray(ref["position"])[:, 1] if color_by == "displacement" else None
    return renderer.render(p.position, p.radius, p.kind, scene_box(scene), overlays=overlays,
                           velocity=p.velocity, displacement=displacement)


def _ipython_display():
    """IPython's ``(HTML, display)`` inside a running kernel or shell, else None."""
    try:
        from IPython import get_ipython
        from IPython.display import HTML, display
    except ImportError:
        return None
    if get_ipython() is None:
        return None
    return HTML, display


class NotebookWatcher(Writer):
    """A writer (trigger :class:`~bladeseg.sim.triggers.EveryPasses` ``(every)``)
    that keeps one IPython display area up to date while the run advances: the
    current frame and a line with the pass, ``Y_CM`` and the wall time of the
    pass. ::

        run.add_writer(NotebookWatcher(every=1, width=800))
        run.run()

    It can also be called as ``watcher(run, row)`` with a metrics row (every
    ``every``-th pass is shown). Outside IPython it prints the line only.
    ``frames``: the images shown (kept when ``keep=True``, for a look afterwards)."""

    name = "notebook"

    def __init__(self, every: int = 1, width: int = 800, mode: str = "side", color_by: str = "species",
                 keep: bool = False):
        super().__init__(EveryPasses(every))
        self.every, self.width, self.mode, self.color_by, self.keep = int(every), width, mode, color_by, keep
        self.handle = None
        self.frames = []

    def write(self, run, moment, record) -> None:
        self.show(run, record.row)

    def __call__(self, run, row):
        if self.every > 1 and row["pass"] % self.every:
            return
        self.show(run, row)

    def show(self, run, row):
        """Show the run's current frame and the line of ``row`` (a metrics row)."""
        text = (f"pass {row['pass']}: Y_CM = {row['segregation_index']:+.4f}  "
                f"(wall {row['wall_seconds']:.1f} s)")
        image = current_frame(run, width=self.width, mode=self.mode, color_by=self.color_by)
        if self.keep:
            self.frames.append(image)
        ipython = _ipython_display()
        if ipython is None:
            print(text)
            return
        HTML, display = ipython
        html = HTML(f"<div><code>{text}</code><br><img src='data:image/png;base64,"
                    f"{base64.b64encode(png_bytes(image)).decode('ascii')}'></div>")
        if self.handle is None:
            self.handle = display(html, display_id=True)
        else:
            self.handle.update(html)
