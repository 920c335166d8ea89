"""Which particles a measurement sees, and where they are relative to the blade.

Conventions shared by every :mod:`bladeseg.analysis` module (and with
:mod:`bladeseg.particles`):

* ``position`` (n, 3) [m]: ``x`` spanwise (periodic), ``y`` vertical,
  ``z`` streamwise (periodic, length ``L_z``; the blade moves in ``+z``).
* ``radius`` (n,) [m]; ``kind`` (n,) int codes of :mod:`bladeseg.kinds`
  (SMALL=0, LARGE=1, WALL=2, BLADE=3).
* Heights are measured above the top of the wall spheres, ``y_wall_top`` [m].
* Only bed particles (small and large) are counted unless a docstring says
  otherwise.
* ``mask`` arguments are boolean (n,) arrays of particles to *keep*; they are
  combined with the bed selection.
"""
from __future__ import annotations

import numpy as np

from bladeseg import kinds as K
from bladeseg.space import relative_to, wrap_periodic

__all__ = ["as_positions", "bed_mask", "wrap_periodic", "relative_to_blade"]


def as_positions(position) -> np.ndarray:
    """``position`` as a float64 (n, 3) array; ValueError for any other shape."""
    p = np.asarray(position, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"position must have shape (n, 3), got {p.shape}")
    return p


def bed_mask(kind, mask=None) -> np.ndarray:
    """Boolean (n,): bed particles (small or large), and'ed with ``mask``."""
    kind = np.asarray(kind)
    keep = (kind == K.SMALL) | (kind == K.LARGE)
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != keep.shape:
            raise ValueError(f"mask has shape {mask.shape}, expected {keep.shape}")
        keep &= mask
    return keep


def relative_to_blade(z, blade_z, L_z) -> np.ndarray:
    """Signed streamwise distance ``z - blade_z`` [m] by minimum image, in
    [-L_z/2, L_z/2): positive ahead of the blade (it moves in +z)."""
    return relative_to(z, blade_z, L_z)
