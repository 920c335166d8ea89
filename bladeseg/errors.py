"""The errors bladeseg raises, in one place, so callers (the command line,
sweeps, notebooks) can tell a bad request from a failed simulation without
matching class names.

* :class:`ConfigError`: a scene or parameter that cannot be used (the message
  starts with the dotted key to change).
* :class:`RunError`: a run directory or request that cannot be used.
* :class:`UsageError`: a command-line mistake.
* :class:`SimulationError`: the simulation itself failed (a particle left the
  box, a NaN, a capacity exceeded); the run directory keeps its last checkpoint.
"""
from __future__ import annotations

__all__ = ["BladesegError", "ConfigError", "RunError", "UsageError", "SimulationError",
           "InvalidStateError", "CapacityError", "RunInterrupted", "DamagedFileError",
           "damaged_file"]


class BladesegError(Exception):
    """Base of every error bladeseg raises on purpose."""


class ConfigError(BladesegError, ValueError):
    """A scene or parameter value that cannot be used."""


class RunError(BladesegError, ValueError):
    """A run directory or request that cannot be used (message says why and what to do)."""


class DamagedFileError(RunError):
    """A file the project reads is unreadable or damaged (the message names it and what to do)."""


def damaged_file(path, problem: str, remedy: str) -> DamagedFileError:
    """The :class:`DamagedFileError` of ``path``, in the one wording every
    reader uses: ``<path> is damaged: <problem>; <remedy>``."""
    return DamagedFileError(f"{path} is damaged: {problem}; {remedy}")


class UsageError(BladesegError):
    """A command-line mistake (exit status 2)."""


class SimulationError(BladesegError, RuntimeError):
    """The simulation failed; the message names the step, the particle and its state."""


class InvalidStateError(SimulationError):
    """A particle left the domain in y, or a NaN appeared."""


class CapacityError(SimulationError):
    """An explicit capacity (neighbour rows) would be exceeded."""


class RunInterrupted(KeyboardInterrupt):
    """Raised by :meth:`bladeseg.sim.run.Run.run` after Ctrl-C (or SIGTERM, SIGHUP: ``signum``),
    once the checkpoint is written."""

    def __init__(self, message: str, checkpointed: bool = True, signum: int = 2):
        super().__init__(message)
        self.checkpointed = checkpointed
        self.signum = int(signum)  # the command line exits with 128 + signum (2: SIGINT)
