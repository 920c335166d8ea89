"""``bladeseg figures``: draw the figures of one or more runs.

    bladeseg figures RUN_DIR [RUN_DIR ...] [--format png,svg] [--only NAME ...] [--compare-dir DIR]

Writes ``RUN_DIR/figures/<name>.<format>`` for each run, one file per figure
and format (:mod:`bladeseg.viz.figures`, ``docs/figures.md``), and prints
what it wrote and which figures it skipped and why (a run without a
recorder has no such figure). With several runs it also draws their
``Y_CM(N)`` in one figure, ``ycm_comparison.<format>`` in ``--compare-dir``
(default: the runs' common parent directory).
"""
from __future__ import annotations

from pathlib import Path

from bladeseg.cli.common import UsageError, one_line
from bladeseg.errors import RunError

__all__ = ["register", "run"]


def register(subparsers):
    from bladeseg.viz.figures_base import FORMATS
    from bladeseg.viz.figures import FIGURE_NAMES
    description = "draw a run's figures (Y_CM, profiles, flow) into RUN_DIR/figures/ as PNG and SVG"
    p = subparsers.add_parser("figures", help=description, description=description,
                              examples=(("bladeseg figures outputs/demo", "every figure of the demo"),
                                        ("bladeseg figures outputs/demo outputs/mine", "and Y_CM(N) of both")))
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="run directories (several: also one "
                                                                  "comparison of their Y_CM(N))")
    p.add_argument("--format", default="png,svg", help=f"comma-separated formats of {', '.join(FORMATS)} "
                                                        f"(default png,svg)")
    p.add_argument("--only", nargs="+", metavar="NAME", choices=FIGURE_NAMES,
                   help=f"draw only these figures: {', '.join(FIGURE_NAMES)}")
    p.add_argument("--compare-dir", help="where ycm_comparison.* goes with several runs "
                                         "(default: the runs' common parent directory)")
    p.set_defaults(handler=run)


def run(args) -> int:
    from bladeseg.viz.figures import parse_formats, write_comparison, write_run_figures
    from bladeseg.viz.figures_base import run_info
    try:
        formats = parse_formats(args.format)
    except ValueError as err:
        raise UsageError(f"--format: {one_line(err)}") from None
    run_dirs = [Path(d) for d in args.run_dirs]
    for d in run_dirs:                      # every directory is checked before anything is drawn
        try:
            run_info(d)
        except RunError as err:
            raise UsageError(one_line(err)) from None
    from bladeseg.io.lock import holding
    with holding(*run_dirs):  # every lock first: a run being written is refused before anything is drawn
        for d in run_dirs:
            report = write_run_figures(d, formats, args.only)
            print(f"{d}: {len(report.figures)} figures, {len(report.paths)} files")
            for line in report.lines():
                print(f"  {line}")
    if len(run_dirs) > 1:
        if args.compare_dir is not None and not Path(args.compare_dir).is_dir():
            raise UsageError(f"--compare-dir {args.compare_dir} is not a directory")
        paths, skipped = write_comparison(run_dirs, args.compare_dir, formats)
        for p in paths:
            print(f"wrote {p}")
        for d, why in skipped.items():
            print(f"comparison: left out {d}: {why}")
        if not paths:
            print("comparison: skipped (fewer than two runs with metrics)")
    return 0
