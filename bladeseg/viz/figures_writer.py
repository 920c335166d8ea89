"""The run's figures writer: ``figures/`` (:mod:`bladeseg.viz.figures`) once,
when :meth:`Run.run` ends, so every run directory ends with its figures.

Its trigger is :class:`~bladeseg.sim.triggers.Never`: it writes nothing while
the run advances. When attached (a new run, an overwritten one or a resume)
it removes the figures already in ``figures/``, which describe an earlier
state of the directory; an interrupted run (Ctrl-C) draws none (``bladeseg
figures RUN_DIR`` draws them at any time).
"""
from __future__ import annotations

import time
from pathlib import Path

from bladeseg.sim.triggers import Never
from bladeseg.sim.writer import Writer
from bladeseg.viz.figures_base import DEFAULT_FORMATS, FIGURES_DIR

__all__ = ["FiguresWriter"]


class FiguresWriter(Writer):
    """Writes ``RUN_DIR/figures/<name>.<format>`` for every figure whose input
    the run has, when the run ends; logs what it wrote and what it skipped."""

    name = "figures"

    def __init__(self, formats=DEFAULT_FORMATS):
        super().__init__(Never())
        from bladeseg.viz.figures import parse_formats
        self.formats = parse_formats(formats)

    def attach(self, run) -> None:
        # figures of an earlier run in this directory (an overwritten run, or the part a
        # resume continues) would not describe this one: drawn again when it ends
        from bladeseg.viz.figures import figure_stems
        stale = figure_stems(Path(run.out_dir) / FIGURES_DIR)
        for path in stale:
            path.unlink()
        if stale:
            run.log(f"figures: removed {len(stale)} files of the run before; drawn again when this one ends")

    def write(self, run, moment, record) -> None:
        """Nothing: the figures are drawn in :meth:`finish`."""

    def finish(self, run, interrupted: bool) -> None:
        if interrupted:
            run.log(f"figures: not drawn (interrupted); draw them with 'bladeseg figures {run.out_dir}'")
            return
        from bladeseg.viz.figures import write_run_figures
        t0 = time.perf_counter()
        try:
            report = write_run_figures(run.out_dir, self.formats)
        except Exception as err:  # a figure must not lose a finished run
            run.log(f"figures: not drawn: {type(err).__name__}: {err}")
            return
        names = ", ".join(report.figures) or "none"
        run.log(f"figures: {names} in {Path(run.out_dir) / FIGURES_DIR} "
                f"({len(report.paths)} files, {time.perf_counter() - t0:.1f} s)")
        for name, why in report.skipped.items():
            run.log(f"figures: skipped {name}: {why}")

    def __repr__(self):
        return f"FiguresWriter(formats={self.formats})"
