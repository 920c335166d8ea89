"""Which files of a run directory are bladeseg's: known names and patterns,
one list for the refusal to start a run over another one, for what
``--overwrite`` removes, and for the temporaries a resume cleans up.

Only files the project writes are ever removed, and only with
``--overwrite`` (or, on a resume, those written after its checkpoint): a
file of other origin (notes, an analysis of your own, ``pass_notes.txt`` in
``snapshots/``) stays wherever it is.
"""
from __future__ import annotations

import re
from pathlib import Path

from bladeseg.io.atomic import remove_temporaries
from bladeseg.io.checkpoint import CHECKPOINT_FILE
from bladeseg.io.flow import FLOW_DIR, is_flow_file
from bladeseg.io.trajectory import FRAMES_DIR as TRAJECTORY_DIR
from bladeseg.io.trajectory import TRAJECTORY_FILES, is_vtk_frame

__all__ = ["RUN_FILES", "RUN_OUTPUTS", "SCENE_FILE", "LOG_FILE", "METRICS_FILE", "project_files",
           "remove_project_files", "remove_stale_temporaries", "is_snapshot_file"]

SCENE_FILE = "scene.toml"
LOG_FILE = "run.log"
METRICS_FILE = "metrics.csv"
RUN_FILES = (SCENE_FILE, METRICS_FILE, "profiles.npz", "fit.json", CHECKPOINT_FILE, LOG_FILE, "ycm.png")
"""Files whose presence means a run is in the directory."""
RUN_OUTPUTS = ("movie.mp4", "movie.gif", "regions.json") + TRAJECTORY_FILES
"""Written during the passes (the trajectory), at the end of a run or by other commands."""
SNAPSHOTS_DIR = "snapshots"
RENDERS_DIR = "renders"

_SNAPSHOT = re.compile(r"^pass_\d{4,}\.(npz|dump|vtk)$")
_RENDER = re.compile(r"^pass_\d{4,}(_[a-z]+_[a-z]+)?\.png$")


def is_snapshot_file(name: str) -> bool:
    """``pass_NNNN.npz``, ``.dump`` or ``.vtk``."""
    return bool(_SNAPSHOT.match(name))


def _top_level(name: str) -> bool:
    return name in RUN_FILES or name in RUN_OUTPUTS


def _folders():
    """``(folder, is_project_name)`` of every folder the project writes into."""
    from bladeseg.viz.figures import FIGURE_NAMES
    from bladeseg.viz.figures_base import FIGURES_DIR, FORMATS
    from bladeseg.viz.frames import FRAMES_DIR, is_frame_file

    def is_figure(name: str) -> bool:
        stem, _, suffix = name.rpartition(".")
        return suffix in FORMATS and (stem in FIGURE_NAMES or stem.startswith("trajectories_pass"))

    return ((SNAPSHOTS_DIR, is_snapshot_file), (FLOW_DIR, is_flow_file), (FRAMES_DIR, is_frame_file),
            (FIGURES_DIR, is_figure), (RENDERS_DIR, lambda name: bool(_RENDER.match(name))),
            (TRAJECTORY_DIR, is_vtk_frame))


def project_files(run_dir) -> list:
    """The files in ``run_dir`` that bladeseg wrote (by name), sorted; the
    lock file is not one of them (it is never removed)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        return []
    found = [run_dir / name for name in RUN_FILES + RUN_OUTPUTS if (run_dir / name).is_file()]
    for folder, is_ours in _folders():
        d = run_dir / folder
        if d.is_dir():
            found += [f for f in sorted(d.iterdir()) if f.is_file() and is_ours(f.name)]
    return found


def remove_project_files(run_dir) -> int:
    """``--overwrite``: remove :func:`project_files` and the project's
    temporaries; returns how many files went."""
    files = project_files(run_dir)
    for f in files:
        f.unlink()
    return len(files) + len(remove_stale_temporaries(run_dir))


def remove_stale_temporaries(run_dir) -> list:
    """Temporaries of the project's files left by a write cut short (a kill),
    in the run directory and its folders; other hidden files stay."""
    run_dir = Path(run_dir)
    removed = remove_temporaries(run_dir, _top_level)
    for folder, is_ours in _folders():
        removed += remove_temporaries(run_dir / folder, is_ours)
    return removed
