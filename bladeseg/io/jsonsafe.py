"""Values made safe for strict JSON and CSV: NaN and infinities become None
(JSON ``null``, an empty CSV cell), numpy scalars and arrays plain Python."""
from __future__ import annotations

import math

import numpy as np

__all__ = ["finite_or_none", "clean_json", "json_default"]


def finite_or_none(value):
    """``float(value)``, or None when it is None, NaN or infinite."""
    if value is None:
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def clean_json(value):
    """NaN/inf to None, numpy to Python, recursively through dicts, lists and tuples."""
    if isinstance(value, dict):
        return {k: clean_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return clean_json(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.generic):
        return value.item()
    return value


def json_default(value):
    """``default=`` for :func:`json.dumps`: numpy scalars and arrays."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
