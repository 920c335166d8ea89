"""Helpers shared by the test modules (one home for each): the tiny scene the
run tests use, and the comparison of two metric series."""
import math

from bladeseg import config as S
from bladeseg.io.metrics import TIMING_COLUMNS

TIMING = set(TIMING_COLUMNS)


def tiny_scene(*overrides):
    """The ``tiny`` preset with ``overrides`` (its own box height: not a multiple
    of the neighbour cutoff, the case the y-cell sizing must get right)."""
    return S.preset("tiny").with_overrides(list(overrides))


def same_metrics(a, b):
    """Assert two metric series are identical in every non-timing column (NaN == NaN)."""
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        for key in ra:
            if key in TIMING:
                continue
            va, vb = ra[key], rb[key]
            if isinstance(va, float) and math.isnan(va):
                assert isinstance(vb, float) and math.isnan(vb), key
            else:
                assert va == vb, (ra["pass"], key, va, vb)
