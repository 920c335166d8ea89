"""Atomic file writes: readers see the old file or the new one, never half of one.

Every output bladeseg replaces (checkpoints, profiles, snapshots, fit.json,
scene.toml, movies) goes through :func:`atomic_write`: the content is written
to a temporary file beside the target, flushed and fsynced, renamed over the
target, and the directory is fsynced so the rename itself survives a crash.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Union

import numpy as np

__all__ = ["atomic_write", "atomic_text", "atomic_savez", "fsync_dir", "temporary_path"]

PathLike = Union[str, Path]


def temporary_path(path: PathLike) -> Path:
    """The temporary file :func:`atomic_write` uses for ``path`` (hidden, same folder)."""
    path = Path(path)
    return path.with_name(f".{path.name}.tmp")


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


def atomic_write(path: PathLike, write: Callable) -> Path:
    """Write through ``write(binary_file)`` to a temporary file, fsync it,
    rename it over ``path`` and fsync the directory. Returns ``path``."""
    path = Path(path)
    tmp = temporary_path(path)
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise
    fsync_dir(path.parent)
    return path


def atomic_text(path: PathLike, text: str) -> Path:
    """:func:`atomic_write` of UTF-8 text."""
    return atomic_write(path, lambda f: f.write(text.encode("utf-8")))


def atomic_savez(path: PathLike, arrays: dict) -> Path:
    """:func:`atomic_write` of an uncompressed ``.npz`` of ``arrays``."""
    return atomic_write(path, lambda f: np.savez(f, **arrays))
