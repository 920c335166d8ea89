"""The blade: a one-sphere-thick vertical wall of kinematic spheres spanning
the width (cheap: no particles are built here)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bladeseg.build.layout import fit_count



@dataclass(frozen=True)
class BladeLayout:
    """The blade: ``ny`` rows of ``nx`` spheres in the plane ``z = z0`` [m].
    Spheres touch vertically (row spacing = diameter); across ``x`` the spacing
    ``sx`` is fitted so ``nx * sx == L_x``. The top sphere's top is exactly at
    ``wall_top + h_b``; the lowest row may dip into the wall layer, so nothing
    passes beneath the blade."""
    diameter: float
    nx: int
    ny: int
    sx: float
    y_top_centre: float
    z0: float

    @property
    def count(self) -> int:
        return self.nx * self.ny

    @property
    def hole_radius(self) -> float:
        """Radius [m] of the largest sphere that could pass between four blade spheres."""
        return 0.5 * math.hypot(self.sx, self.diameter) - 0.5 * self.diameter

    def positions(self) -> np.ndarray:
        """Centres, shape (count, 3) [m], row by row from the top."""
        x = (np.arange(self.nx) + 0.5) * self.sx
        y = self.y_top_centre - np.arange(self.ny) * self.diameter
        xx, yy = np.meshgrid(x, y)
        return np.stack([xx.ravel(), yy.ravel(), np.full(xx.size, self.z0)], axis=1)


def blade_layout(scene) -> BladeLayout:
    """The blade's spheres, spacing fitted to ``L_x``, top at ``Scene.blade_top``."""
    d = scene.blade.diameter
    nx = fit_count(scene.L_x, d)
    ny = max(1, int(math.ceil(scene.h_b / d * (1.0 - 1e-12))))
    return BladeLayout(d, nx, ny, scene.L_x / nx, scene.blade_top - 0.5 * d, scene.blade_z0)
