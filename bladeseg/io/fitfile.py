"""``fit.json``: the exponential fit of a run's ``Y_CM(N)`` (the study's eq. 2),
computed from ``metrics.csv`` and written atomically. One home for the file
that the fit writer, ``bladeseg fit``, the figures and the studies read."""
from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np

from bladeseg.analysis.fit import fit_exponential
from bladeseg.errors import RunError, damaged_file
from bladeseg.io.atomic import atomic_text
from bladeseg.io.jsonsafe import clean_json, json_default
from bladeseg.io.metrics import read_metrics

__all__ = ["FIT_FILE", "fit_series", "refit", "read_fit"]

FIT_FILE = "fit.json"
FIT_REMEDY = "it is derived from metrics.csv: 'bladeseg fit RUN_DIR' writes it again"


def fit_series(N, Y) -> dict:
    """The content of ``fit.json`` for the series ``Y_CM(N)``."""
    N = np.asarray(N, dtype=np.float64)
    Y = np.asarray(Y, dtype=np.float64)
    out = {"model": "Y_CM(N) = (Y_max - Y_0)(1 - exp(-N/tau)) + Y_0, Y_0 held at the measured N = 0 value",
           "N": N.tolist(), "Y_CM": [None if not math.isfinite(y) else y for y in Y.tolist()]}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = fit_exponential(N, Y)
        out.update(fit.to_dict())
        out["fitted"] = bool(math.isfinite(fit.tau))
    except (ValueError, RuntimeError) as err:
        out.update(fitted=False, exponential_ok=False, verdict=f"exponential model not fitted: {err}")
    return out


def refit(run_dir, write: bool = True) -> dict:
    """Refit ``Y_CM(N)`` from ``metrics.csv``; writes ``fit.json`` (unless
    ``write=False``) and returns its content."""
    rows = read_metrics(run_dir)
    if not rows:
        raise RunError(f"{Path(run_dir) / 'metrics.csv'} holds no rows yet")
    result = fit_series([r["pass"] for r in rows], [r["segregation_index"] for r in rows])
    if write:
        atomic_text(Path(run_dir) / FIT_FILE, json.dumps(clean_json(result), indent=2, allow_nan=False,
                                                          default=json_default) + "\n")
    return result


def read_fit(run_dir):
    """``fit.json`` of a run as a dict, or None when there is none;
    :class:`~bladeseg.errors.DamagedFileError` naming the file when it is not
    the JSON object :func:`fit_series` writes (with its ``N`` and ``Y_CM``
    lists of one length)."""
    path = Path(run_dir) / FIT_FILE
    if not path.exists():
        return None
    try:
        fit = json.loads(path.read_text(encoding="utf-8"))
    except (IsADirectoryError, PermissionError) as err:
        raise damaged_file(path, f"it cannot be read ({err.strerror or err})", FIT_REMEDY) from None
    except ValueError as err:  # JSONDecodeError and UnicodeDecodeError
        raise damaged_file(path, f"it is not JSON ({err})", FIT_REMEDY) from None
    if not isinstance(fit, dict):
        raise damaged_file(path, f"it holds a JSON {type(fit).__name__}, not the fit's object", FIT_REMEDY)
    N, Y = fit.get("N"), fit.get("Y_CM")
    if not (isinstance(N, list) and isinstance(Y, list) and len(N) == len(Y)):
        raise damaged_file(path, "its N and Y_CM are not two lists of one length", FIT_REMEDY)
    return fit
