"""The study's figures from a :class:`~bladeseg.sweep.collect.Collection`
(matplotlib figures without pyplot, :func:`bladeseg.viz.figures_base.new_figure`):

=================  ====================================================================
name               what it shows
=================  ====================================================================
``ycm``            ``Y_CM(N)`` of every case: each seed a thin line, the seed mean bold
``collapse``       ``(Y_CM - Y_0)/(Y_max - Y_0)`` against ``N / tau`` (seed means, each
                   case with its own fit) and ``1 - exp(-N/tau)``
``tau_ratio``      ``tau`` against ``h/h_b``, one series per depth ``h/d_L``
``tau_scaling``    ``tau`` against ``x = sqrt(g h^5)/(v_b h_b d_mean)`` with the line
                   ``tau = k x`` through the origin (slope and centred R^2 in the legend)
``mean_speed``     the mean speed near the blade ``/ v_b`` against ``h_b/h``, per depth
                   (only where runs recorded ``flow/mean_speed.csv``)
=================  ====================================================================

Error bars on tau are the fit's standard errors; on the mean speed, the
standard deviation over seeds. Cases whose exponential fit is poor are drawn
with open markers (and left out of the line: :func:`bladeseg.sweep.collect.scaling`).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence, Union

import numpy as np

from bladeseg.viz.figures_base import DEFAULT_FORMATS, FigureSkipped, new_figure, save_figure

__all__ = ["FIGURE_NAMES", "GOOD_LABEL", "POOR_LABEL", "collection_figures", "write_collection_figures",
           "ycm_cases_figure", "collapse_figure", "tau_ratio_figure", "tau_scaling_figure", "mean_speed_figure"]

GOOD_LABEL = "exponential fit ok"
POOR_LABEL = "poor exponential fit (left out of the line)"


def _colours(n: int) -> list:
    from matplotlib import colormaps
    cmap = colormaps["tab10" if n <= 10 else "viridis"]
    return [cmap(i if n <= 10 else i / max(n - 1, 1)) for i in range(n)]


def ycm_cases_figure(collection):
    """Every run's ``Y_CM(N)`` (thin) and each case's seed mean (bold)."""
    fig = new_figure(7.0, 4.4)
    ax = fig.add_subplot()
    for colour, c in zip(_colours(len(collection.cases)), collection.cases):
        for r in c.runs:
            ax.plot(r.N, r.Y, color=colour, lw=0.7, alpha=0.55)
        ax.plot(c.N, c.Y_mean, color=colour, lw=2.2, label=f"{c.case} ({len(c.runs)} seeds)")
    ax.set_xlabel("pass N [-]")
    ax.set_ylabel("Y_CM [-]")
    ax.set_title("Y_CM(N): seeds thin, seed mean bold")
    ax.legend(fontsize="small")
    return fig


def _fitted_cases(collection) -> list:
    """The cases with a fit; :class:`FigureSkipped` when there is none."""
    fitted = [c for c in collection.cases if c.fit is not None]
    if not fitted:
        raise FigureSkipped("no case could be fitted")
    return fitted


def collapse_figure(collection):
    """The seed means rescaled by each case's own fit, against ``1 - exp(-N/tau)``."""
    from bladeseg.analysis.fit import collapse
    fitted = _fitted_cases(collection)
    fig = new_figure(6.4, 4.4)
    ax = fig.add_subplot()
    top = 0.0
    for colour, c in zip(_colours(len(fitted)), fitted):
        u, v = collapse(c.N, c.Y_mean, c.fit)
        top = max(top, float(np.nanmax(u)))
        ok = c.fit.exponential_ok
        ax.plot(u, v, "o", ms=4, color=colour, mfc=colour if ok else "none",
                label=c.case + ("" if ok else " (poor fit)"))
    u = np.linspace(0.0, max(top, 1.0), 200)
    ax.plot(u, -np.expm1(-u), "k-", lw=1.5, label="1 - exp(-N/tau)")
    ax.set_xlabel("N / tau [-]")
    ax.set_ylabel("(Y_CM - Y_0) / (Y_max - Y_0) [-]")
    ax.set_title("collapse of the seed means")
    ax.legend(fontsize="small")
    return fig


def _tau_points(ax, xs, cases, colour, label):
    """tau with error bars at ``xs``: good fits filled, poor ones open."""
    for ok, suffix in ((True, ""), (False, " (poor fit)")):
        sel = [(x, c) for x, c in zip(xs, cases) if c.exponential_ok == ok]
        if not sel:
            continue
        x = np.array([s[0] for s in sel])
        tau = np.array([s[1].fit.tau for s in sel])
        err = np.array([s[1].fit.tau_err if math.isfinite(s[1].fit.tau_err) else 0.0 for s in sel])
        ax.errorbar(x, tau, yerr=err, fmt="o", color=colour, mfc=colour if ok else "none", capsize=3,
                    label=(label or (GOOD_LABEL if ok else POOR_LABEL)) + (suffix if label else ""))


