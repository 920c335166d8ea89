"""Writers: operations that each own one output of a run, fired by a trigger
(after HOOMD-blue's ``hoomd.operation.Writer``).

The run loop (:class:`bladeseg.sim.run.Run`) advances the engine and, at every
:class:`~bladeseg.sim.triggers.Moment`, calls :meth:`Writer.write` of each
attached writer whose trigger fires, in the order they were attached. It knows
no file format. A writer:

* owns one output (a file, a folder of files, a plot, an in-memory series);
* keeps whatever it must remember across a checkpoint in :meth:`state`
  (its trigger's schedule is saved beside it by the run);
* undoes in :meth:`rollback` what it wrote after the checkpoint a resume
  continues from, so no record is lost or repeated;
* may finish its output in :meth:`finish` when :meth:`Run.run` ends.

A new recorder plugs in the same way from Python::

    class KineticEnergyLog(Writer):
        name = "ke_log"
        def write(self, run, moment, record):
            print(moment.pass_number, record.row["kinetic_energy"])

    run.add_writer(KineticEnergyLog(EveryPasses(1)))
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from bladeseg.sim.triggers import Moment, Trigger

__all__ = ["Writer", "PassRecord", "CheckpointView"]


@dataclass
class PassRecord:
    """What a pass-end measurement produced, shared by every writer fired at it:
    ``particles`` (:class:`~bladeseg.particles.ParticleArrays`, build order),
    ``row`` (the metrics row, :data:`bladeseg.io.metrics.METRICS`), ``profile``
    (this record's profiles, :mod:`bladeseg.io.profiles`)."""
    pass_number: int
    particles: object
    row: dict
    profile: dict


@dataclass(frozen=True)
class CheckpointView:
    """What a writer's :meth:`Writer.rollback` needs to know of the checkpoint
    a resume continues from: the passes recorded, the engine step, the number
    of records, and this writer's saved :meth:`Writer.state`."""
    passes_done: int
    step: int
    n_records: int
    state: dict


class Writer:
    """Base class of run outputs; see the module docstring."""

    name: str = "writer"
    """Unique key of this writer in checkpoints and logs."""

    def __init__(self, trigger: Trigger):
        if not isinstance(trigger, Trigger):
            raise TypeError(f"{type(self).__name__} needs a bladeseg.sim.triggers.Trigger, got {trigger!r}")
        self.trigger = trigger

    def attach(self, run) -> None:
        """Called once when the writer is added to a run."""

    def write(self, run, moment: Moment, record: Optional[PassRecord]) -> None:  # pragma: no cover
        """Write this writer's output for ``moment`` (``record`` is set at pass ends)."""
        raise NotImplementedError

    def state(self) -> dict:
        """JSON-safe state to keep in checkpoints."""
        return {}

    def load_state(self, state: dict) -> None:
        """Restore :meth:`state` after a resume."""

    def rollback(self, run_dir: Path, checkpoint: CheckpointView) -> list:
        """Remove what was written after ``checkpoint``; returns notes for the log."""
        return []

    def finish(self, run, interrupted: bool) -> None:
        """Called when :meth:`Run.run` ends (``interrupted``: by Ctrl-C)."""

    def close(self) -> None:
        """Free resources (renderers, windows)."""

    def __repr__(self):
        return f"{type(self).__name__}({self.trigger!r})"
