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

from bladeseg.errors import RunError
from bladeseg.io.atomic import atomic_savez
from bladeseg.io.jsonsafe import clean_json

__all__ = ["CHECKPOINT_FORMAT", "CHECKPOINT_FILE", "write_checkpoint", "read_checkpoint"]

CHECKPOINT_FORMAT = 2
"""2: writer states under ``writers`` (1 kept the frame schedule at the top level)."""
CHECKPOINT_FILE = "checkpoint.npz"
ENGINE_PREFIX = "engine."


def write_checkpoint(path: Union[str, Path], engine_state: dict, meta: dict) -> Path:
    arrays = {ENGINE_PREFIX + k: np.asarray(v) for k, v in engine_state.items()}
    arrays["run_meta"] = np.array(json.dumps(clean_json(dict(meta, format=CHECKPOINT_FORMAT))))
    return atomic_savez(path, arrays)


def read_checkpoint(path: Union[str, Path]) -> tuple[dict, dict]:
    """``(meta, engine_state)``; :class:`RunError` naming the file if it cannot be used."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["run_meta"]))
            state = {k[len(ENGINE_PREFIX):]: z[k] for k in z.files if k.startswith(ENGINE_PREFIX)}
    except (OSError, ValueError, KeyError) as err:
        raise RunError(f"{path} cannot be read ({err})") from None
    if meta.get("format") != CHECKPOINT_FORMAT:
        raise RunError(f"{path} has checkpoint format {meta.get('format')}, this bladeseg reads "
                       f"{CHECKPOINT_FORMAT}")
    return meta, state
