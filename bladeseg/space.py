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

__all__ = ["Box", "AnnulusChannel", "wrap_periodic", "minimum_image", "relative_to"]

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


@dataclass(frozen=True)
class AnnulusChannel:
    """The annulus's channel coordinates: the bed lies between the cylinders
    ``r = r_inner`` and ``r = r_outer`` [m] about the vertical axis through
    ``(cx, cz)``, inside a box wide enough that its periodic images never meet.

    ``to_channel`` unrolls it into the slab's conventions, so every slab
    measurement applies unchanged: ``x = r - r_inner`` across the channel
    (``0 <= x <= r_outer - r_inner``), ``y`` vertical, and ``z = r_mid theta``
    along it (periodic, length ``2 pi r_mid``), the arc length at mid-channel
    of the angle ``theta = atan2(z - cz, x - cx)`` in ``[0, 2 pi)``. The blade
    revolves towards increasing ``theta``."""
    cx: float
    cz: float
    r_inner: float
    r_outer: float

    @property
    def r_mid(self) -> float:
        return 0.5 * (self.r_inner + self.r_outer)

    @property
    def length(self) -> float:
        """The channel's streamwise period, ``2 pi r_mid`` [m]."""
        return 2.0 * np.pi * self.r_mid

    def polar(self, position) -> tuple[np.ndarray, np.ndarray]:
        """``(r, theta)`` of positions ``(n, 3)`` about the axis, theta in ``[0, 2 pi)``."""
        p = np.asarray(position, dtype=np.float64)
        dx, dz = p[..., 0] - self.cx, p[..., 2] - self.cz
        return np.hypot(dx, dz), wrap_periodic(np.arctan2(dz, dx), 2.0 * np.pi)

    def cartesian(self, r, y, theta) -> np.ndarray:
        """Positions ``(n, 3)`` [m] at radius ``r``, height ``y`` and angle ``theta``."""
        r, y, theta = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (r, y, theta)))
        return np.stack([self.cx + r * np.cos(theta), y, self.cz + r * np.sin(theta)], axis=-1)

    def to_channel(self, position, velocity=None):
        """Positions (and velocities, if given) in channel coordinates: a
        velocity's ``z`` is ``r_mid dtheta/dt``, so the blade's is its mid-channel speed."""
        p = np.asarray(position, dtype=np.float64)
        r, theta = self.polar(p)
        out = np.stack([r - self.r_inner, p[..., 1], self.r_mid * theta], axis=-1)
        if velocity is None:
            return out
        v = np.asarray(velocity, dtype=np.float64)
        c, s = np.cos(theta), np.sin(theta)
        radial = v[..., 0] * c + v[..., 2] * s
        tangential = -v[..., 0] * s + v[..., 2] * c
        safe = np.where(r > 0, r, 1.0)
        return out, np.stack([radial, v[..., 1], tangential * self.r_mid / safe], axis=-1)
