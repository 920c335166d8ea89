"""Figures of the bed's segregation: ``Y_CM(N)`` with its exponential fit, the
same for several runs, and the concentration profiles ``c_L(y)`` at several
``N``. Each figure function takes plain arrays; ``*_from_run`` reads a run
directory (``metrics.csv``, ``fit.json``, ``profiles.npz``, ``scene.toml``).
"""
from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from bladeseg.errors import DamagedFileError, RunError
from bladeseg.io.profiles import read_profiles
from bladeseg.viz.figures_base import (FigureSkipped, choose_passes, integer_ticks, new_figure, pass_colourbar,
                                       pass_colours, read_input, require_file, run_info)

__all__ = ["ycm_figure", "ycm_from_run", "ycm_series", "ycm_comparison_figure", "ycm_comparison_from_runs",
           "profiles_figure", "profiles_from_run"]

WHOLE_BED_COLUMN = "segregation_index_whole_bed"


def _fit_curve(fit: Optional[dict], n_max: float):
    """(N, Y) of the fitted exponential, or None when ``fit`` has no fit."""
    if not fit or not fit.get("fitted") or fit.get("tau") is None or fit.get("y_max") is None:
        return None
    from bladeseg.analysis import exponential_model
    n = np.linspace(0.0, max(float(n_max), 1.0), 300)
    return n, exponential_model(n, fit["y0"], fit["y_max"], fit["tau"])


def _fit_label(fit: dict) -> str:
    if fit.get("tau_err") is None or fit.get("y_max_err") is None:
        return "fit"
    return (f"fit: $\\tau$ = {fit['tau']:.3g} $\\pm$ {fit['tau_err']:.2g} passes, "
            f"$Y_{{max}}$ = {fit['y_max']:.3g} $\\pm$ {fit['y_max_err']:.2g}")


