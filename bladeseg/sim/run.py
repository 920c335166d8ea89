"""Runs: a settled bed, the blade driven pass after pass, per-pass records, no lost work.

A :class:`Run` is the engine of one scene plus what it writes. It is made in
two steps, so callbacks can be attached in between::

    run = Run.create(scene, "outputs/demo")   # settle (cached), record N = 0, checkpoint
    run.frame_callbacks.append(my_frame_writer)  # called with the engine every frames_every s
    run.run()                                  # drive the blade, record every pass
    run.metrics                                # list of dicts, one per record (N = 0 first)

or in one call, :func:`run_scene` (``bladeseg run`` on the command line).
In a notebook, ``run.show_frame()`` shows the current state inline and
``run.pass_callbacks.append(bladeseg.frames.NotebookWatcher())`` keeps a frame
and the latest Y_CM up to date while :meth:`Run.run` advances;
:meth:`Run.resume` continues a run that was stopped (Ctrl-C) or killed
(SIGKILL included) from its last checkpoint.

Passes
------
The blade starts at ``z = blade_z0`` when the bed has settled (see
:mod:`bladeseg.prepare`) and moves at ``v_b``. One pass is
``steps_per_pass = round(L_z / (v_b dt))`` steps (an integer number of steps;
when ``L_z / (v_b dt)`` is not an integer the blade is off its start by less
than half a step's travel per pass, and ``blade_z`` in the records says where
it is). Pass ``N`` ends at step ``blade_start_step + N * steps_per_pass``.

What is recorded (at N = 0, before the blade moves, and at the end of every pass)
---------------------------------------------------------------------------------
The blade region is excluded from ``Y_CM`` and the concentration profile. It is
detected from the free surface (:func:`bladeseg.analysis.surface_profile` in
bins ``d_S`` wide and columns ``d_S`` wide across the full width, then
:func:`bladeseg.analysis.detect_blade_region` with a threshold of half the
mean diameter); when the surface shows no clear bump (always at N = 0) it
falls back to the fixed window ``[blade_z - L_z/20, blade_z + L_z/10]``.
``region_method`` (``surface`` or ``fixed``), the window and the detector's
note are recorded with every row. Without a blade nothing is excluded
(``region_method = none``).

Run directory
-------------
``scene.toml``
    the resolved scene (every parameter).
``metrics.csv``
    one row per record (N = 0 first), columns :data:`METRIC_COLUMNS` (name,
    unit, meaning; written in this order, with a header row). Empty cells are
    undefined values. The timing columns (:data:`TIMING_COLUMNS`) are the only
    ones that differ between two runs of the same scene on the same backend.
``profiles.npz``
    per-record profiles: ``pass (n,)``; ``y_centres (n_y,)`` [m above the wall
    top] of 4 mm slabs, ``c_large (n, n_y)`` (NaN where empty) and
    ``solid_volume (n, n_y)`` [m^3] outside the blade region; ``z_centres
    (n_z,)`` and ``surface_height (n, n_z)`` [m above the wall top], the free
    surface along z; ``blade_z``, ``region_z_min``, ``region_z_max`` ``(n,)``
    [m]; ``concentration_bin_height``, ``surface_bin_width`` [m].
``fit.json``
    :func:`bladeseg.analysis.fit_exponential` of ``Y_CM(N)`` (refitted after
    every pass): Y_0, Y_max, tau, their errors, goodness of fit and verdict.
``snapshots/pass_NNNN.npz``
    ``position (n,3)`` [m], ``velocity (n,3)`` [m/s], ``angular_velocity
    (n,3)`` [rad/s], ``radius (n,)`` [m], ``kind (n,)`` (0 small, 1 large,
    2 wall, 3 blade), ``box (3,)`` = (L_x, L_y, L_z) [m], ``time`` [s],
    ``step``, ``pass_number``, ``segregation_index``, ``blade_z`` [m],
    ``wall_top`` [m]. Particles in their original (build) order.
``snapshots/pass_NNNN.dump``
    the same particles as LAMMPS dump text (OVITO opens it; columns
    ``id type radius x y z vx vy vz``, ``id`` from 1, ``type = kind + 1``
    (1 small, 2 large, 3 wall, 4 blade), box ``pp ff pp``).
``snapshots/pass_NNNN.vtk``
    legacy binary VTK poly data (ParaView opens it): points with ``radius``,
    ``kind`` and ``velocity``.
    Snapshots are written every ``run.snapshot_every_passes`` passes (0: only
    at N = 0 and at the last pass).
``ycm.png``
    Y_CM(N) with the exponential fit, written at the end of every
    :meth:`Run.run` (and when it is interrupted); ``bladeseg fit`` redraws it.
``frames/frame_NNNNNN.png``, ``frames/index.csv``
    with ``run.frames_every`` set: side-view frames at the blade start and
    every ``frames_every`` simulated seconds, numbered from 0, and one index
    line per frame (frame, step, time, pass, blade_z, Y_CM); see
    :mod:`bladeseg.frames` (its docstring gives the measured cost).
``movie.mp4``
    assembled from the frames at the end of a run that has them (unless
    ``Run.make_movie`` is False, ``bladeseg run --no-movie``); ``bladeseg
    movie`` makes one from the frames or the snapshots.
``run.log``
    plain text log (appended to by every resume).
``checkpoint.npz``
    the last checkpoint: the engine's state_dict (``engine.*``: state,
    tangential history, neighbour rows, reference positions and order, step
    count) and ``run_meta`` (JSON: pass counter, step of the blade start, the
    byte length of metrics.csv at the checkpoint, frame schedule, timing
    accumulators, the scene). No random numbers are drawn after the bed is
    built, so there is no RNG state to keep.

No lost work
------------
Checkpoints are taken after the N = 0 record, every
``run.checkpoint_every_passes`` passes, every ``run.checkpoint_every_minutes``
of wall time (possibly mid-pass), on Ctrl-C and at the end of :meth:`Run.run`;
each is written to a temporary file, flushed to disk and renamed over the old
one. Taking a checkpoint only reads the engine, so it does not change the
trajectory. :meth:`Run.resume` rolls back whatever was recorded after the
checkpoint (metrics.csv is truncated to its length at the checkpoint,
profiles, snapshots of later passes and frames of later steps are dropped), so
no pass or frame is lost or repeated; on the same backend, precision and thread count the continued run
is bit-for-bit the uninterrupted one. Ctrl-C (SIGINT) is caught between
chunks of steps: the run checkpoints and raises :class:`RunInterrupted`
(a second Ctrl-C aborts at once, keeping the previous checkpoint).

This module imports Taichi only when an engine is needed: reading a run
directory (:func:`read_metrics`, :func:`read_profiles`, :func:`refit`) does not.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import signal
import sys
import threading
import time
import warnings
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Callable, Iterable, Optional, Sequence, Union

import numpy as np

from bladeseg import analysis as A
from bladeseg import kinds as K
from bladeseg import config as S

__all__ = [
    "Run", "RunError", "RunInterrupted", "run_scene", "default_out_dir", "read_metrics",
    "read_profiles", "refit", "read_dump", "METRIC_COLUMNS", "TIMING_COLUMNS",
    "write_snapshot", "CONCENTRATION_BIN", "CHECKPOINT_FORMAT", "plot_ycm",
]

CHECKPOINT_FORMAT = 1
CONCENTRATION_BIN = 4e-3
"""Height of the c_L(y) slabs [m] (the study's 4 mm)."""
FIXED_BEHIND_FRACTION = 1.0 / 20.0
FIXED_AHEAD_FRACTION = 1.0 / 10.0
DEPTH_TOLERANCE = 0.05
"""Relative difference between measured and target depth above which a run warns."""
CHUNK_WALL_SECONDS = 0.5
"""Target wall time of one chunk of steps: Ctrl-C, progress and time checkpoints
are handled between chunks. Chunking does not change the trajectory."""

# (name, type, unit, meaning), in file order.
METRIC_COLUMNS: tuple[tuple[str, type, str, str], ...] = (
    ("pass", int, "-", "pass number N (0: the settled bed, before the blade moves)"),
    ("step", int, "-", "engine step count at the record"),
    ("time", float, "s", "simulated time since t = 0 (settling included)"),
    ("blade_time", float, "s", "simulated time since the blade started"),
    ("blade_z", float, "m", "blade centre z in [0, L_z)"),
    ("segregation_index", float, "-", "Y_CM = (y_L/y_CM - 1)/(1 - c_L), outside the blade region"),
    ("y_large", float, "m", "y_L: volume-weighted mean height of large particles above the wall top"),
    ("y_small", float, "m", "y_S: same for small particles"),
    ("y_cm", float, "m", "y_CM = c_L y_L + (1 - c_L) y_S, the bed's centre-of-mass height"),
    ("large_fraction", float, "-", "c_L: volume fraction of large particles outside the blade region"),
    ("n_large", int, "-", "large particles outside the blade region"),
    ("n_small", int, "-", "small particles outside the blade region"),
    ("region_method", str, "-", "blade region: surface (detected bump), fixed (fallback window) or none"),
    ("region_z_min", float, "m", "blade region start (periodic; > region_z_max when it wraps)"),
    ("region_z_max", float, "m", "blade region end"),
    ("region_length", float, "m", "blade region streamwise length"),
    ("surface_level", float, "m", "undisturbed free-surface height above the wall top (profile median)"),
    ("bump_height", float, "m", "highest surface bin above the undisturbed level"),
    ("kinetic_energy", float, "J", "translational + rotational kinetic energy of the bed particles"),
    ("max_overlap", float, "m", "largest contact overlap"),
    ("max_overlap_over_d_small", float, "-", "max_overlap / d_S"),
    ("wall_seconds", float, "s", "wall time spent stepping this pass (N = 0: settling; 0 if the bed came "
                                 "from the cache)"),
    ("particle_steps_per_second", float, "1/s", "all particles (wall and blade included) x steps / "
                                               "wall_seconds"),
    ("region_note", str, "-", "why the fixed window was used, if it was"),
)
COLUMN_NAMES = tuple(c[0] for c in METRIC_COLUMNS)
_COLUMN_TYPES = {c[0]: c[1] for c in METRIC_COLUMNS}
TIMING_COLUMNS = ("wall_seconds", "particle_steps_per_second")

_RUN_FILES = ("scene.toml", "metrics.csv", "profiles.npz", "fit.json", "checkpoint.npz", "run.log", "ycm.png")
_RUN_OUTPUTS = ("movie.mp4", "movie.gif")
"""Also replaced by ``overwrite`` (with the frames), but not a sign that a run is there."""


class RunError(ValueError):
    """A run directory or request that cannot be used (message says why and what to do)."""


class RunInterrupted(KeyboardInterrupt):
    """Raised by :meth:`Run.run` after Ctrl-C, once the checkpoint is written."""

    def __init__(self, message: str, checkpointed: bool = True):
        super().__init__(message)
        self.checkpointed = checkpointed


# ---------------------------------------------------------------------------- files

def _fsync_dir(path: Path):
    try:
        fd = os.open(str(path), os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _atomic_write(path: Path, write: Callable[[io.BufferedWriter], None]):
    """Write through ``write(file)`` to a temporary file, flush it to disk and
    rename it over ``path``: readers see the old file or the new one, never half."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _atomic_savez(path: Path, arrays: dict):
    _atomic_write(path, lambda f: np.savez(f, **arrays))


def _atomic_text(path: Path, text: str):
    _atomic_write(path, lambda f: f.write(text.encode("utf-8")))


def _fmt(value) -> str:
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return repr(v) if math.isfinite(v) else ""
    return str(value)


def _parse(name: str, text: str):
    kind = _COLUMN_TYPES.get(name, str)
    if kind is str:
        return text
    if text == "":
        return None if kind is int else math.nan
    return kind(text) if kind is float else int(text)


def read_metrics(run_dir: Union[str, Path]) -> list[dict]:
    """Rows of ``metrics.csv`` as dicts (typed; undefined floats are NaN)."""
    path = Path(run_dir) / "metrics.csv"
    if not path.exists():
        raise RunError(f"{path} does not exist (not a bladeseg run directory?)")
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            return []
        rows = []
        for line_no, values in enumerate(reader, start=2):
            if len(values) != len(header):
                raise RunError(f"{path}:{line_no}: {len(values)} fields, header has {len(header)}")
            rows.append({k: _parse(k, v) for k, v in zip(header, values)})
    return rows


def metrics_as_arrays(rows: Sequence[dict]) -> dict:
    """Columns of metric rows as numpy arrays (strings as object arrays)."""
    if not rows:
        return {name: np.zeros(0) for name in COLUMN_NAMES}
    out = {}
    for name in rows[0]:
        kind = _COLUMN_TYPES.get(name, str)
        values = [r[name] for r in rows]
        if kind is int:
            out[name] = np.array([-1 if v is None else v for v in values], dtype=np.int64)
        elif kind is float:
            out[name] = np.array(values, dtype=np.float64)
        else:
            out[name] = np.array(values, dtype=object)
    return out


def read_profiles(run_dir: Union[str, Path]) -> dict:
    """``profiles.npz`` as a dict of arrays (see the module docstring)."""
    path = Path(run_dir) / "profiles.npz"
    if not path.exists():
        raise RunError(f"{path} does not exist")
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _fit_series(N, Y) -> dict:
    N = np.asarray(N, dtype=np.float64)
    Y = np.asarray(Y, dtype=np.float64)
    out = {"model": "Y_CM(N) = (Y_max - Y_0)(1 - exp(-N/tau)) + Y_0, Y_0 held at the measured N = 0 value",
           "N": N.tolist(), "Y_CM": [None if not math.isfinite(y) else y for y in Y.tolist()]}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = A.fit_exponential(N, Y)
        out.update(fit.to_dict())
        out["fitted"] = bool(math.isfinite(fit.tau))
    except (ValueError, RuntimeError) as err:
        out.update(fitted=False, exponential_ok=False, verdict=f"exponential model not fitted: {err}")
    return out


def refit(run_dir: Union[str, Path], write: bool = True) -> dict:
    """Refit ``Y_CM(N)`` from ``metrics.csv``; writes ``fit.json`` (unless
    ``write=False``) and returns its content."""
    rows = read_metrics(run_dir)
    if not rows:
        raise RunError(f"{Path(run_dir) / 'metrics.csv'} holds no rows yet")
    result = _fit_series([r["pass"] for r in rows], [r["segregation_index"] for r in rows])
    if write:
        _atomic_text(Path(run_dir) / "fit.json", json.dumps(_clean_json(result), indent=2, allow_nan=False,
                                                              default=_json_default) + "\n")
    return result


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _clean_json(value):
    """NaN/inf to None, recursively, so the JSON is strict."""
    if isinstance(value, dict):
        return {k: _clean_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean_json(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.generic):
        return value.item()
    return value


# ---------------------------------------------------------------------------- Y_CM plot

def plot_ycm(rows: Sequence[dict], fit: dict, path: Union[str, Path]) -> Path:
    """Y_CM(N) of ``rows`` (records) with the fitted exponential (``fit`` as in
    fit.json) as a PNG at ``path`` (matplotlib, Agg)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    N = np.array([r["pass"] for r in rows], dtype=float)
    Y = np.array([r["segregation_index"] for r in rows], dtype=float)
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    ax.plot(N, Y, "o", color="C0", label="measured $Y_{CM}$")
    if fit.get("fitted") and fit.get("tau") is not None and fit.get("y_max") is not None:
        n = np.linspace(0, max(N.max(), 1.0), 300)
        ax.plot(n, A.exponential_model(n, fit["y0"], fit["y_max"], fit["tau"]), "-", color="C1",
                label=f"fit: $\\tau$ = {fit['tau']:.3g} $\\pm$ {fit['tau_err']:.2g}, "
                      f"$Y_{{max}}$ = {fit['y_max']:.3g} $\\pm$ {fit['y_max_err']:.2g}"
                if fit.get("tau_err") is not None and fit.get("y_max_err") is not None
                else "fit")
    ok = bool(fit.get("exponential_ok"))
    ax.set_xlabel("passes N")
    ax.set_ylabel("$Y_{CM}$")
    ax.set_title(("exponential model describes the series" if ok
                  else "exponential model does NOT describe the series well"), fontsize=10,
                 color="black" if ok else "C3")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------- snapshots

def write_snapshot(directory: Union[str, Path], pass_number: int, particles, box, *, time: float, step: int,
                   segregation_index: float, blade_z: float, wall_top: float) -> list[Path]:
    """``pass_NNNN.npz``, ``.dump`` (LAMMPS text) and ``.vtk`` (legacy binary) in
    ``directory``; returns their paths. Each file is written atomically."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    stem = directory / f"pass_{pass_number:04d}"
    p = particles
    n = len(p)
    box_arr = np.array([box.lx, box.ly, box.lz], dtype=np.float64)
    npz = stem.with_suffix(".npz")
    _atomic_savez(npz, {
        "position": p.position, "velocity": p.velocity, "angular_velocity": p.angular_velocity,
        "radius": p.radius, "kind": p.kind.astype(np.int32), "box": box_arr,
        "time": np.float64(time), "step": np.int64(step), "pass_number": np.int64(pass_number),
        "segregation_index": np.float64(segregation_index), "blade_z": np.float64(blade_z),
        "wall_top": np.float64(wall_top)})

    def dump(f):
        head = (f"ITEM: TIME\n{time!r}\nITEM: TIMESTEP\n{int(step)}\nITEM: NUMBER OF ATOMS\n{n}\n"
                f"ITEM: BOX BOUNDS pp ff pp\n0 {box.lx!r}\n0 {box.ly!r}\n0 {box.lz!r}\n"
                f"ITEM: ATOMS id type radius x y z vx vy vz\n")
        f.write(head.encode("ascii"))
        table = np.column_stack([np.arange(1, n + 1), p.kind + 1, p.radius, p.position, p.velocity])
        buf = io.StringIO()
        np.savetxt(buf, table, fmt=["%d", "%d"] + ["%.9g"] * 7)
        f.write(buf.getvalue().encode("ascii"))

    dump_path = stem.with_suffix(".dump")
    _atomic_write(dump_path, dump)

    def vtk(f):
        f.write((f"# vtk DataFile Version 3.0\nbladeseg pass {pass_number} t={time:.6g} s\nBINARY\n"
                 f"DATASET POLYDATA\nPOINTS {n} double\n").encode("ascii"))
        f.write(np.ascontiguousarray(p.position, dtype=">f8").tobytes())
        f.write(f"\nVERTICES {n} {2 * n}\n".encode("ascii"))
        cells = np.column_stack([np.ones(n, dtype=np.int64), np.arange(n)]).astype(">i4")
        f.write(cells.tobytes())
        f.write(f"\nPOINT_DATA {n}\nSCALARS radius double 1\nLOOKUP_TABLE default\n".encode("ascii"))
        f.write(np.ascontiguousarray(p.radius, dtype=">f8").tobytes())
        f.write("\nSCALARS kind int 1\nLOOKUP_TABLE default\n".encode("ascii"))
        f.write(np.ascontiguousarray(p.kind, dtype=">i4").tobytes())
        f.write("\nVECTORS velocity double\n".encode("ascii"))
        f.write(np.ascontiguousarray(p.velocity, dtype=">f8").tobytes())
        f.write(b"\n")

    vtk_path = stem.with_suffix(".vtk")
    _atomic_write(vtk_path, vtk)
    return [npz, dump_path, vtk_path]


def read_dump(path: Union[str, Path]) -> dict:
    """Parse a single-frame LAMMPS dump written by :func:`write_snapshot`:
    ``{"time", "timestep", "box" (3, 2), "columns", <column>: array}``."""
    lines = Path(path).read_text(encoding="ascii").splitlines()
    out: dict = {"time": None}
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("ITEM: TIMESTEP"):
            out["timestep"] = int(lines[i + 1]); i += 2
        elif line.strip() == "ITEM: TIME":
            out["time"] = float(lines[i + 1]); i += 2
        elif line.startswith("ITEM: NUMBER OF ATOMS"):
            n = int(lines[i + 1]); i += 2
        elif line.startswith("ITEM: BOX BOUNDS"):
            out["box"] = np.array([[float(v) for v in lines[i + k].split()] for k in (1, 2, 3)])
            out["boundary"] = line.split()[3:]
            i += 4
        elif line.startswith("ITEM: ATOMS"):
            cols = line.split()[2:]
            data = np.loadtxt(lines[i + 1:i + 1 + n], ndmin=2)
            if data.shape != (n, len(cols)):
                raise ValueError(f"{path}: atoms table has shape {data.shape}, expected ({n}, {len(cols)})")
            out["columns"] = cols
            for k, c in enumerate(cols):
                out[c] = data[:, k].astype(np.int64) if c in ("id", "type") else data[:, k]
            i += 1 + n
        else:
            raise ValueError(f"{path}:{i + 1}: unexpected line {line[:40]!r}")
    return out


# ---------------------------------------------------------------------------- progress and log

class _Display:
    """A rich progress bar on a terminal; plain, rare lines otherwise."""

    def __init__(self, enabled: Optional[bool], console: bool):
        self.console = console
        tty = bool(getattr(sys.stdout, "isatty", lambda: False)())
        self.rich = bool(console and (tty if enabled is None else enabled))
        self.progress = None
        self.task = None
        self.settle_task = None
        self._last_line = time.monotonic()

    def __enter__(self):
        if self.rich:
            from rich.progress import (BarColumn, Progress, TextColumn, TimeElapsedColumn,
                                       TimeRemainingColumn)
            self.progress = Progress(
                TextColumn("[bold]{task.description}"), BarColumn(),
                TextColumn("{task.fields[detail]}"), TextColumn("ETA"), TimeRemainingColumn(),
                TimeElapsedColumn(), transient=False)
            self.progress.start()
        return self

    def __exit__(self, *exc):
        if self.progress is not None:
            self.progress.stop()
            self.progress = None

    def print(self, text: str):
        if not self.console:
            return
        if self.progress is not None:
            self.progress.console.print(text, markup=False, highlight=False)
        else:
            print(text, flush=True)

    def start_passes(self, total_steps: int, done_steps: int):
        if self.progress is not None:
            self.task = self.progress.add_task("passes", total=max(total_steps, 1), completed=done_steps,
                                               detail="")

    def update(self, done_steps: int, detail: str, description: str, heartbeat=None):
        if self.progress is not None and self.task is not None:
            self.progress.update(self.task, completed=done_steps, detail=detail, description=description)
        elif heartbeat is not None and time.monotonic() - self._last_line > 300.0:
            self._last_line = time.monotonic()
            heartbeat(f"{description}: {detail}")

    def mark_line(self):
        self._last_line = time.monotonic()

    def settle(self, t: float, end: float, ke: float):
        if self.progress is None:
            return
        if self.settle_task is None:
            self.settle_task = self.progress.add_task("settling", total=end, detail="")
        self.progress.update(self.settle_task, completed=min(t, end),
                             detail=f"t = {t:.3f} s, KE/particle = {ke:.3g} J")


# ---------------------------------------------------------------------------- the run

def default_out_dir(scene: S.Scene) -> Path:
    """``outputs/<scene name>`` under the current directory."""
    return Path("outputs") / scene.name


def _init_runtime(scene: S.Scene):
    from bladeseg import runtime
    n = scene.numerics
    try:
        return runtime.init(arch=n.arch, precision=n.precision, threads=n.threads)
    except RuntimeError as err:
        raise RunError(f"{err}; this scene asks for arch={n.arch}, precision={n.precision}, "
                       f"threads={n.threads}") from None


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def _scene_physics(scene_dict: dict) -> dict:
    """A scene dict without what a resume may change (run length and output
    cadence, backend and threads)."""
    d = json.loads(json.dumps(scene_dict))
    d.pop("run", None)
    d.pop("name", None)
    for k in ("arch", "threads"):
        d.get("numerics", {}).pop(k, None)
    return d


@dataclass
class _Record:
    row: dict
    profiles: dict


class Run:
    """One scene's engine driven pass after pass, with its run directory.

    Make it with :meth:`create` or :meth:`resume`, then call :meth:`run`.

    Attributes: ``scene``, ``out_dir``, ``engine``; ``steps_per_pass``;
    ``blade_start_step``; ``passes_done`` (completed, recorded passes);
    ``metrics`` (list of dicts, one per record, N = 0 first); ``last_fit``;
    ``frame_callbacks`` (callables ``f(engine)``, called at the blade start and
    every ``run.frames_every`` simulated seconds after it; ``frames_every``
    unset: never); ``frame_writer`` (the :class:`bladeseg.frames.FrameWriter`
    writing ``frames/`` when ``frames_every`` is set, else None);
    ``make_movie`` (assemble ``movie.mp4`` from the frames at the end, default
    True), ``movie_fps``; ``pass_callbacks`` (callables ``f(run, row)``, after each
    pass is recorded); ``settle`` (the settling report as a dict, with the
    measured depth and packing fraction).
    """

    def __init__(self, scene: S.Scene, out_dir: Path, engine, *, blade_start_step: int, passes_done: int,
                 metrics: list, profiles: dict, settle: dict, next_frame_step: Optional[int],
                 pass_wall: float, pass_steps_timed: int, display: _Display):
        self.scene = scene
        self.out_dir = Path(out_dir)
        self.engine = engine
        self.steps_per_pass = self.pass_steps(scene)
        self.blade_start_step = int(blade_start_step)
        self.passes_done = int(passes_done)
        self.metrics: list[dict] = metrics
        self._profiles = profiles
        self.settle = settle
        self.frame_callbacks: list[Callable] = []
        self.pass_callbacks: list[Callable] = []
        fe = scene.run.frames_every
        self.frame_steps = max(1, int(round(fe / scene.dt))) if fe else None
        self.next_frame_step = next_frame_step
        self._pass_wall = float(pass_wall)
        self._pass_steps_timed = int(pass_steps_timed)
        self._display = display
        self._sigint = False
        self._in_step = False
        self._last_checkpoint_wall = time.monotonic()
        self.last_fit: Optional[dict] = None
        self.interrupted = False
        self.n_particles = int(engine.n)
        self._chunk = 16
        self._target: Optional[int] = None
        self.frame_writer = None
        self.make_movie = True
        self.movie_fps = 20

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def pass_steps(scene: S.Scene) -> int:
        """Steps per pass: ``round(L_z / (v_b dt))`` (at least 1)."""
        return max(1, int(round(scene.L_z / (scene.blade.speed * scene.dt))))

    @property
    def snapshots_dir(self) -> Path:
        return self.out_dir / "snapshots"

    def pass_end_step(self, n: int) -> int:
        return self.blade_start_step + n * self.steps_per_pass

    def log(self, message: str):
        """Append a line to run.log and show it."""
        stamp = datetime.now().strftime("%Y-%m-%d %H:%M:%S")
        with open(self.out_dir / "run.log", "a", encoding="utf-8") as f:
            f.write(f"{stamp} {message}\n")
        self._display.print(message)
        self._display.mark_line()

    def metrics_arrays(self) -> dict:
        """The metrics as a dict of numpy arrays (one entry per record)."""
        return metrics_as_arrays(self.metrics)

    def profiles(self) -> dict:
        """The per-record profiles (layout of profiles.npz)."""
        return {k: np.array(v) for k, v in self._profile_arrays().items()}

    def close(self):
        """Free the engine's Taichi fields (and the frame writer's renderer)."""
        if self.frame_writer is not None:
            self.frame_writer.close()
        if self.engine is not None:
            self.engine.close()
            self.engine = None

    def enable_frames(self, **options):
        """Write frames into ``frames/`` at the frame schedule (``frames_every``):
        attaches a :class:`bladeseg.frames.FrameWriter` (``options``: its
        width, height, mode, color_by, backend) to ``frame_callbacks``. Done by
        :meth:`create` and :meth:`resume` when the scene sets ``frames_every``."""
        from bladeseg.viz.frames import FrameWriter
        if self.frame_writer is not None:
            self.frame_callbacks.remove(self.frame_writer)
            self.frame_writer.close()
        self.frame_writer = FrameWriter(self, **options)
        self.frame_callbacks.insert(0, self.frame_writer)
        return self.frame_writer

    def current_frame(self, **options):
        """The current state as a frame ((H, W, 3) uint8); see :func:`bladeseg.frames.current_frame`."""
        from bladeseg.viz.frames import current_frame
        return current_frame(self, **options)

    def show_frame(self, **options):
        """Show the current frame inline (Jupyter); returns PNG bytes outside IPython."""
        from bladeseg.viz.renderer import show
        return show(self.current_frame(**options))

    def finish_outputs(self, movie: Optional[bool] = None):
        """Write ycm.png and, when the run has frames, movie.mp4 (``movie`` None:
        ``make_movie``); done at the end of :meth:`run`."""
        rows = self.metrics
        try:
            plot_ycm(rows, self.last_fit or refit(self.out_dir), self.out_dir / "ycm.png")
        except Exception as err:  # a plot must not lose a finished run
            self.log(f"could not write ycm.png: {type(err).__name__}: {err}")
        movie = self.make_movie if movie is None else movie
        if movie and self.frame_writer is not None:
            from bladeseg.viz.frames import run_frame_paths, write_run_movie
            if run_frame_paths(self.out_dir):
                t0 = time.perf_counter()
                result = write_run_movie(self.out_dir, fps=self.movie_fps, source="frames")
                self.log(f"movie: {result['paths'][0].name} from {result['frames']} frames at "
                         f"{self.movie_fps} fps ({time.perf_counter() - t0:.1f} s)")
        if self.frame_writer is not None and self.frame_writer.timing.frames:
            t = self.frame_writer.timing
            self.log(f"frames: {t.frames} written in this process, {t.seconds_per_frame * 1e3:.0f} ms each "
                     f"({self.frame_writer.renderer.backend if self.frame_writer.renderer else '-'} backend)")

    def set_frames_every(self, seconds: Optional[float]):
        """Call the frame callbacks every ``seconds`` of simulated time from now
        on (None: never), in steps of ``round(seconds / dt)``. Overrides
        ``scene.run.frames_every`` for this process (not saved in scene.toml)."""
        if seconds is None:
            self.frame_steps = self.next_frame_step = None
            return
        if not seconds > 0:
            raise ValueError(f"frames_every must be a positive time in seconds, got {seconds!r}")
        self.frame_steps = max(1, int(round(seconds / self.scene.dt)))
        self.next_frame_step = self.engine.step_count

    # ------------------------------------------------------------------ create / resume
    @classmethod
    def create(cls, scene: Union[S.Scene, str], out_dir: Union[str, Path, None] = None,
               passes: Optional[int] = None, *, overrides: Iterable[str] = (), use_cache: bool = True,
               overwrite: bool = False, progress: Optional[bool] = None, console: bool = True,
               frames: Union[bool, dict] = True) -> "Run":
        """Prepare a run in ``out_dir`` (default ``outputs/<scene name>``): write
        the resolved scene.toml, get the settled bed (cached), report its depth
        and packing fraction, record N = 0 and checkpoint. ``passes`` overrides
        ``scene.run.passes``. Refuses a directory that already holds a run
        unless ``overwrite`` (then the run's files are replaced; other files stay).
        ``progress``: rich progress bar (None: only on a terminal); ``console``:
        print log lines (they always go to run.log). ``frames``: write frames
        when the scene sets ``run.frames_every`` (a dict: FrameWriter options;
        False: none, the frame callbacks still run)."""
        if isinstance(scene, str):
            scene = S.preset(scene)
        overrides = list(overrides)
        if passes is not None:
            overrides.append(f"run.passes={int(passes)}")
        if overrides:
            scene = scene.with_overrides(overrides)
        scene.validate()
        out = Path(out_dir) if out_dir is not None else default_out_dir(scene)
        existing = [name for name in _RUN_FILES if (out / name).exists()]
        if existing and not overwrite:
            raise RunError(f"{out} already holds a run ({', '.join(existing)}); continue it with "
                           f"'bladeseg resume {out}', or choose another --out, or pass --overwrite")
        out.mkdir(parents=True, exist_ok=True)
        for name in existing:
            (out / name).unlink()
        if overwrite:
            from bladeseg.viz.frames import clear_frames
            clear_frames(out)
            for name in _RUN_OUTPUTS:
                if (out / name).exists():
                    (out / name).unlink()
        snap = out / "snapshots"
        if snap.is_dir():
            for f in snap.glob("pass_*"):
                f.unlink()
        _init_runtime(scene)
        from bladeseg.sim import settle as prepare

        display = _Display(progress, console)
        scene.to_toml(out / "scene.toml")
        with display:
            stub = _LogOnly(out, display)
            stub.log(f"bladeseg run {scene.name} in {out}")
            stub.log(scene.summary())
            steps = cls.pass_steps(scene)
            stub.log(f"one pass = L_z/v_b = {scene.pass_time:.6g} s = round(L_z/(v_b dt)) = {steps} steps "
                     f"of dt = {scene.dt:.4g} s; {scene.run.passes} passes")
            from bladeseg import runtime
            rt = runtime.current()
            stub.log(f"backend {rt.arch}, precision {rt.precision}, threads {rt.threads or 'default'}")
            t0 = time.perf_counter()
            try:
                engine, report = prepare.settled_engine(scene, use_cache=use_cache, progress=display.settle,
                                                        log=stub.log)
            except KeyboardInterrupt:
                msg = (f"interrupted while settling: nothing recorded yet (a settled bed is cached only "
                       f"once it is complete); start again with 'bladeseg resume {out}'")
                stub.log(msg)
                raise RunInterrupted(msg, checkpointed=False) from None
            settle = report.to_dict()
            settle.pop("history", None)
            settle.update(cache_key=S.settle_cache_key(scene), seconds_to_prepare=time.perf_counter() - t0)
            if not report.cached:
                stub.log(f"settled in {report.wall_seconds:.1f} s wall: t = {report.time:.3f} s "
                         f"({report.criterion}), KE/particle = {report.kinetic_energy_per_particle:.3g} J, "
                         f"max overlap {report.max_overlap * 1e3:.4f} mm")
            run = cls(scene, out, engine, blade_start_step=engine.step_count, passes_done=0, metrics=[],
                      profiles=_empty_profiles(), settle=settle,
                      next_frame_step=engine.step_count if scene.run.frames_every else None,
                      pass_wall=0.0, pass_steps_timed=0, display=display)
            if frames and scene.run.frames_every:
                run.enable_frames(**(frames if isinstance(frames, dict) else {}))
            run._report_bed()
            with open(out / "metrics.csv", "w", newline="", encoding="utf-8") as f:
                csv.writer(f).writerow(COLUMN_NAMES)
                f.flush()
                os.fsync(f.fileno())
            wall = 0.0 if report.cached else report.wall_seconds
            run._record(0, wall_seconds=wall, steps=0 if report.cached else report.steps)
            run.checkpoint()
        return run

    @classmethod
    def resume(cls, out_dir: Union[str, Path], passes: Optional[int] = None, *,
               progress: Optional[bool] = None, console: bool = True,
               numerics: Optional[dict] = None, frames: Union[bool, dict] = True) -> "Run":
        """Continue the run in ``out_dir`` from its checkpoint: records written
        after it are rolled back. ``passes`` changes the target number of passes
        (written to scene.toml). ``numerics`` (e.g. ``{"threads": 4}``) may change
        arch/threads/precision (the continuation is then no longer bit-exact).
        ``frames``: as in :meth:`create`; frames written after the checkpoint
        are removed and the numbering continues.
        Without a checkpoint (killed while settling) the run starts over."""
        out = Path(out_dir)
        toml = out / "scene.toml"
        if not toml.exists():
            raise RunError(f"{out} is not a bladeseg run directory (no scene.toml)")
        scene = S.Scene.from_toml(toml)
        overrides = {}
        if passes is not None:
            overrides["run.passes"] = int(passes)
        for k, v in (numerics or {}).items():
            if v is not None:
                overrides[f"numerics.{k}"] = v
        if overrides:
            scene = scene.with_overrides(overrides)
        ck_path = out / "checkpoint.npz"
        if not ck_path.exists():
            run = cls.create(scene, out, overwrite=True, progress=progress, console=console, frames=frames)
            run.log("no checkpoint found: started over from the settled bed")
            return run
        try:
            with np.load(ck_path, allow_pickle=False) as z:
                meta = json.loads(str(z["run_meta"]))
                state = {k[len("engine."):]: z[k] for k in z.files if k.startswith("engine.")}
        except (OSError, ValueError, KeyError) as err:
            raise RunError(f"{ck_path} cannot be read ({err})") from None
        if meta.get("format") != CHECKPOINT_FORMAT:
            raise RunError(f"{ck_path} has checkpoint format {meta.get('format')}, this bladeseg reads "
                           f"{CHECKPOINT_FORMAT}")
        a, b = _flatten(_scene_physics(meta["scene"])), _flatten(_scene_physics(scene.to_dict()))
        changed = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        if changed:
            raise RunError(f"{toml} differs from the scene the checkpoint was taken with "
                           f"({', '.join(changed)}); restore it, or start a new run")
        _init_runtime(scene)
        from bladeseg.sim import settle as prepare
        from bladeseg import runtime

        display = _Display(progress, console)
        rt = runtime.current()
        n_done = int(meta["passes_done"])
        if scene.run.passes < n_done:
            raise RunError(f"the run has {n_done} passes already; ask for at least that many (--passes)")
        rows, profiles, notes = _rollback(out, meta)
        engine = prepare.make_engine(scene, state=state, blade_moving=True)
        if overrides:
            scene.to_toml(toml)
        run = cls(scene, out, engine, blade_start_step=meta["blade_start_step"], passes_done=n_done,
                  metrics=rows, profiles=profiles, settle=meta.get("settle", {}),
                  next_frame_step=meta.get("next_frame_step"), pass_wall=meta.get("pass_wall", 0.0),
                  pass_steps_timed=meta.get("pass_steps_timed", 0), display=display)
        if run.steps_per_pass != int(meta["steps_per_pass"]):
            raise RunError("steps per pass changed since the checkpoint")
        if frames and scene.run.frames_every:
            run.enable_frames(**(frames if isinstance(frames, dict) else {}))
        saved_rt = meta.get("runtime", {})
        run.log(f"resumed from checkpoint at pass {n_done}, step {engine.step_count} "
                f"(t = {engine.time:.6g} s)")
        if saved_rt and (saved_rt.get("arch"), saved_rt.get("precision"), saved_rt.get("threads")) != \
                (rt.arch, rt.precision, rt.threads):
            run.log(f"note: the checkpoint was taken with {saved_rt}, now running {rt.arch}/{rt.precision}/"
                    f"threads {rt.threads}: the continuation is not bit-exact")
        for note in notes:
            run.log(note)
        return run

    # ------------------------------------------------------------------ measuring and recording
    def _blade_z(self, particles) -> float:
        blade = particles.kind == K.BLADE
        if not blade.any():
            return math.nan
        return float(A.wrap_periodic(particles.position[blade, 2], self.scene.L_z)[0])

    def _blade_region(self, particles, blade_z):
        sc = self.scene
        z_c, height = A.surface_profile(particles.position, particles.radius, particles.kind, sc.L_z,
                                        sc.bed.d_small, sc.wall_top, L_x=sc.L_x)
        if not sc.has_blade:
            return None, z_c, height
        region = A.detect_blade_region(z_c, height, blade_z, sc.L_z, particle_diameter=sc.d_mean,
                                       fallback_behind=FIXED_BEHIND_FRACTION * sc.L_z,
                                       fallback_ahead=FIXED_AHEAD_FRACTION * sc.L_z)
        return region, z_c, height

    def _report_bed(self):
        sc = self.scene
        p = self.engine.particles()
        blade_z = self._blade_z(p)
        exclude = (A.fixed_blade_region(blade_z, sc.L_z, FIXED_BEHIND_FRACTION * sc.L_z,
                                        FIXED_AHEAD_FRACTION * sc.L_z) if sc.has_blade else None)
        bed = A.measure_settled_bed(p.position, p.radius, p.kind, sc.wall_top, sc.L_x, sc.L_z, exclude=exclude)
        rel = bed.depth / sc.h - 1.0
        self.settle.update(measured_depth=bed.depth, target_depth=sc.h, depth_relative_error=rel,
                           packing_fraction=bed.packing_fraction)
        self.log(f"settled bed: depth {bed.depth * 1e3:.2f} mm (target h = {sc.h * 1e3:.2f} mm, "
                 f"{rel * 100:+.1f} %), packing fraction {bed.packing_fraction:.3f} "
                 f"(target {sc.bed.packing_fraction:g}), measured outside the blade window")
        if abs(rel) > DEPTH_TOLERANCE:
            msg = (f"scene {sc.name!r}: measured settled depth {bed.depth * 1e3:.2f} mm is {rel * 100:+.1f} % "
                   f"from the target h = {sc.h * 1e3:.2f} mm (more than {DEPTH_TOLERANCE * 100:g} %); "
                   f"bed.packing_fraction sets the particle count (it is {sc.bed.packing_fraction:g}, "
                   f"measured {bed.packing_fraction:.3f})")
            warnings.warn(msg, UserWarning, stacklevel=3)
            self.log("WARNING: " + msg)

    def _measure(self, pass_number: int, wall_seconds: float, steps: int):
        sc, e = self.scene, self.engine
        p = e.particles()
        blade_z = self._blade_z(p)
        region, z_c, height = self._blade_region(p, blade_z)
        mask = region.outside(p.position) if region is not None else None
        seg = A.segregation_index(p.position, p.radius, p.kind, sc.wall_top, mask)
        y_c, c_l, solid = A.concentration_profile(p.position, p.radius, p.kind, sc.wall_top,
                                                  CONCENTRATION_BIN, mask)
        level = A.undisturbed_level(height)
        overlap = e.max_overlap()
        rate = self.n_particles * steps / wall_seconds if wall_seconds > 0 and steps > 0 else math.nan
        row = {
            "pass": pass_number, "step": e.step_count, "time": e.time,
            "blade_time": (e.step_count - self.blade_start_step) * e.dt, "blade_z": blade_z,
            "segregation_index": seg.segregation_index, "y_large": seg.y_large, "y_small": seg.y_small,
            "y_cm": seg.y_cm, "large_fraction": seg.large_fraction, "n_large": seg.n_large,
            "n_small": seg.n_small,
            "region_method": region.method if region else "none",
            "region_z_min": region.z_min if region else math.nan,
            "region_z_max": region.z_max if region else math.nan,
            "region_length": region.length if region else 0.0,
            "surface_level": level, "bump_height": float(np.max(height) - level),
            "kinetic_energy": e.kinetic_energy(), "max_overlap": overlap,
            "max_overlap_over_d_small": overlap / sc.bed.d_small,
            "wall_seconds": float(wall_seconds), "particle_steps_per_second": rate,
            "region_note": region.note if region else "",
        }
        n_y = self._profile_bins()
        c_pad = np.full(n_y, np.nan)
        s_pad = np.zeros(n_y)
        k = min(n_y, len(c_l))
        c_pad[:k], s_pad[:k] = c_l[:k], solid[:k]
        prof = {"pass": pass_number, "c_large": c_pad, "solid_volume": s_pad, "surface_height": height,
                "z_centres": z_c, "blade_z": blade_z, "region_z_min": row["region_z_min"],
                "region_z_max": row["region_z_max"]}
        return p, row, prof

    def _profile_bins(self) -> int:
        return int(math.ceil((self.scene.ly - self.scene.wall_top) / CONCENTRATION_BIN)) + 1

    def _profile_arrays(self) -> dict:
        n_y = self._profile_bins()
        pr = self._profiles
        sc = self.scene
        n_z = max(1, int(round(sc.L_z / sc.bed.d_small)))
        return {
            "pass": np.array(pr["pass"], dtype=np.int64),
            "y_centres": (np.arange(n_y) + 0.5) * CONCENTRATION_BIN,
            "c_large": np.array(pr["c_large"], dtype=np.float64).reshape(-1, n_y),
            "solid_volume": np.array(pr["solid_volume"], dtype=np.float64).reshape(-1, n_y),
            "z_centres": (np.arange(n_z) + 0.5) * (sc.L_z / n_z),
            "surface_height": np.array(pr["surface_height"], dtype=np.float64).reshape(-1, n_z),
            "blade_z": np.array(pr["blade_z"], dtype=np.float64),
            "region_z_min": np.array(pr["region_z_min"], dtype=np.float64),
            "region_z_max": np.array(pr["region_z_max"], dtype=np.float64),
            "concentration_bin_height": np.float64(CONCENTRATION_BIN),
            "surface_bin_width": np.float64(sc.L_z / n_z),
        }

    def _snapshot_due(self, n: int) -> bool:
        every = self.scene.run.snapshot_every_passes
        last = max(self.scene.run.passes, self._target or 0)
        return n == 0 or n == last or (every > 0 and n % every == 0)

    def _record(self, n: int, wall_seconds: float, steps: int):
        particles, row, prof = self._measure(n, wall_seconds, steps)
        with open(self.out_dir / "metrics.csv", "a", newline="", encoding="utf-8") as f:
            csv.writer(f).writerow([_fmt(row[c]) for c in COLUMN_NAMES])
            f.flush()
            os.fsync(f.fileno())
        self.metrics.append(row)
        for key in self._profiles:
            self._profiles[key].append(prof[key])
        _atomic_savez(self.out_dir / "profiles.npz", self._profile_arrays())
        if self._snapshot_due(n):
            write_snapshot(self.snapshots_dir, n, particles, self.engine.box, time=self.engine.time,
                           step=self.engine.step_count, segregation_index=row["segregation_index"],
                           blade_z=row["blade_z"], wall_top=self.scene.wall_top)
        self.last_fit = refit(self.out_dir)
        self.passes_done = n
        rate = row["particle_steps_per_second"]
        self.log(f"pass {n:4d}: Y_CM = {row['segregation_index']:+.4f}  y_L = {row['y_large'] * 1e3:.2f} mm  "
                 f"y_S = {row['y_small'] * 1e3:.2f} mm  c_L = {row['large_fraction']:.3f}  "
                 f"region {row['region_method']} [{_mm(row['region_z_min'])}, {_mm(row['region_z_max'])}] mm  "
                 f"KE = {row['kinetic_energy']:.3g} J  max overlap = {row['max_overlap'] * 1e3:.3f} mm  "
                 f"wall {wall_seconds:.1f} s" + (f"  {rate:.3g} particle-steps/s" if math.isfinite(rate) else ""))
        return row

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self):
        """Write checkpoint.npz atomically (only reads the engine)."""
        from bladeseg import runtime
        rt = runtime.current()
        metrics_path = self.out_dir / "metrics.csv"
        meta = {
            "format": CHECKPOINT_FORMAT, "passes_done": self.passes_done, "step": self.engine.step_count,
            "time": self.engine.time, "blade_start_step": self.blade_start_step,
            "steps_per_pass": self.steps_per_pass, "metrics_bytes": metrics_path.stat().st_size,
            "n_records": len(self.metrics), "next_frame_step": self.next_frame_step,
            "pass_wall": self._pass_wall, "pass_steps_timed": self._pass_steps_timed,
            "settle": _clean_json(self.settle), "scene": self.scene.to_dict(),
            "runtime": {"arch": rt.arch, "precision": rt.precision, "threads": rt.threads},
            "rng": None, "written": datetime.now().isoformat(timespec="seconds"),
        }
        arrays = {"engine." + k: np.asarray(v) for k, v in self.engine.state_dict().items()}
        arrays["run_meta"] = np.array(json.dumps(_clean_json(meta)))
        _atomic_savez(self.out_dir / "checkpoint.npz", arrays)
        self._last_checkpoint_wall = time.monotonic()

    # ------------------------------------------------------------------ driving
    def _on_sigint(self, signum, frame):
        if self._sigint:
            raise KeyboardInterrupt  # second Ctrl-C: abort now
        self._sigint = True

    def _frames_due(self):
        if self.frame_steps is None or self.next_frame_step is None:
            return
        while self.engine.step_count >= self.next_frame_step:
            for callback in list(self.frame_callbacks):
                callback(self.engine)
            self.next_frame_step += self.frame_steps

    def _advance_to(self, end_step: int, pass_number: int, target: int):
        e = self.engine
        sc = self.scene
        minutes = sc.run.checkpoint_every_minutes
        total_steps = self.pass_end_step(target) - self.blade_start_step
        while e.step_count < end_step:
            n = min(end_step - e.step_count, self._chunk)
            if self.next_frame_step is not None and self.frame_steps is not None:
                n = min(n, max(1, self.next_frame_step - e.step_count))
            t0 = time.perf_counter()
            self._in_step = True
            e.step(n)
            self._in_step = False
            dt_wall = time.perf_counter() - t0
            self._pass_wall += dt_wall
            self._pass_steps_timed += n
            # Grow or shrink chunks towards CHUNK_WALL_SECONDS (does not change the trajectory).
            per_step = dt_wall / n
            self._chunk = int(min(max(1, CHUNK_WALL_SECONDS / max(per_step, 1e-9)), 2 * self._chunk + 1))
            self._frames_due()
            rate = self.n_particles * self._pass_steps_timed / self._pass_wall if self._pass_wall > 0 else 0.0
            self._display.update(
                e.step_count - self.blade_start_step if total_steps > 0 else 0,
                f"t = {e.time:.4f} s  {rate:.3g} particle-steps/s",
                f"pass {pass_number}/{target}", heartbeat=self.log)
            if self._sigint:
                raise _Stop()
            if minutes > 0 and time.monotonic() - self._last_checkpoint_wall >= 60.0 * minutes:
                self.checkpoint()
                self.log(f"checkpoint (every {minutes:g} min) at step {e.step_count}, in pass {pass_number}")

    def run(self, passes: Optional[int] = None) -> "Run":
        """Drive the blade until ``passes`` passes are recorded (default
        ``scene.run.passes``). Ctrl-C checkpoints and raises :class:`RunInterrupted`."""
        target = self.scene.run.passes if passes is None else int(passes)
        if target < self.passes_done:
            raise RunError(f"the run has {self.passes_done} passes already")
        self._target = target
        sc = self.scene
        every = sc.run.checkpoint_every_passes
        use_signal = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, self._on_sigint) if use_signal else None
        self._sigint = False
        self._last_checkpoint_wall = time.monotonic()
        try:
            with self._display:
                total = self.pass_end_step(target) - self.blade_start_step
                self._display.start_passes(total, self.engine.step_count - self.blade_start_step)
                self._frames_due()
                while self.passes_done < target:
                    n = self.passes_done + 1
                    self._advance_to(self.pass_end_step(n), n, target)
                    wall, steps = self._pass_wall, self._pass_steps_timed
                    self._pass_wall, self._pass_steps_timed = 0.0, 0
                    row = self._record(n, wall, steps)
                    for callback in list(self.pass_callbacks):
                        callback(self, row)
                    if every > 0 and n % every == 0 and n < target:
                        self.checkpoint()
                    if self._sigint:
                        raise _Stop()
                self.checkpoint()
        except (_Stop, KeyboardInterrupt) as exc:
            self.interrupted = True
            self.finish_outputs(movie=False)
            if self._in_step:
                # A second Ctrl-C inside a step: the state may be half-updated.
                self._in_step = False
                msg = (f"aborted inside a step; the last checkpoint is kept (resume with "
                       f"'bladeseg resume {self.out_dir}')")
                self.log(msg)
                raise RunInterrupted(msg, checkpointed=False) from None
            self.checkpoint()
            msg = (f"interrupted at pass {self.passes_done} (+{self.engine.step_count - self.pass_end_step(self.passes_done)} "
                   f"steps), t = {self.engine.time:.6g} s; checkpoint written; continue with "
                   f"'bladeseg resume {self.out_dir}'")
            self.log(msg)
            raise RunInterrupted(msg) from (None if isinstance(exc, _Stop) else exc)
        finally:
            if use_signal:
                signal.signal(signal.SIGINT, previous)
        self.finish_outputs()
        fit = self.last_fit or {}
        self.log(f"done: {self.passes_done} passes; fit: {fit.get('verdict', 'n/a')}")
        return self


class _Stop(Exception):
    """Internal: Ctrl-C seen between chunks."""


class _LogOnly:
    """Logging before the Run object exists."""

    def __init__(self, out: Path, display: _Display):
        self.out, self.display = out, display

    def log(self, message: str):
        stamp = datetime.now().strftime("%Y-%m-%d %H:%M:%S")
        with open(self.out / "run.log", "a", encoding="utf-8") as f:
            f.write(f"{stamp} {message}\n")
        self.display.print(message)


def _mm(v) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v * 1e3:.1f}"


def _empty_profiles() -> dict:
    return {k: [] for k in ("pass", "c_large", "solid_volume", "surface_height", "z_centres", "blade_z",
                            "region_z_min", "region_z_max")}


def _rollback(out: Path, meta: dict):
    """Undo what was recorded after the checkpoint: truncate metrics.csv to its
    length then, drop later profiles and snapshots. Returns (rows, profiles)."""
    notes = []
    n_done = int(meta["passes_done"])
    metrics = out / "metrics.csv"
    size = int(meta["metrics_bytes"])
    actual = metrics.stat().st_size if metrics.exists() else -1
    if actual < size:
        raise RunError(f"{metrics} is shorter ({actual} bytes) than at the checkpoint ({size} bytes): "
                       f"records the checkpoint relies on are missing")
    if actual > size:
        with open(metrics, "r+b") as f:
            f.truncate(size)
            f.flush()
            os.fsync(f.fileno())
        notes.append(f"rolled back {actual - size} bytes of metrics.csv written after the checkpoint")
    rows = read_metrics(out)
    if len(rows) != int(meta["n_records"]) or (rows and rows[-1]["pass"] != n_done):
        raise RunError(f"{metrics} holds {len(rows)} records ending at pass "
                       f"{rows[-1]['pass'] if rows else None}; the checkpoint expects {meta['n_records']} "
                       f"ending at pass {n_done}")
    profiles = _empty_profiles()
    ppath = out / "profiles.npz"
    if ppath.exists():
        with np.load(ppath, allow_pickle=False) as z:
            keep = z["pass"] <= n_done
            if int(keep.sum()) != len(rows):
                raise RunError(f"{ppath} holds {int(keep.sum())} records up to pass {n_done}, "
                               f"metrics.csv {len(rows)}")
            if not keep.all():
                notes.append(f"dropped {int((~keep).sum())} profile records after pass {n_done}")
            z_centres = z["z_centres"]
            for i in np.flatnonzero(keep):
                profiles["pass"].append(int(z["pass"][i]))
                profiles["c_large"].append(z["c_large"][i])
                profiles["solid_volume"].append(z["solid_volume"][i])
                profiles["surface_height"].append(z["surface_height"][i])
                profiles["z_centres"].append(z_centres)
                profiles["blade_z"].append(float(z["blade_z"][i]))
                profiles["region_z_min"].append(float(z["region_z_min"][i]))
                profiles["region_z_max"].append(float(z["region_z_max"][i]))
    snap = out / "snapshots"
    if snap.is_dir():
        dropped = 0
        for f in sorted(snap.glob("pass_*")):
            try:
                k = int(f.name[5:9])
            except ValueError:
                continue
            if k > n_done:
                f.unlink()
                dropped += 1
        if dropped:
            notes.append(f"removed {dropped} snapshot files after pass {n_done}")
    from bladeseg.viz.frames import rollback_frames
    dropped_frames = rollback_frames(out, int(meta["step"]))
    if dropped_frames:
        notes.append(f"removed {dropped_frames} frames written after the checkpoint (step {int(meta['step'])})")
    for tmp in list(out.glob(".*.tmp")) + (list(snap.glob(".*.tmp")) if snap.is_dir() else []):
        tmp.unlink()
    if rows:
        refit(out)
    return rows, profiles, notes


def run_scene(scene_or_preset: Union[S.Scene, str], out_dir: Union[str, Path, None] = None,
              passes: Optional[int] = None, overrides: Iterable[str] = (), *, use_cache: bool = True,
              overwrite: bool = False, progress: Optional[bool] = None, console: bool = True,
              frame_callbacks: Sequence[Callable] = (), pass_callbacks: Sequence[Callable] = (),
              frames: Union[bool, dict] = True, movie: bool = True) -> Run:
    """Create and run a scene (a :class:`~bladeseg.scene.Scene`, a preset name
    or a path to a scene TOML file) in ``out_dir``; returns the finished
    :class:`Run` (``run.metrics``, ``run.metrics_arrays()``, ``run.last_fit``).

    ``overrides``: ``key=value`` strings, as ``bladeseg run --set``; ``frames``,
    ``movie``: see :meth:`Run.create` and ``Run.make_movie``."""
    scene = scene_or_preset
    if isinstance(scene, (str, Path)):
        text = str(scene)
        if text.endswith(".toml") or Path(text).is_file():
            scene = S.Scene.from_toml(text)
        else:
            scene = S.preset(text)
    run = Run.create(scene, out_dir, passes, overrides=overrides, use_cache=use_cache, overwrite=overwrite,
                     progress=progress, console=console, frames=frames)
    run.make_movie = movie
    run.frame_callbacks.extend(frame_callbacks)
    run.pass_callbacks.extend(pass_callbacks)
    return run.run()
