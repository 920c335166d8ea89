"""How a run ends early: a signal, or a write that fails.

SIGINT (Ctrl-C), SIGTERM (``kill``, a batch scheduler's time limit) and
SIGHUP (a closed terminal) are handled alike.

While :class:`StopSignals` is installed, the first of them only sets
:attr:`StopSignals.signum`; the run loop sees it between chunks, checkpoints
and raises :class:`~bladeseg.errors.RunInterrupted` (the command line exits
with 128 + the signal number: 130, 143, 129). A second one raises
KeyboardInterrupt at once (abort, the last checkpoint kept). With
``immediate=True`` (settling, where nothing is checkpointed yet) the first
one raises KeyboardInterrupt at once. Handlers are installed only in the main
thread (Python allows no other) and the previous ones are restored on exit.

A write that fails while a run advances (a full disk, a lost mount) ends it
with one line, :func:`write_failed`: the checkpoint before is intact (every
replaced file is written atomically) and the run continues from it with
``bladeseg resume`` once there is space.
"""
from __future__ import annotations

import errno
import signal
import threading
from typing import Optional

from bladeseg.errors import RunError

__all__ = ["STOP_SIGNALS", "StopSignals", "signal_name", "write_failed", "DISK_FULL"]

DISK_FULL = frozenset(getattr(errno, name) for name in ("ENOSPC", "EDQUOT") if hasattr(errno, name))

STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class StopSignals:
    """Context manager: handle :data:`STOP_SIGNALS` (see the module docstring)."""

    def __init__(self, immediate: bool = False):
        self.immediate = immediate
        self.signum: Optional[int] = None
        self.previous = {}

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def _handle(self, signum, frame):
        first = self.signum is None
        if first:
            self.signum = signum
        if self.immediate or not first:
            raise KeyboardInterrupt(signal_name(signum))

    def __enter__(self) -> "StopSignals":
        self.signum = None
        if threading.current_thread() is threading.main_thread():
            for s in STOP_SIGNALS:
                self.previous[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self.previous.items():
            signal.signal(s, handler)
        self.previous = {}


def write_failed(err: OSError, what: str, run) -> RunError:
    """The one line of a write that failed during a run (a full disk, a lost mount)."""
    name = err.filename or f"the output of the {what!r} writer"
    full = err.errno in DISK_FULL
    reason = "the disk is full" if full else (err.strerror or str(err))
    return RunError(f"could not write {name} at step {run.engine.step_count} ({reason}); the last checkpoint "
                    f"(pass {run.checkpoint_pass}) is kept and no temporary file is left: "
                    f"{'free space' if full else 'make the run directory writable'}, then "
                    f"'bladeseg resume {run.out_dir}'")
