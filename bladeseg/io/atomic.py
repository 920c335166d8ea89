"""Atomic file writes: readers see the old file or the new one, never half of one.

Every output bladeseg replaces (checkpoints, profiles, snapshots, fit.json,
scene.toml, figures, frames, movies) goes through :func:`replacing` (or
:func:`atomic_write` on top of it): the content is written to a temporary
file beside the target, flushed and fsynced, renamed over the target, and the
directory is fsynced so the rename itself survives a crash. A write that
fails (a full disk included) removes its temporary file and leaves the old
target as it was.

Temporary names are ``.<name>.<pid>.tmp`` (``.<name>.<pid>.tmp<suffix>`` when
the writer needs the suffix, as ffmpeg does to pick the container): two
processes writing the same target never share one, and
:func:`temporary_target` tells them from files the project did not write.
"""
from __future__ import annotations

import contextlib
import os
import re
from pathlib import Path
from typing import Callable, Iterator, Optional, Union

import numpy as np

__all__ = ["atomic_write", "atomic_text", "atomic_savez", "fsync_dir", "temporary_path", "replacing",
           "temporary_target", "remove_temporaries"]

PathLike = Union[str, Path]

_TEMPORARY = re.compile(r"^\.(?P<target>.+?)(?:\.(?P<pid>\d+))?\.tmp(?P<suffix>\.[A-Za-z0-9]+)?$")


def temporary_path(path: PathLike, keep_suffix: bool = False) -> Path:
    """The temporary file this process writes ``path`` through (hidden, same
    folder); ``keep_suffix``: ending in the target's suffix too."""
    path = Path(path)
    tail = path.suffix if keep_suffix else ""
    return path.with_name(f".{path.name}.{os.getpid()}.tmp{tail}")


def temporary_target(path: PathLike) -> Optional[str]:
    """The name of the file ``path`` is a temporary of (a :func:`temporary_path`,
    or the ``.<name>.tmp`` of earlier versions), None for other names."""
    m = _TEMPORARY.match(Path(path).name)
    if m is None:
        return None
    target = m.group("target")
    if m.group("suffix") and not target.endswith(m.group("suffix")):
        return None
    return target


def remove_temporaries(directory: PathLike, is_target: Callable[[str], bool]) -> list:
    """Remove the temporaries in ``directory`` left by writes of the files
    ``is_target(name)`` accepts (a process killed mid-write); other files,
    hidden or not, are left alone. Returns the paths removed."""
    directory = Path(directory)
    removed = []
    if not directory.is_dir():
        return removed
    for f in sorted(directory.iterdir()):
        target = temporary_target(f)
        if target is not None and is_target(target) and f.is_file():
            f.unlink()
            removed.append(f)
    return removed


def fsync_dir(path: PathLike) -> None:
    """fsync a directory, so that a rename inside it is durable (best effort:
    some file systems do not allow it)."""
    try:
        fd = os.open(str(path), os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_file(path: Path) -> None:
    fd = os.open(str(path), os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def replacing(path: PathLike, keep_suffix: bool = False) -> Iterator[Path]:
    """``with replacing(path) as tmp: <write the whole file at tmp>``: on
    success ``tmp`` is fsynced and renamed over ``path``; on any failure it is
    removed and ``path`` is untouched (an OSError then names ``path``)."""
    path = Path(path)
    tmp = temporary_path(path, keep_suffix)
    try:
        yield tmp
        _fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException as err:
        try:
            tmp.unlink()
        except OSError:
            pass
        if isinstance(err, OSError) and err.errno is not None and err.filename in (None, str(tmp)):
            err.filename = str(path)  # the message names the file the user knows
        raise
    fsync_dir(path.parent)


def atomic_write(path: PathLike, write: Callable) -> Path:
    """Write through ``write(binary_file)`` to a temporary file, fsync it,
    rename it over ``path`` and fsync the directory. Returns ``path``."""
    path = Path(path)
    with replacing(path) as tmp:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
    return path


def atomic_text(path: PathLike, text: str) -> Path:
    """:func:`atomic_write` of UTF-8 text."""
    return atomic_write(path, lambda f: f.write(text.encode("utf-8")))


def atomic_savez(path: PathLike, arrays: dict) -> Path:
    """:func:`atomic_write` of an uncompressed ``.npz`` of ``arrays``."""
    return atomic_write(path, lambda f: np.savez(f, **arrays))
