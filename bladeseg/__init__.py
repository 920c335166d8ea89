"""bladeseg: DEM simulation of granular size segregation driven by a moving subsurface blade.

Top-level names are imported lazily (``import bladeseg`` does not start Taichi):
``bladeseg.run_scene``, ``bladeseg.Run``, ``bladeseg.Scene``, ``bladeseg.preset``,
``bladeseg.list_presets``, ``bladeseg.read_metrics``, ``bladeseg.refit``; for
frames and notebooks ``bladeseg.FrameWriter``, ``bladeseg.current_frame``,
``bladeseg.NotebookWatcher``, ``bladeseg.show`` (see :mod:`bladeseg.frames`).
"""
import os as _os

__version__ = "0.1.0"

# Taichi prints a version banner to stdout on import, which would corrupt the
# JSON and CSV that bladeseg's commands print; set the variable to 1 to see it.
_os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")
_os.environ.setdefault("TI_LOG_LEVEL", "warn")

from bladeseg.lazy import lazy_attributes  # noqa: E402  (after the environment is set)

_LAZY = {
    "run_scene": "sim.run", "Run": "sim.run", "RunError": "sim.run", "RunInterrupted": "sim.run",
    "read_metrics": "sim.run", "read_profiles": "sim.run", "refit": "sim.run",
    "Scene": "config", "preset": "config", "list_presets": "config",
    "FrameWriter": "viz.frames", "current_frame": "viz.notebook", "NotebookWatcher": "viz.notebook",
    "write_run_movie": "viz.movie", "show": "viz.renderer", "FrameRenderer": "viz.renderer",
}

__all__ = ["__version__", *_LAZY]


__getattr__, __dir__ = lazy_attributes("bladeseg", _LAZY, globals())
