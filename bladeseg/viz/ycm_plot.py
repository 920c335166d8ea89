"""``ycm.png``: Y_CM(N) of a run with its exponential fit (matplotlib, Agg)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence, Union

import numpy as np

__all__ = ["plot_ycm"]


def plot_ycm(rows: Sequence[dict], fit: dict, path: Union[str, Path]) -> Path:
    """Y_CM(N) of ``rows`` (metrics records) with the fitted exponential
    (``fit`` as in fit.json) as a PNG at ``path``; the title says whether the
    exponential model describes the series."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from bladeseg.analysis import exponential_model
    N = np.array([r["pass"] for r in rows], dtype=float)
    Y = np.array([r["segregation_index"] for r in rows], dtype=float)
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    ax.plot(N, Y, "o", color="C0", label="measured $Y_{CM}$")
    if fit.get("fitted") and fit.get("tau") is not None and fit.get("y_max") is not None:
        n = np.linspace(0, max(N.max(), 1.0), 300)
        ax.plot(n, exponential_model(n, fit["y0"], fit["y_max"], fit["tau"]), "-", color="C1",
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
