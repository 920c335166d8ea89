"""The run directory's writer lock: one process writes a run directory at a time.

Whoever writes into a run directory (``bladeseg run`` and ``resume`` through
:meth:`bladeseg.sim.run.Run.create` / :meth:`~bladeseg.sim.run.Run.resume`,
``render``, ``movie``, ``figures``, ``fit``, ``regions --json``) holds an
exclusive ``fcntl.flock`` on ``RUN_DIR/.lock``. The file holds a small JSON
of the holder (pid, host, command, start time) so that a second writer is
refused with one line naming it::

    outputs/demo is being written by pid 4242 (bladeseg resume, started 2026-12-17 03:14:08 on node7);
    wait for it or stop it

The kernel releases a flock when its process dies (SIGKILL included), so the
lock file a dead process leaves behind blocks nobody; the file itself stays
(removing it could let two processes hold locks on two different files). A
lock is released by :meth:`RunLock.release`, when the object is collected,
or when the process exits.

A second :class:`RunLock` on the same directory is refused even in the same
process (flock locks belong to the open file, not the process): two runs of
one directory in one process would repeat records as two processes would.
The commands that only add outputs (:func:`holding`: render, movie, figures,
fit, regions) do not lock a process out of a directory it holds itself (a
notebook that keeps its run open and draws its figures).
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
import sys
import time
import warnings
import weakref
from datetime import datetime
from pathlib import Path
from typing import Iterator, Optional, Union

from bladeseg.errors import RunError

__all__ = ["LOCK_FILE", "RunLock", "holding", "holding_for", "lock_run_dir", "set_command", "current_command",
           "held_here"]

ALLOW_UNLOCKED_ENV = "BLADESEG_ALLOW_UNLOCKED"
"""Set to 1 to run without a lock where the file system has no flock (the user ensures one writer)."""

LOCK_FILE = ".lock"
_command: Optional[str] = None
_held: "weakref.WeakValueDictionary[str, RunLock]" = weakref.WeakValueDictionary()
"""Run directory (resolved) -> the lock this process holds on it."""


def _key(run_dir: Union[str, Path]) -> str:
    return str(Path(run_dir).resolve())


def held_here(run_dir: Union[str, Path]) -> bool:
    """Whether this process holds the lock of ``run_dir``."""
    lock = _held.get(_key(run_dir))
    return lock is not None and lock.held


def set_command(command: Optional[str]) -> None:
    """Name this process's command in the locks it takes (the command line sets
    ``bladeseg <subcommand>``)."""
    global _command
    _command = command


def current_command() -> str:
    """What a lock's holder is: :func:`set_command`'s name, else the Python program."""
    if _command:
        return _command
    program = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "python"
    return f"python {program}" if program not in ("", "-c") else "python"


def _describe(holder: dict) -> str:
    pid = holder.get("pid", "?")
    command = holder.get("command") or "another bladeseg process"
    started = holder.get("started")
    where = holder.get("host")
    detail = command
    if started:
        detail += f", started {started}"
    if where and where != socket.gethostname():
        detail += f" on {where}"
    return f"pid {pid} ({detail})"


class RunLock:
    """An exclusive lock on ``run_dir``. :meth:`acquire` raises
    :class:`RunError` naming the holder when another writer has it. A missing
    ``run_dir`` is made with ``create`` (a new run); else nothing is locked
    (there is nothing to protect, and the command reports the missing directory)."""

    def __init__(self, run_dir: Union[str, Path], command: Optional[str] = None, create: bool = False):
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_FILE
        self.command = command
        self.create = create
        self.fd: Optional[int] = None
        self.pid: Optional[int] = None

    @property
    def held(self) -> bool:
        return self.fd is not None

    def holder(self) -> dict:
        """The JSON the lock file holds (empty when unreadable or released)."""
        try:
            text = self.path.read_text(encoding="utf-8")
            return json.loads(text) if text.strip() else {}
        except (OSError, ValueError):
            return {}

    def acquire(self) -> "RunLock":
        if self.fd is not None or not (self.create or self.run_dir.is_dir()):
            return self
        try:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            fd = os.open(str(self.path), os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:
            raise RunError(f"cannot write the run directory {self.run_dir} ({err.strerror}); choose "
                           f"another --out, or make it writable") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            os.close(fd)
            if err.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise RunError(f"{self.run_dir} is being written by {_describe(self._holder_soon())}; "
                               f"wait for it or stop it") from None
            # a file system without flock (some network mounts): refuse unless told the user
            # makes sure of one writer (under a sweep, a warning would end in a log nobody reads)
            if os.environ.get(ALLOW_UNLOCKED_ENV) != "1":
                raise RunError(f"cannot lock the run directory {self.run_dir} ({err.strerror}): its file "
                               f"system does not support flock; use a local or flock-capable file system, "
                               f"or set {ALLOW_UNLOCKED_ENV}=1 if you make sure one process writes it") from None
            warnings.warn(f"{self.path}: cannot lock the run directory ({err.strerror}); {ALLOW_UNLOCKED_ENV}=1: "
                          f"make sure no other bladeseg process writes it", RuntimeWarning, stacklevel=2)
            return self
        self.fd, self.pid = fd, os.getpid()
        _held[_key(self.run_dir)] = self
        holder = {"pid": os.getpid(), "host": socket.gethostname(), "command": self.command or current_command(),
                  "started": datetime.now().isoformat(sep=" ", timespec="seconds")}
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, (json.dumps(holder) + "\n").encode("utf-8"), 0)
        except OSError:
            pass  # the lock holds without its description (a full disk): the refusal says less
        return self

    def _holder_soon(self) -> dict:
        # the holder writes its description just after taking the lock: give it a moment
        for _ in range(20):
            holder = self.holder()
            if holder:
                return holder
            time.sleep(0.01)
        return {}

    def release(self) -> None:
        fd, self.fd = self.fd, None
        if fd is None:
            return
        if self.pid != os.getpid():
            os.close(fd)  # a forked child's copy: the lock stays its parent's (the open file is shared)
            return
        if _held.get(_key(self.run_dir)) is self:
            del _held[_key(self.run_dir)]
        try:
            os.ftruncate(fd, 0)
        except OSError:
            pass
        try:
            fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()

    def __del__(self):
        try:
            self.release()
        except Exception:
            pass

    def __repr__(self):
        return f"RunLock({str(self.run_dir)!r}, {'held' if self.held else 'free'})"


def lock_run_dir(run_dir: Union[str, Path], command: Optional[str] = None, create: bool = False) -> RunLock:
    """Take the lock on ``run_dir`` now (see :class:`RunLock`); release it with ``.release()``."""
    return RunLock(run_dir, command, create).acquire()


@contextlib.contextmanager
def holding(*run_dirs: Union[str, Path], command: Optional[str] = None) -> Iterator[list]:
    """``with holding(dir_a, dir_b): ...``: the locks of every directory (all
    or none), released at the end; a directory this process holds already
    (:func:`held_here`) is written under that lock."""
    locks = []
    try:
        seen = set()
        for d in run_dirs:
            if _key(d) not in seen and not held_here(d):
                seen.add(_key(d))
                locks.append(lock_run_dir(d, command))
        yield locks
    finally:
        for lock in reversed(locks):
            lock.release()


def holding_for(run_dir: Union[str, Path], output: Optional[Union[str, Path]] = None):
    """:func:`holding` ``run_dir`` when ``output`` (None: the run directory's
    default output) lies inside it; a no-op context otherwise (reading a run
    directory needs no lock: every file in it is replaced atomically)."""
    run_dir = Path(run_dir)
    if output is not None:
        out, root = Path(output).resolve(), run_dir.resolve()
        if out != root and root not in out.parents:
            return contextlib.nullcontext([])
    return holding(run_dir)
