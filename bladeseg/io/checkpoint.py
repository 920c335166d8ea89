"""``checkpoint.npz``: everything the next step depends on.

``engine.*`` arrays are the engine's ``state_dict`` (state, tangential
history, neighbour rows, reference positions and order, step count);
``run_meta`` is JSON: the pass counter, the blade's start step, the scene,
the runtime, the timing accumulators and each writer's state (its trigger's
schedule included). No random numbers are drawn after the bed is built, so
there is no RNG state to keep. Written atomically.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Union

import numpy as np

from bladeseg.errors import RunError, damaged_file
from bladeseg.io.atomic import atomic_savez
from bladeseg.io.jsonsafe import clean_json
from bladeseg.io.npzfile import read_npz, require_finite

__all__ = ["CHECKPOINT_FORMAT", "CHECKPOINT_FILE", "write_checkpoint", "read_checkpoint"]

CHECKPOINT_FORMAT = 2
"""2: writer states under ``writers`` (1 kept the frame schedule at the top level)."""
CHECKPOINT_FILE = "checkpoint.npz"
ENGINE_PREFIX = "engine."
ENGINE_REQUIRED = ("step", "dt", "rows.capacity", "state.position", "state.velocity", "state.tag")
"""Engine arrays every checkpoint holds, whatever the effects."""


def write_checkpoint(path: Union[str, Path], engine_state: dict, meta: dict) -> Path:
    arrays = {ENGINE_PREFIX + k: np.asarray(v) for k, v in engine_state.items()}
    arrays["run_meta"] = np.array(json.dumps(clean_json(dict(meta, format=CHECKPOINT_FORMAT))))
    return atomic_savez(path, arrays)


CHECKPOINT_REMEDY = ("it cannot be resumed from; restart the run with --overwrite, or restore the file "
                     "from a backup")


def read_checkpoint(path: Union[str, Path]) -> tuple[dict, dict]:
    """``(meta, engine_state)``; :class:`~bladeseg.errors.DamagedFileError`
    naming the file if it is damaged (unreadable, no ``run_meta``, no engine
    arrays, non-finite state), :class:`RunError` if it was written in another
    checkpoint format."""
    path = Path(path)
    arrays = read_npz(path, CHECKPOINT_REMEDY, required=("run_meta",))
    try:
        meta = json.loads(str(arrays.pop("run_meta")))
    except ValueError as err:
        raise damaged_file(path, f"its run_meta is not JSON ({err})", CHECKPOINT_REMEDY) from None
    if not isinstance(meta, dict):
        raise damaged_file(path, f"its run_meta is a {type(meta).__name__}, not a table", CHECKPOINT_REMEDY)
    if meta.get("format") != CHECKPOINT_FORMAT:
        raise RunError(f"{path} has checkpoint format {meta.get('format')}, this bladeseg reads "
                       f"{CHECKPOINT_FORMAT}")
    state = {k[len(ENGINE_PREFIX):]: v for k, v in arrays.items() if k.startswith(ENGINE_PREFIX)}
    missing = [k for k in ENGINE_REQUIRED if k not in state]
    if missing:
        raise damaged_file(path, f"it lacks the engine arrays {', '.join(ENGINE_PREFIX + k for k in missing)}",
                           CHECKPOINT_REMEDY)
    require_finite(path, arrays, [k for k in arrays if k.startswith(ENGINE_PREFIX)], CHECKPOINT_REMEDY)
    return meta, state