def _off_scale(ax, points):
    """Keep the good fits in view: a poor fit whose tau is beyond 1.3 x the highest good
    ``tau + error`` (often an extrapolated plateau) is named at the top edge instead."""
    good = [c.fit.tau + (c.fit.tau_err if math.isfinite(c.fit.tau_err) else 0.0) for _, c in points
            if c.exponential_ok]
    if not good:
        return
    top = 1.3 * max(good)
    ax.set_ylim(0.0, top)
    lo, hi = ax.get_xlim()
    for x, c in points:
        if c.fit.tau > top:
            left = x - lo < 0.5 * (hi - lo)
            ax.annotate(f"{c.case}: tau = {c.fit.tau:.3g} (off scale)", (x, top), textcoords="offset points",
                        xytext=(6 if left else -6, -16), ha="left" if left else "right", fontsize="x-small",
                        arrowprops={"arrowstyle": "->"})


def _by_depth(collection):
    depths = {}
    for c in collection.cases:
        if c.fit is not None:
            depths.setdefault(float(c.scene.bed.depth_over_dL), []).append(c)
    return dict(sorted(depths.items()))


def tau_ratio_figure(collection):
    """tau against ``h/h_b``, one series per bed depth."""
    depths = _by_depth(collection)
    if not depths:
        raise FigureSkipped("no case could be fitted")
    fig = new_figure(6.4, 4.2)
    ax = fig.add_subplot()
    for colour, (depth, cases) in zip(_colours(len(depths)), depths.items()):
        cases = sorted(cases, key=lambda c: c.scene.blade.height_ratio)
        _tau_points(ax, [c.scene.blade.height_ratio for c in cases], cases, colour, f"h = {depth:g} d_L")
    _off_scale(ax, [(c.scene.blade.height_ratio, c) for cases in depths.values() for c in cases])
    ax.set_xlabel("h / h_b [-]")
    ax.set_ylabel("tau [passes]")
    ax.set_title("tau against blade height (error bars: fit standard errors)")
    ax.legend(fontsize="small")
    return fig


def tau_scaling_figure(collection):
    """tau against ``x`` with the through-origin line over the good fits."""
    fitted = _fitted_cases(collection)
    fig = new_figure(6.4, 4.4)
    ax = fig.add_subplot()
    _tau_points(ax, [c.x for c in fitted], fitted, "tab:blue", None)
    x = np.linspace(0.0, 1.05 * max(c.x for c in fitted), 100)
    s, r = collection.scaling, collection.scaling_resolved
    if s is not None and math.isfinite(s.slope):
        ax.plot(x, s.slope * x, "k-", lw=1.2, label=s.label())
    if r is not None and math.isfinite(r.slope) and (s is None or r.cases != s.cases):
        ax.plot(x, r.slope * x, "k--", lw=1.0, label="every resolved tau: " + r.label())
    for c in fitted:
        ax.annotate(c.case, (c.x, c.fit.tau), textcoords="offset points", xytext=(4, 4), fontsize="x-small")
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0)
    _off_scale(ax, [(c.x, c) for c in fitted])
    ax.set_xlabel("x = sqrt(g h^5) / (v_b h_b d_mean) [-]")
    ax.set_ylabel("tau [passes]")
    ax.set_title("tau against the inertial scale")
    ax.legend(fontsize="small")
    return fig


def mean_speed_figure(collection):
    """The runs' mean speed near the blade / v_b against ``h_b/h``, per depth."""
    rows = [(c, *c.mean_speed()) for c in collection.cases]
    rows = [r for r in rows if math.isfinite(r[1])]
    if not rows:
        raise FigureSkipped("no run recorded flow/mean_speed.csv (record.mean_speed = true records it)")
    depths = {}
    for c, v, e in rows:
        depths.setdefault(float(c.scene.bed.depth_over_dL), []).append((1.0 / c.scene.blade.height_ratio, v, e))
    fig = new_figure(6.4, 4.2)
    ax = fig.add_subplot()
    for colour, (depth, pts) in zip(_colours(len(depths)), sorted(depths.items())):
        pts.sort()
        ax.errorbar([p[0] for p in pts], [p[1] for p in pts], yerr=[p[2] if math.isfinite(p[2]) else 0.0
                                                                   for p in pts],
                    fmt="o-", color=colour, capsize=3, label=f"h = {depth:g} d_L")
    ax.set_xlabel("h_b / h [-]")
    ax.set_ylabel("mean speed / v_b [-]")
    ax.set_title("mean speed near the blade (error bars: std over seeds)")
    ax.legend(fontsize="small")
    return fig


FIGURES = {"ycm": ycm_cases_figure, "collapse": collapse_figure, "tau_ratio": tau_ratio_figure,
           "tau_scaling": tau_scaling_figure, "mean_speed": mean_speed_figure}
FIGURE_NAMES = tuple(FIGURES)


def collection_figures(collection) -> tuple:
    """``({name: Figure}, {name: one-line reason})`` of every figure that can be drawn."""
    figures, skipped = {}, {}
    for name, draw in FIGURES.items():
        try:
            figures[name] = draw(collection)
        except FigureSkipped as why:
            skipped[name] = str(why)
    return figures, skipped


def write_collection_figures(collection, out_dir: Union[str, Path],
                             formats: Sequence[str] = DEFAULT_FORMATS) -> tuple:
    """Every figure as ``out_dir/<name>.<format>`` (atomically); returns ``(paths, skipped)``."""
    figures, skipped = collection_figures(collection)
    paths = []
    for name, fig in figures.items():
        paths += save_figure(fig, out_dir, name, formats)
    return paths, skipped
