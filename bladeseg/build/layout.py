"""Small helpers shared by the lattice, blade and grid layouts."""
from __future__ import annotations

import math


def fit_count(length: float, spacing_min: float) -> int:
    """Largest count of cells of at least ``spacing_min`` that fill ``length``
    exactly; the slack keeps an exact multiple (L = n * s) from losing one to
    round-off."""
    return max(1, int(math.floor(length / spacing_min * (1.0 + 1e-12))))


def round_half_up(x: float) -> int:
    """``x`` rounded to the nearest integer, halves up (Python's round() rounds
    half to even; counts should not depend on parity)."""
    return int(math.floor(x + 0.5))
