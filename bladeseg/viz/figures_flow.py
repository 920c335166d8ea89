"""Figures of the flow around the blade: the blade-frame velocity field, the
mean speed per pass and the surface bump over passes. Each figure function
takes plain arrays; ``*_from_run`` reads ``RUN_DIR/flow/`` (formats in
``docs/figures.md`` and :mod:`bladeseg.io.flow`).

Lengths are drawn in units of the blade height ``h_b`` with ``z_rel = z -
blade_z`` (the blade's centre at 0, the wall top at ``y = 0``); velocities in
units of the blade speed ``v_b``.
"""
from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from bladeseg.io import flow as F
from bladeseg.viz.figures_base import (FigureSkipped, integer_ticks, new_figure, pass_colourbar, pass_colours,
                                       read_input, run_info, scalar)

__all__ = ["velocity_field_figure", "velocity_field_from_run", "mean_speed_figure", "mean_speed_from_run",
           "bump_figure", "bump_from_run", "draw_blade"]

BLADE_WIDTH_OVER_HB = 0.08
"""Drawn blade width when the blade sphere diameter is not known [h_b]."""
ARROW_CELLS = 1.5
"""The fastest arrow spans this many cells."""


def draw_blade(ax, width: float = BLADE_WIDTH_OVER_HB):
    """The blade as a grey bar at ``z_rel = 0`` from the wall top (0) to ``h_b``
    (1), ``width`` wide, in axes of ``h_b`` units; returns the patch."""
    from matplotlib.patches import Rectangle
    patch = Rectangle((-0.5 * width, 0.0), width, 1.0, facecolor="0.25", edgecolor="black", lw=0.8,
                      zorder=4, label="blade", gid="blade")
    ax.add_patch(patch)
    return patch


def velocity_field_figure(z_rel: Sequence[float], y: Sequence[float], v_z: np.ndarray, v_y: np.ndarray,
                          h_b: float, v_b: float, v_x: Optional[np.ndarray] = None, h: Optional[float] = None,
                          z_range: Optional[tuple] = None, blade_width: Optional[float] = None):
    """The mean velocity field around the blade: arrows ``(v_z, v_y) / v_b`` at
    the cell centres ``(z_rel, y) / h_b`` over the colour of the mean-velocity
    magnitude ``|<v>| / v_b`` (``v_x`` included when given), the blade drawn,
    the bed depth ``h`` (the scene's target depth) dashed. Fields are ``(n_y, n_z)``, NaN where a
    cell had no samples (left blank). ``z_range``: (lo, hi) of ``z_rel`` [m]
    to draw (default all cells); ``blade_width`` [m]."""
    z_rel, y = np.asarray(z_rel, dtype=float), np.asarray(y, dtype=float)
    v_z, v_y = np.asarray(v_z, dtype=float), np.asarray(v_y, dtype=float)
    if v_z.shape != (y.size, z_rel.size) or v_y.shape != v_z.shape:
        raise ValueError(f"v_z and v_y must be (n_y, n_z) = ({y.size}, {z_rel.size}), "
                         f"got {v_z.shape} and {v_y.shape}")
    if not (h_b > 0 and v_b > 0):
        raise ValueError(f"h_b and v_b must be positive, got h_b = {h_b!r}, v_b = {v_b!r}")
    columns = np.arange(z_rel.size)
    if z_range is not None:
        columns = np.flatnonzero((z_rel >= z_range[0]) & (z_rel <= z_range[1]))
        if columns.size == 0:
            raise ValueError(f"no cell has z_rel in [{z_range[0]:g}, {z_range[1]:g}] m")
    z_rel, v_z, v_y = z_rel[columns], v_z[:, columns], v_y[:, columns]
    speed2 = v_z ** 2 + v_y ** 2
    if v_x is not None:
        speed2 = speed2 + np.asarray(v_x, dtype=float)[:, columns] ** 2
    X, Y = np.meshgrid(z_rel / h_b, y / h_b)
    U, V = np.ma.masked_invalid(v_z / v_b), np.ma.masked_invalid(v_y / v_b)
    speed = np.ma.masked_invalid(np.sqrt(speed2) / v_b)

    span = (X.max() - X.min()) if X.size > 1 else 1.0
    height = max(float(Y.max()) if Y.size else 1.0, 1.0) + 0.5
    width = float(np.clip(3.0 + 9.0 * span / max(span, height), 5.0, 12.0))
    fig = new_figure(width, float(np.clip(width * height / max(span, 1e-9) + 1.5, 3.0, 7.0)))
    ax = fig.add_subplot()
    mesh = ax.pcolormesh(X, Y, speed, shading="nearest", cmap="magma", gid="speed")
    bar = fig.colorbar(mesh, ax=ax, shrink=0.9)
    bar.set_label("mean-velocity magnitude $|\\langle v\\rangle| / v_b$ [-]")
    cell = min(np.min(np.diff(z_rel)) if z_rel.size > 1 else 1.0,
               np.min(np.diff(y)) if y.size > 1 else 1.0) / h_b
    fastest = float(np.ma.max(np.ma.sqrt(U ** 2 + V ** 2))) if U.count() else 0.0
    scale = (fastest if fastest > 0 else 1.0) / (ARROW_CELLS * cell)
    quiver = ax.quiver(X, Y, U, V, angles="xy", scale_units="xy", scale=scale, color="white",
                       width=0.003, gid="velocity")
    # the key arrow is v_b, or a round fraction of it when the flow is much slower
    key = 1.0 if fastest >= 0.25 or fastest == 0 else float(f"{fastest:.1g}")
    ax.quiverkey(quiver, 0.85, 1.03, key, "$v_b$" if key == 1.0 else f"{key:g} $v_b$", labelpos="E",
                 coordinates="axes", color="black")
    draw_blade(ax, (blade_width / h_b) if blade_width else BLADE_WIDTH_OVER_HB)
    ax.axhline(0.0, color="0.5", lw=1.0)
    if h is not None and math.isfinite(h):
        ax.axhline(h / h_b, color="0.6", ls="--", lw=1.0, label="bed depth h")
    ax.set_aspect("equal")
    ax.set_xlabel("$(z - z_{blade}) / h_b$ [-] (blade moves to +z)")
    ax.set_ylabel("height above the wall top $y / h_b$ [-]")
    ax.set_title("blade-frame mean velocity field (lab-frame velocities)", fontsize=10)
    return fig


