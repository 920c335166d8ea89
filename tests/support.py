"""Helpers shared by the test modules (one home for each): the tiny scene the
run tests use, and the comparison of two metric series."""
import math

from bladeseg import config as S
from bladeseg.io.metrics import TIMING_COLUMNS

TIMING = set(TIMING_COLUMNS)


def aligned_headroom(scene, extra=0.005):
    """``domain.headroom`` that makes the engine's neighbour cells in y exactly as
    tall as its cutoff (a box height that is a multiple of the cutoff), so the
    run tests do not depend on how the last y cell is sized."""
    p = S.build_particles(scene)
    free = ~p.is_kinematic
    rf = p.radius[free].max()
    cutoff = max(2 * rf, p.radius.max() + rf) + scene.numerics.skin
    top = scene.ly - scene.domain.headroom
    k = math.ceil((top + extra) / cutoff)
    return float(k * cutoff * (1 - 1e-9) - top)


def tiny_scene(*overrides):
    """The ``tiny`` preset with ``overrides`` and the aligned headroom."""
    scene = S.preset("tiny").with_overrides(list(overrides))
    return scene.with_overrides({"domain.headroom": aligned_headroom(scene)})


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
