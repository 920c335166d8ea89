"""``bladeseg fit RUN_DIR``: refit Y_CM(N), rewrite fit.json and ycm.png."""
from __future__ import annotations

from pathlib import Path

from bladeseg.cli.common import UsageError

__all__ = ["register", "run"]


def register(subparsers):
    p = subparsers.add_parser("fit", help="refit Y_CM(N) of a run, write fit.json and ycm.png")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run directory (holds metrics.csv)")
    p.set_defaults(handler=run)


def run(args) -> int:
    from bladeseg.io.metrics import read_metrics
    from bladeseg.io.fitfile import refit
    from bladeseg.viz.ycm_plot import plot_ycm
    run_dir = Path(args.run_dir)
    if not (run_dir / "metrics.csv").exists():
        raise UsageError(f"{run_dir} has no metrics.csv (not a bladeseg run directory?)")
    from bladeseg.io.lock import holding
    plot = run_dir / "ycm.png"
    with holding(run_dir):  # a run writing fit.json meanwhile would race this one
        fit = refit(run_dir)
        plot_ycm(read_metrics(run_dir), fit, plot)
    print(fit.get("verdict", "n/a"))
    print(f"wrote {run_dir / 'fit.json'} and {plot}")
    return 0
