"""Rendering, frames, movies and the live viewer.

Names are imported lazily (``import bladeseg.viz`` starts no Taichi):
:class:`FrameRenderer`, :func:`show`, :func:`png_bytes` (:mod:`.renderer`);
:class:`FrameWriter`, :func:`read_index`, :func:`clear_frames`,
:func:`rollback_frames` (:mod:`.frames`); :class:`MovieWriter`,
:func:`write_movie`, :func:`write_run_movie`, :func:`run_frame_paths`
(:mod:`.movie`); :class:`NotebookWatcher`, :func:`current_frame`
(:mod:`.notebook`); :func:`snapshot_frames`, :func:`snapshot_paths`
(:mod:`.snapshots`); :func:`run_figures`, :func:`write_figures`
(:mod:`.figures`), :class:`FiguresWriter` (:mod:`.figures_writer`).

Modules: ``camera`` (camera, layout, framing), ``colours``, ``ggui`` (GGUI
backend, window pool), ``raster`` (numpy fallback), ``overlays`` (text,
legend, scale bar, blade marker), ``renderer``, ``run_view`` (what a run's
frame shows), ``frames``, ``snapshots``, ``movie``, ``notebook``, ``live``
(the viewer window), ``figures`` (the run's figures; ``figures_base``,
``figures_bed``, ``figures_flow``, ``figures_pattern``, ``figures_writer``),
``benchmark``.
"""
from bladeseg.lazy import lazy_attributes

_LAZY = {
    "FrameRenderer": "renderer", "show": "renderer", "png_bytes": "renderer",
    "FrameWriter": "frames", "read_index": "frames", "clear_frames": "frames", "rollback_frames": "frames",
    "MovieWriter": "movie", "write_movie": "movie", "write_run_movie": "movie", "run_frame_paths": "movie",
    "NotebookWatcher": "notebook", "current_frame": "notebook",
    "snapshot_frames": "snapshots", "snapshot_paths": "snapshots",
    "run_figures": "figures", "write_figures": "figures", "FiguresWriter": "figures_writer",
}

__all__ = list(_LAZY)


__getattr__, __dir__ = lazy_attributes("bladeseg.viz", _LAZY, globals())