def velocity_field_from_run(run_dir, z_half_width_over_h: Optional[float] = 2.0):
    """:func:`velocity_field_figure` of ``flow/velocity_field.npz``, drawn
    within ``z_half_width_over_h`` depths of the blade (None: everything)."""
    info = run_info(run_dir)
    d = read_input(F.read_velocity_field, info.path, "flow/velocity_field.npz", ("z_rel", "y", "v_z", "v_y"))
    h_b = scalar(d, "h_b", info.h_b)
    v_b = scalar(d, "v_b", info.v_b)
    h = scalar(d, "h", info.h) if ("h" in d or info.h is not None) else None
    z_range = None
    if z_half_width_over_h is not None and h is not None:
        z_range = (-z_half_width_over_h * h, z_half_width_over_h * h)
    fig = velocity_field_figure(d["z_rel"], d["y"], d["v_z"], d["v_y"], h_b, v_b, v_x=d.get("v_x"), h=h,
                                z_range=z_range, blade_width=info.blade_diameter)
    passes = d.get("passes")
    if passes is not None and np.size(passes):
        windows = int(d["windows"]) if "windows" in d else None
        ax = fig.axes[0]
        ax.set_title(f"{ax.get_title()}\npasses {', '.join(str(int(p)) for p in np.ravel(passes))}"
                     + (f", {windows} windows averaged" if windows else ""), fontsize=9)
    return fig


def mean_speed_figure(passes: Sequence[int], mean_speed_over_vb: Sequence[float],
                      window: Optional[tuple] = None, h_b: Optional[float] = None, h: Optional[float] = None):
    """``|v| / v_b`` averaged through the depth near the blade, per pass;
    ``window``: the streamwise window (lo, hi) of ``z_rel`` [m], named in the
    title in units of ``h`` [m], with ``h_b / h`` (the study finds the mean
    speed linear in it, so runs are compared at their ``h_b / h``)."""
    passes = np.asarray(passes, dtype=float)
    speed = np.asarray(mean_speed_over_vb, dtype=float)
    fig = new_figure()
    ax = fig.add_subplot()
    ax.plot(passes, speed, "o-", color="C0", gid="mean_speed")
    ax.set_xlabel("pass N [-]")
    integer_ticks(ax.xaxis)
    ax.set_ylabel("mean speed $|v| / v_b$ [-]")
    title = "mean particle speed near the blade, through the depth"
    details = []
    if window is not None and h:
        details.append(f"window $z_{{rel}}$ in [{window[0] / h:.2f}, {window[1] / h:.2f}] h")
    if h_b and h:
        details.append(f"$h_b / h$ = {h_b / h:.3g}")
    ax.set_title(title + ("\n" + ", ".join(details) if details else ""), fontsize=10)
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    return fig


