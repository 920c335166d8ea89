"""Reading the ``.npz`` files bladeseg writes, with one clear error when one
is damaged.

``np.load`` reports a damaged archive in many ways (``BadZipFile``,
``EOFError``, ``zlib.error``, ``ValueError`` on a truncated member, a bare
array when the file is an ``.npy``, ``KeyError`` later on a missing array);
:func:`read_npz` reads every array at once, so all of them surface here, and
turns each into a :class:`~bladeseg.errors.DamagedFileError` naming the file.
"""
from __future__ import annotations

import zipfile
import zlib
from pathlib import Path
from typing import Iterable, Union

import numpy as np

from bladeseg.errors import DamagedFileError, RunError, damaged_file

__all__ = ["NPZ_READ_ERRORS", "read_npz", "require_shape", "require_finite"]

NPZ_READ_ERRORS = (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error)
"""What ``np.load`` and reading its members raise on a damaged archive."""


def read_npz(path: Union[str, Path], remedy: str, required: Iterable[str] = ()) -> dict:
    """Every array of the ``.npz`` at ``path`` (pickles refused); a missing
    file is a :class:`RunError`, a damaged one (unreadable, not an archive of
    arrays, lacking one of ``required``) a :class:`DamagedFileError` whose
    message ends with ``remedy`` (what to do)."""
    path = Path(path)
    if not path.exists():
        raise RunError(f"{path} does not exist")
    try:
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):  # an .npy: one bare array
            raise damaged_file(path, "it holds a single array, not an archive of named arrays", remedy)
        with z:
            arrays = {k: z[k] for k in z.files}
    except (IsADirectoryError, PermissionError) as err:
        raise damaged_file(path, f"it cannot be read ({err.strerror or err})", remedy) from None
    except DamagedFileError:
        raise
    except NPZ_READ_ERRORS as err:
        raise damaged_file(path, f"it is not a readable .npz archive ({type(err).__name__}: {err})",
                           remedy) from None
    missing = [k for k in required if k not in arrays]
    if missing:
        raise damaged_file(path, f"it lacks the arrays {', '.join(missing)}", remedy)
    return arrays


def require_shape(path, arrays: dict, key: str, shape: tuple, remedy: str) -> np.ndarray:
    """``arrays[key]``, or :class:`DamagedFileError` unless its shape is
    ``shape`` (``None`` entries match any length)."""
    a = arrays[key]
    if a.ndim != len(shape) or any(want is not None and got != want for got, want in zip(a.shape, shape)):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise damaged_file(path, f"array {key!r} has shape {a.shape}, expected {want}", remedy)
    return a


def require_finite(path, arrays: dict, keys: Iterable[str], remedy: str) -> None:
    """:class:`DamagedFileError` if one of the float arrays ``keys`` holds a NaN or an infinity."""
    for key in keys:
        a = arrays[key]
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            raise damaged_file(path, f"array {key!r} holds {int(np.count_nonzero(~np.isfinite(a)))} "
                                     f"non-finite values", remedy)