def ycm_figure(N: Sequence[float], Y: Sequence[float], fit: Optional[dict] = None,
               Y_whole_bed: Optional[Sequence[float]] = None, title: Optional[str] = None):
    """``Y_CM`` against the pass number ``N`` (markers) with the fitted
    exponential ``(Y_max - Y_0)(1 - exp(-N/tau)) + Y_0`` (``fit`` as in
    fit.json) and, when given, the whole-bed ``Y_CM`` (no blade region
    excluded). The title says whether the exponential describes the series."""
    N, Y = np.asarray(N, dtype=float), np.asarray(Y, dtype=float)
    fig = new_figure()
    ax = fig.add_subplot()
    ax.plot(N, Y, "o", color="C0", label="$Y_{CM}$ outside the blade region", gid="ycm")
    if Y_whole_bed is not None and np.isfinite(np.asarray(Y_whole_bed, dtype=float)).any():
        ax.plot(N, np.asarray(Y_whole_bed, dtype=float), "s", ms=4, mfc="none", color="C2",
                label="$Y_{CM}$ whole bed", gid="ycm_whole_bed")
    curve = _fit_curve(fit, N.max() if N.size else 1.0)
    if curve is not None:
        ax.plot(*curve, "-", color="C1", label=_fit_label(fit), gid="fit")
    if fit and "exponential_ok" in fit:
        ok = bool(fit.get("exponential_ok"))
        verdict = ("exponential model describes the series" if ok
                   else "exponential model does NOT describe the series well")
        ax.set_title(verdict if title is None else f"{title}: {verdict}", fontsize=10,
                     color="black" if ok else "C3")
    elif title:
        ax.set_title(title, fontsize=10)
    ax.set_xlabel("passes N [-]")
    integer_ticks(ax.xaxis)
    ax.set_ylabel("segregation index $Y_{CM}$ [-]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    return fig


def ycm_series(run_dir) -> dict:
    """``N``, ``Y``, whole-bed ``Y`` (or None) and the fit of a run: fit.json
    when present, else refitted from metrics.csv (nothing is written)."""
    from bladeseg.io.metrics import read_metrics
    info = run_info(run_dir)
    require_file(info.path, "metrics.csv")
    try:
        rows = read_metrics(info.path)
    except ValueError as err:
        raise FigureSkipped(f"metrics.csv is unreadable ({err})") from None
    if not rows:
        raise FigureSkipped("metrics.csv holds no records yet")
    N = np.array([r["pass"] for r in rows], dtype=float)
    Y = np.array([r["segregation_index"] for r in rows], dtype=float)
    whole = (np.array([r[WHOLE_BED_COLUMN] for r in rows], dtype=float) if WHOLE_BED_COLUMN in rows[0]
             else None)
    from bladeseg.io.fitfile import read_fit, refit
    try:
        fit = read_fit(info.path)
    except DamagedFileError:
        fit = None
    if fit is None or len(fit["N"]) != len(rows):  # stale, damaged or missing: refit
        fit = refit(info.path, write=False)
    return {"name": info.name, "N": N, "Y": Y, "Y_whole_bed": whole, "fit": fit}


def ycm_from_run(run_dir):
    """:func:`ycm_figure` of a run directory."""
    s = ycm_series(run_dir)
    return ycm_figure(s["N"], s["Y"], s["fit"], s["Y_whole_bed"], title=s["name"])


def ycm_comparison_figure(series: Sequence[dict]):
    """``Y_CM(N)`` of several runs on one axis: markers per run, its fit as a
    line of the same colour. ``series``: dicts with ``name``, ``N``, ``Y``
    and optionally ``fit`` (as :func:`ycm_series` returns)."""
    fig = new_figure(7.2, 4.6)
    ax = fig.add_subplot()
    for i, s in enumerate(series):
        colour = f"C{i % 10}"
        fit = s.get("fit") or {}
        label = s["name"]
        if fit.get("fitted") and fit.get("tau") is not None:
            label += f" ($\\tau$ = {fit['tau']:.3g}, $Y_{{max}}$ = {fit['y_max']:.3g})"
        ax.plot(s["N"], s["Y"], "o", ms=4, color=colour, label=label, gid=f"ycm_{i}")
        curve = _fit_curve(fit, np.max(s["N"]) if len(s["N"]) else 1.0)
        if curve is not None:
            ax.plot(*curve, "-", lw=1, color=colour, gid=f"fit_{i}")
    ax.set_xlabel("passes N [-]")
    integer_ticks(ax.xaxis)
    ax.set_ylabel("segregation index $Y_{CM}$ [-]")
    ax.set_title(f"$Y_{{CM}}(N)$ of {len(series)} runs (lines: exponential fits)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    return fig


def ycm_comparison_from_runs(run_dirs: Sequence) -> tuple:
    """(figure, skipped) of the runs' ``Y_CM(N)``; ``skipped`` maps a run
    directory without usable metrics to the reason. The figure is None when
    fewer than two runs have metrics."""
    series, skipped = [], {}
    for d in run_dirs:
        try:
            series.append(ycm_series(d))
        except (FigureSkipped, RunError) as err:
            skipped[str(d)] = str(err)
    return (ycm_comparison_figure(series) if len(series) > 1 else None), skipped


def profiles_figure(y: Sequence[float], c_large: np.ndarray, passes: Sequence[int],
                    h: Optional[float] = None, count: int = 6, show: Optional[Sequence[int]] = None):
    """The concentration of large particles ``c_L`` (horizontal) against the
    height above the wall top ``y`` [m, drawn in mm] at several passes, one
    line per pass coloured by ``N``; with the depth ``h`` [m] a second axis
    gives ``y/h``. ``c_large`` is ``(n, n_y)`` (NaN in empty slabs); ``show``
    lists the passes to draw (default: ``count`` spread from first to last)."""
    y = np.asarray(y, dtype=float)
    c_large = np.atleast_2d(np.asarray(c_large, dtype=float))
    passes = np.asarray(passes, dtype=int)
    if c_large.shape != (passes.size, y.size):
        raise ValueError(f"c_large has shape {c_large.shape}, expected ({passes.size}, {y.size}) "
                         f"(passes, heights)")
    if show is None:
        rows = choose_passes(passes, count)
    else:
        rows = np.array([int(np.flatnonzero(passes == n)[0]) for n in show if n in passes], dtype=int)
    colours, norm, cmap = pass_colours(passes[rows])
    fig = new_figure(5.2, 5.0)
    ax = fig.add_subplot()
    for colour, i in zip(colours, rows):
        ax.plot(c_large[i], y * 1e3, "-o", ms=3, lw=1.2, color=colour, label=f"N = {passes[i]}",
                gid=f"profile_pass{passes[i]}")
    ax.set_xlabel("large-particle concentration $c_L$ [-]")
    ax.set_ylabel("height above the wall top $y$ [mm]")
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(bottom=0.0)
    if h is not None and math.isfinite(h) and h > 0:
        scale = 1e3 * h
        second = ax.secondary_yaxis("right", functions=(lambda v: v / scale, lambda v: v * scale))
        second.set_ylabel(f"$y / h$ [-] (h = {h * 1e3:.1f} mm)")
    ax.set_title("$c_L(y)$ outside the blade region", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    if rows.size > 1:
        pass_colourbar(fig, ax, norm, cmap)
    return fig


def profiles_from_run(run_dir, count: int = 6):
    """:func:`profiles_figure` of a run's ``profiles.npz`` (depth from scene.toml)."""
    info = run_info(run_dir)
    require_file(info.path, "profiles.npz")
    data = read_input(read_profiles, info.path, "profiles.npz", ("pass", "y_centres", "c_large"))
    if data["pass"].size == 0:
        raise FigureSkipped("profiles.npz holds no records yet")
    return profiles_figure(data["y_centres"], data["c_large"], data["pass"], h=info.h, count=count)