def mean_speed_from_run(run_dir):
    """:func:`mean_speed_figure` of ``flow/mean_speed.csv``."""
    info = run_info(run_dir)
    c = read_input(F.read_mean_speed, info.path, "flow/mean_speed.csv", ("pass", "mean_speed_over_vb"))
    if c["pass"].size == 0:
        raise FigureSkipped("flow/mean_speed.csv holds no passes yet")
    window = None
    if "z_rel_min" in c and "z_rel_max" in c and np.isfinite(c["z_rel_min"][-1]):
        window = (float(c["z_rel_min"][-1]), float(c["z_rel_max"][-1]))
    return mean_speed_figure(c["pass"], c["mean_speed_over_vb"], window, h_b=info.h_b, h=info.h)


def bump_figure(passes: Sequence[int], z_rel: Sequence[float], height: np.ndarray, level: Sequence[float],
                h_b: float, bump_height: Optional[Sequence[float]] = None):
    """The free surface in the blade frame, one line per pass coloured by
    ``N``: ``(height - level) / h_b`` against ``z_rel / h_b`` (``height`` is
    ``(n, n_z)`` above the wall top, ``level (n,)`` the undisturbed level)
    with the blade's position marked; beside it, when given, the bump height
    over ``h_b`` per pass."""
    passes = np.asarray(passes, dtype=int)
    z_rel = np.asarray(z_rel, dtype=float)
    height = np.atleast_2d(np.asarray(height, dtype=float))
    level = np.asarray(level, dtype=float)
    if height.shape != (passes.size, z_rel.size) or level.shape != (passes.size,):
        raise ValueError(f"height must be (n, n_z) = ({passes.size}, {z_rel.size}) and level (n,), "
                         f"got {height.shape} and {level.shape}")
    if not h_b > 0:
        raise ValueError(f"h_b must be positive, got {h_b!r}")
    fig = new_figure(10.0 if bump_height is not None else 7.0, 4.2)
    ax = fig.add_subplot(1, 2, 1) if bump_height is not None else fig.add_subplot()
    colours, norm, cmap = pass_colours(passes)
    order = np.argsort(z_rel)
    for colour, n, row, lev in zip(colours, passes, height, level):
        ax.plot(z_rel[order] / h_b, (row[order] - lev) / h_b, "-", lw=1.0, color=colour, gid=f"bump_pass{n}")
    ax.axvline(0.0, color="0.3", ls=":", lw=1.0, label="blade")
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel("$(z - z_{blade}) / h_b$ [-] (blade moves to +z)")
    ax.set_ylabel("surface above the undisturbed level / $h_b$ [-]")
    ax.set_title("free surface in the blade frame", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    pass_colourbar(fig, ax, norm, cmap)
    if bump_height is not None:
        right = fig.add_subplot(1, 2, 2)
        right.plot(passes, np.asarray(bump_height, dtype=float) / h_b, "o-", color="C3", gid="bump_height")
        right.axhline(0.0, color="0.6", lw=0.8)
        right.set_xlabel("pass N [-]")
        integer_ticks(right.xaxis)
        right.set_ylabel("bump height / $h_b$ [-]")
        right.set_title("bump height above the undisturbed level", fontsize=10)
        right.grid(alpha=0.3)
    return fig


def bump_from_run(run_dir):
    """:func:`bump_figure` of ``flow/bump.npz`` (and ``flow/bump.csv`` when present)."""
    info = run_info(run_dir)
    d = read_input(F.read_bump, info.path, "flow/bump.npz", ("passes", "z_rel", "height", "level"))
    if np.size(d["passes"]) == 0:
        raise FigureSkipped("flow/bump.npz holds no passes yet")
    h_b = scalar(d, "h_b", info.h_b)
    bump_height = d.get("bump_height")              # from flow/bump.csv, when it has a row per pass
    if bump_height is not None and np.shape(bump_height) != np.shape(d["passes"]):
        bump_height = None
    return bump_figure(d["passes"], d["z_rel"], d["height"], d["level"], h_b, bump_height)
