"""``ycm.png``: Y_CM(N) of a run with its exponential fit (the figure of
:func:`bladeseg.viz.figures_bed.ycm_figure`)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence, Union

__all__ = ["plot_ycm"]


def plot_ycm(rows: Sequence[dict], fit: dict, path: Union[str, Path]) -> Path:
    """Y_CM(N) of ``rows`` (metrics records) with the fitted exponential
    (``fit`` as in fit.json) as a PNG at ``path``; the title says whether the
    exponential model describes the series."""
    from bladeseg.viz.figures_bed import WHOLE_BED_COLUMN, ycm_figure
    N = [r["pass"] for r in rows]
    Y = [r["segregation_index"] for r in rows]
    whole = [r[WHOLE_BED_COLUMN] for r in rows] if rows and WHOLE_BED_COLUMN in rows[0] else None
    from bladeseg.io.atomic import atomic_write
    path = Path(path)
    figure = ycm_figure(N, Y, fit, whole)
    return atomic_write(path, lambda f: figure.savefig(f, format="png", dpi=120))
