"""One Taichi runtime per process: backend, precision and threads are chosen once.

Taichi fields must be created after ``ti.init`` and a second ``ti.init`` destroys
every field, so all of bladeseg goes through :func:`init` / :func:`ensure_init`.
Positions are always stored in f64 (see ``POSITION_DTYPE``); ``precision``
selects the dtype of everything else (velocities, forces, contact history).
In f32 mode a coordinate of a 0.9 m domain would resolve only ~6e-8 m, coarser
than the overlaps of stiff contacts, so positions stay f64 and only relative
vectors are narrowed to f32.
"""
from __future__ import annotations

import contextlib
import sys
from dataclasses import dataclass

import taichi as ti

from bladeseg.backends import ARCHES, PRECISIONS
POSITION_DTYPE = ti.f64


@dataclass(frozen=True)
class Runtime:
    arch: str
    precision: str
    threads: int | None

    @property
    def real(self):
        return ti.f32 if self.precision == "f32" else ti.f64

    @property
    def np_real(self):
        import numpy as np
        return np.float32 if self.precision == "f32" else np.float64


_current: Runtime | None = None


def init(arch: str = "cpu", precision: str = "f64", threads: int | None = None,
         debug: bool = False, quiet: bool = True) -> Runtime:
    """Start Taichi once. Calling again with the same settings is a no-op;
    different settings raise, because re-initialising would destroy live fields."""
    global _current
    if arch not in ARCHES:
        raise ValueError(f"unknown arch {arch!r}; choose one of {', '.join(ARCHES)}")
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; choose f32 or f64")
    if threads is not None and threads < 1:
        raise ValueError("threads must be >= 1")
    want = Runtime(arch, precision, threads)
    if _current is not None:
        if want != _current and not (threads is None and want.arch == _current.arch
                                     and want.precision == _current.precision):
            raise RuntimeError(
                f"Taichi is already running with {_current}; a process can use one "
                f"backend/precision/thread setting (start a new process to change it)")
        return _current
    kwargs = dict(arch=getattr(ti, arch), default_fp=want.real, default_ip=ti.i32,
                  debug=debug, offline_cache=True)
    if not quiet:  # quiet: the TI_LOG_LEVEL=warn that bladeseg sets on import
        kwargs["log_level"] = ti.INFO
    if threads is not None and arch == "cpu":
        kwargs["cpu_max_num_threads"] = threads
    # ti.init prints "[Taichi] Starting on arch=..." to stdout unconditionally;
    # keep stdout clean for the JSON/CSV that bladeseg commands print
    with contextlib.redirect_stdout(sys.stderr):
        ti.init(**kwargs)
    actual = ti.lang.impl.current_cfg().arch
    if arch != "cpu" and actual == ti.cpu:
        import warnings
        warnings.warn(f"backend {arch!r} is not available here; Taichi fell back to cpu")
        want = Runtime("cpu", precision, threads)
    _current = want
    return want


def ensure_init(**kwargs) -> Runtime:
    """The running runtime, starting a default (cpu, f64) one if none is running."""
    return _current if _current is not None else init(**kwargs)


def current() -> Runtime | None:
    return _current
