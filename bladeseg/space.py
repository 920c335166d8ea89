"""The periodic box, host side: periodic in x (spanwise) and z (streamwise),
bounded in y (0 <= y <= ly). After JAX-MD's ``space.periodic``: this module
owns the boundary; everything else asks it for displacements and wraps.

The kernels' counterparts are :mod:`bladeseg.kernels.space` (``ti.func``\\ s
with the same conventions: minimum image to the nearest periodic copy, wrap
into ``[0, L)``). Host code that needs a displacement or a folded coordinate
calls these functions, never its own ``np.mod``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Box", "wrap_periodic", "minimum_image", "relative_to"]

PERIODIC_AXES = (0, 2)
"""Axes with periodic images (x, z); y is bounded."""


def wrap_periodic(z, length) -> np.ndarray:
    """``z`` folded into ``[0, length)``."""
    z = np.mod(np.asarray(z, dtype=np.float64), length)
    # np.mod can return the length itself for tiny negative inputs.
    return np.where(z >= length, z - length, z)


def relative_to(z, origin, length) -> np.ndarray:
    """Signed periodic distance ``z - origin`` by minimum image, in ``[-length/2, length/2)``."""
    d = np.asarray(z, dtype=np.float64) - origin
    return wrap_periodic(d + 0.5 * length, length) - 0.5 * length


@dataclass
class Box:
    """Periodic in x (spanwise) and z (streamwise), bounded in y: 0 <= y <= ly [m]."""
    lx: float
    ly: float
    lz: float

    def __post_init__(self):
        for name in ("lx", "ly", "lz"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"box {name} must be a positive length, got {v!r}")

    @property
    def lengths(self) -> np.ndarray:
        """``(lx, ly, lz)`` [m] as float64."""
        return np.array([self.lx, self.ly, self.lz], dtype=np.float64)

    def minimum_image(self, d: np.ndarray) -> np.ndarray:
        """Displacements ``d (..., 3)`` to their nearest periodic image in x and z."""
        return minimum_image(d, self)

    def wrap(self, position: np.ndarray) -> np.ndarray:
        """Positions ``(..., 3)`` folded into the box in x and z."""
        p = np.array(position, dtype=np.float64, copy=True)
        p[..., 0] = wrap_periodic(p[..., 0], self.lx)
        p[..., 2] = wrap_periodic(p[..., 2], self.lz)
        return p


def minimum_image(d, box: Box) -> np.ndarray:
    """Displacements ``d (..., 3)`` [m] to the nearest periodic image in x and z of ``box``."""
    d = np.array(d, dtype=np.float64, copy=True)
    d[..., 0] -= box.lx * np.round(d[..., 0] / box.lx)
    d[..., 2] -= box.lz * np.round(d[..., 2] / box.lz)
    return d
