"""What every figure of :mod:`bladeseg.viz.figures` shares: the figure object,
saving (atomic, PNG/SVG/PDF), the run directory and its scene, the inputs a
figure reads (a missing one skips the figure with a one-line reason), and the
pass colours.

Figures are :class:`matplotlib.figure.Figure` objects made without pyplot: no
display and no global figure registry are involved (nothing to close), they
show inline in Jupyter, and ``fig.savefig`` picks the Agg (PNG) or SVG canvas.
"""
from __future__ import annotations

import functools
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional, Sequence, Union

import numpy as np

from bladeseg.errors import RunError
from bladeseg.io.atomic import atomic_write
from bladeseg.io.flow import FLOW_DIR

__all__ = ["FIGURES_DIR", "FORMATS", "DEFAULT_FORMATS", "FLOW_DIR", "FigureSkipped", "RunInfo", "new_figure",
           "save_figure", "run_info", "require_file", "read_input", "pass_colours", "pass_colourbar", "integer_ticks",
           "choose_passes", "scalar"]

FIGURES_DIR = "figures"
FORMATS = ("png", "svg", "pdf")
DEFAULT_FORMATS = ("png", "svg")
PNG_DPI = 120
PASS_CMAP = "viridis"


class FigureSkipped(Exception):
    """A figure whose input is missing or unusable; ``str()`` is the one-line reason."""


@functools.lru_cache(maxsize=None)
def _notebook_figure_class():
    """A :class:`matplotlib.figure.Figure` that shows itself as a PNG in Jupyter
    (``_repr_png_``) even where pyplot, and with it the inline backend, was never
    imported. Made on first use, so importing this module imports no matplotlib."""
    from matplotlib.figure import Figure

    class RunFigure(Figure):
        def _repr_png_(self):
            buffer = io.BytesIO()
            self.savefig(buffer, format="png", dpi=PNG_DPI)
            return buffer.getvalue()

    return RunFigure


def new_figure(width: float = 6.4, height: float = 4.2):
    """A pyplot-free figure with constrained layout (``width``, ``height`` in inches)."""
    return _notebook_figure_class()(figsize=(width, height), layout="constrained")


def save_figure(fig, directory: Union[str, Path], stem: str, formats: Sequence[str] = DEFAULT_FORMATS) -> list:
    """Write ``fig`` as ``directory/stem.<format>`` for each format (atomically:
    a reader never sees half a file); returns the paths."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in formats:
        if fmt not in FORMATS:
            raise ValueError(f"figure format {fmt!r} is not one of {', '.join(FORMATS)}")
        path = directory / f"{stem}.{fmt}"
        atomic_write(path, lambda f, fmt=fmt: fig.savefig(f, format=fmt, dpi=PNG_DPI))
        paths.append(path)
    return paths


@dataclass(frozen=True)
class RunInfo:
    """A run directory and what the figures need of its scene (None where
    the directory has no readable scene.toml): the target depth ``h``, the
    blade height ``h_b``, its speed ``v_b``, its sphere diameter, ``L_z`` [m, m/s]."""
    path: Path
    name: str
    h: Optional[float] = None
    h_b: Optional[float] = None
    v_b: Optional[float] = None
    blade_diameter: Optional[float] = None
    L_z: Optional[float] = None

    @property
    def flow_dir(self) -> Path:
        return self.path / FLOW_DIR


def run_info(run_dir: Union[str, Path]) -> RunInfo:
    """The run in ``run_dir``; :class:`~bladeseg.errors.RunError` (one line)
    when it is not a directory or holds neither scene.toml nor metrics.csv."""
    path = Path(run_dir)
    if not path.is_dir():
        raise RunError(f"{path} is not a directory (give a bladeseg run directory)")
    toml = path / "scene.toml"
    if not toml.exists() and not (path / "metrics.csv").exists():
        raise RunError(f"{path} is not a bladeseg run directory (no scene.toml or metrics.csv)")
    name = path.resolve().name
    if not toml.exists():
        return RunInfo(path, name)
    from bladeseg.config import Scene
    try:
        scene = Scene.from_toml(toml, validate=False)
    except Exception:  # an unreadable scene only costs the figures that need its scales
        return RunInfo(path, name)
    return RunInfo(path, scene.name or name, h=scene.h, h_b=scene.h_b, v_b=scene.blade.speed,
                   blade_diameter=scene.blade.diameter, L_z=scene.L_z)


def require_file(run_dir, name: str) -> Path:
    """``run_dir/name``, or :class:`FigureSkipped` naming it when it does not exist."""
    path = Path(run_dir) / name
    if not path.exists():
        raise FigureSkipped(f"no {name}")
    return path


def read_input(read: Callable, run_dir, what: str, keys: Sequence[str] = ()):
    """``read(run_dir)`` (a reader of :mod:`bladeseg.io`), or :class:`FigureSkipped`
    when it finds nothing (None), cannot read the file (RunError) or the
    result lacks one of ``keys``; ``what`` names the file in the reason."""
    try:
        data = read(run_dir)
    except RunError as err:
        raise FigureSkipped(f"{what} is unreadable ({err})") from None
    if data is None:
        raise FigureSkipped(f"no {what}")
    missing = [k for k in keys if k not in data]
    if missing:
        raise FigureSkipped(f"{what} lacks {', '.join(missing)}")
    return data


def scalar(data: dict, key: str, fallback: Optional[float] = None) -> float:
    """``data[key]`` as a float (``fallback`` when absent or not finite);
    :class:`FigureSkipped` when neither is usable."""
    value = float(data[key]) if key in data else math.nan
    if not math.isfinite(value):
        if fallback is None or not math.isfinite(fallback):
            raise FigureSkipped(f"no usable {key}")
        value = float(fallback)
    return value


def pass_colours(passes: Sequence[float]):
    """(colours, norm, cmap) for a colour per pass number on :data:`PASS_CMAP`."""
    from matplotlib import colormaps
    from matplotlib.colors import Normalize
    passes = np.asarray(passes, dtype=float)
    lo = float(passes.min()) if passes.size else 0.0
    hi = float(passes.max()) if passes.size else 1.0
    norm = Normalize(vmin=lo, vmax=hi if hi > lo else lo + 1.0)
    cmap = colormaps[PASS_CMAP]
    return [cmap(norm(p)) for p in passes], norm, cmap


def choose_passes(passes: Sequence[int], count: int = 6) -> np.ndarray:
    """Indices of at most ``count`` records spread evenly from the first to the last."""
    n = len(passes)
    if n <= count:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, count)).astype(int))


def pass_colourbar(fig, ax, norm, cmap, label: str = "pass N [-]"):
    """A colour bar of the pass numbers beside ``ax``."""
    from matplotlib.cm import ScalarMappable
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax)
    bar.set_label(label)
    integer_ticks(bar.ax.yaxis)
    return bar


def integer_ticks(axis):
    """Whole-number ticks on a pass-number ``axis`` (``ax.xaxis``, a colour bar's ``ax.yaxis``)."""
    from matplotlib.ticker import MaxNLocator
    axis.set_major_locator(MaxNLocator(integer=True))
