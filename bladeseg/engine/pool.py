"""Field sets kept between engines of one layout, so their kernels compile once.

Taichi compiles a kernel once per set of fields it is handed (the kernels take
the state, the cell grid and the rows as template arguments), so a new engine
with new fields compiles its ~40 kernels again: 2 to 10 s, more than the run
itself for the small engines of tests, notebooks, validation cases and
parameter scans, which build many engines of one layout in one process.
Closing an engine parks its field sets here; the next engine of the same
layout (the same sizes, capacity, precision, effects and box: everything the
kernels bake in) takes them back zeroed, which is what a fresh allocation
holds, so its results are bit for bit those of fresh fields, with the kernels
already compiled.

At most :data:`MAX_PARKED_BYTES` of fields stay parked (the oldest are freed
first; ``BLADESEG_FIELD_POOL_MB`` sets it); a set larger than that is freed at
once, as before.
:func:`free_parked` releases everything parked.
"""
from __future__ import annotations

import math
import os
from collections import OrderedDict
from typing import Callable, Hashable

import numpy as np
import taichi as ti
from taichi.lang.field import Field

from bladeseg.errors import ConfigError
from bladeseg.kernels.zero import zero_fields

__all__ = ["take", "give", "free_parked", "parked_bytes", "field_bytes", "MAX_PARKED_BYTES"]

POOL_VARIABLE = "BLADESEG_FIELD_POOL_MB"


def _bound_from_environment() -> int:
    text = os.environ.get(POOL_VARIABLE, "256")
    try:
        mb = float(text)
    except ValueError:
        mb = math.nan
    if not (mb >= 0 and math.isfinite(mb)):
        raise ConfigError(f"{POOL_VARIABLE}={text!r}: give the memory parked engine fields may hold in MB "
                          f"(a number >= 0; 0 frees every field set when its engine closes)")
    return int(mb * 2 ** 20)


GROUP_SIZE = 24
"""Fields zeroed per kernel: the loop over them is unrolled, and Taichi warns past 32."""


@ti.data_oriented
class FieldGroup:
    """Some of a set's fields, zeroed by one kernel (:func:`bladeseg.kernels.zero.zero_fields`)."""

    def __init__(self, fields):
        self.pool_fields = list(fields)


MAX_PARKED_BYTES = None
"""Memory parked fields may hold (a study bed's state is ~10 MB, its rows ~100 MB);
read from ``BLADESEG_FIELD_POOL_MB`` (default 256) when the first set is parked."""

_parked: "OrderedDict[Hashable, list]" = OrderedDict()
_bytes = {"parked": 0}


def _fields(obj):
    """Every Taichi field an object holds (attributes, and lists/tuples of them), once each."""
    seen, out = set(), []

    def visit(v):
        if isinstance(v, Field):
            if id(v) not in seen:
                seen.add(id(v))
                out.append(v)
        elif isinstance(v, (list, tuple)):
            for item in v:
                visit(item)

    for v in vars(obj).values():
        visit(v)
    return out


def field_bytes(obj) -> int:
    """Bytes of the fields ``obj`` holds."""
    total = 0
    for f in _fields(obj):
        per = np.dtype(ti.lang.util.to_numpy_type(f.dtype)).itemsize
        if isinstance(f, ti.MatrixField):
            per *= f.n * f.m
        total += per * math.prod(f.shape or (1,))
    return total


def take(key: Hashable, make: Callable[[], object]):
    """A parked field set of layout ``key``, zeroed, or a new one from ``make()``."""
    sets = _parked.get(key)
    if sets:
        obj = sets.pop()
        if not sets:
            del _parked[key]
        _bytes["parked"] -= obj._pool_bytes
        for group in obj.pool_groups:
            zero_fields(group)  # what a fresh allocation holds
        obj.write_constants()
        return obj
    obj = make()
    obj._pool_key = key
    fields = _fields(obj)
    obj.pool_groups = [FieldGroup(fields[i:i + GROUP_SIZE]) for i in range(0, len(fields), GROUP_SIZE)]
    obj._pool_bytes = field_bytes(obj)
    return obj


def give(obj) -> None:
    """Park a field set its engine no longer uses (or free it when it is too large to park)."""
    global MAX_PARKED_BYTES
    if MAX_PARKED_BYTES is None:
        MAX_PARKED_BYTES = _bound_from_environment()
    key = getattr(obj, "_pool_key", None)
    if any(obj is parked for sets in _parked.values() for parked in sets):
        raise RuntimeError("this field set is parked already: an engine was closed twice")
    if key is None or obj._pool_bytes > MAX_PARKED_BYTES:
        obj.destroy()
        return
    _parked.setdefault(key, []).append(obj)
    _parked.move_to_end(key)
    _bytes["parked"] += obj._pool_bytes
    while _bytes["parked"] > MAX_PARKED_BYTES:
        oldest_key, sets = next(iter(_parked.items()))
        old = sets.pop(0)
        if not sets:
            del _parked[oldest_key]
        _bytes["parked"] -= old._pool_bytes
        old.destroy()


def free_parked() -> None:
    """Free every parked field set."""
    while _parked:
        _, sets = _parked.popitem()
        for obj in sets:
            obj.destroy()
    _bytes["parked"] = 0


def parked_bytes() -> int:
    return _bytes["parked"]
