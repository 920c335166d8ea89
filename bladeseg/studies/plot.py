"""The accuracy study's plot: error against wall time per pass, one panel per statistic."""
from __future__ import annotations

import math
from pathlib import Path

from bladeseg.studies.comparison import ANALYTIC, STATISTICS, WITHIN_NOISE_FACTOR

__all__ = ["plot_accuracy"]


def plot_accuracy(result, path) -> Path:
    """Error against wall time per pass, log axes: one panel per statistic
    (noise floor dashed, reference seeds in black) and one of the analytic
    errors; one marker per variant, coloured by knob. ``result``: a
    :class:`~bladeseg.studies.report.StudyResult`."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter
    rows, ref = result.rows, result.reference
    knobs = list(result.settings["knobs"])
    colour = {k: f"C{i}" for i, k in enumerate(knobs)}
    panels = list(STATISTICS) + [("analytic", "analytic impacts, worse of bed-bed and bed-wall:\n"
                                             "restitution (o), contact duration (x)")]
    ncol = 4
    nrow = math.ceil(len(panels) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.6 * nrow), dpi=110, squeeze=False)
    errs = [r.get(f"{n}_error" if n != "profile_rms" else n) for r in rows for n, _ in STATISTICS]
    errs += [r[a] for r in rows for a in ANALYTIC]
    positive = [e for e in errs if e is not None and math.isfinite(e) and e > 0]
    tiny = min(positive) / 10 if positive else 1e-12

    def y(v):
        return max(v, tiny) if v is not None and math.isfinite(v) else math.nan

    for ax, (name, title) in zip(axes.flat, panels):
        for r in rows:
            x = r["wall_per_pass"]
            if name == "analytic":
                c = "k" if r["role"] == "reference" else colour[r["knob"]]
                e = max(r["impact_restitution_error"], r["wall_impact_restitution_error"])
                d = max(r["impact_duration_error"], r["wall_impact_duration_error"])
                ax.plot([x], [y(e)], "o", color=c, ms=6, mfc="none")
                ax.plot([x], [y(d)], "x", color=c, ms=6)
                continue
            v = r[name] if name == "profile_rms" else r[f"{name}_error"]
            if r["role"] == "reference":
                ax.plot([x], [y(v)], "s", color="k", ms=5)
            else:
                ax.plot([x], [y(v)], "o", color=colour[r["knob"]], ms=7)
                ax.annotate(f"{r['value']}", (x, y(v)), textcoords="offset points", xytext=(4, 3), fontsize=7)
        if name != "analytic":
            floor = ref[name]["floor"]
            if math.isfinite(floor) and floor > 0:
                ax.axhline(floor, ls="--", color="0.4", lw=1)
                ax.axhline(WITHIN_NOISE_FACTOR * floor, ls=":", color="0.6", lw=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("wall time per pass [s]", fontsize=8)
        ax.set_ylabel("|difference|" if name != "analytic" else "relative error", fontsize=8)
        ax.grid(alpha=0.3, which="both")
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    handles = [plt.Line2D([], [], marker="s", color="k", ls="", label="reference seeds")]
    handles += [plt.Line2D([], [], marker="o", color=colour[k], ls="", label=k) for k in knobs]
    handles += [plt.Line2D([], [], ls="--", color="0.4", label="noise floor (seed spread)"),
                plt.Line2D([], [], ls=":", color="0.6", label=f"{WITHIN_NOISE_FACTOR:g}x noise floor")]
    fig.legend(handles=handles, loc="lower right", fontsize=8, frameon=False)
    fig.suptitle(f"accuracy vs cost: base {result.settings['base']}, {result.settings['passes']} passes "
                 f"(values at the floor of the axis are exact zeros)", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path
