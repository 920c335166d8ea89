"""The blade: a one-sphere-thick wall of kinematic spheres spanning the
width, vertical or inclined (cheap: no particles are built here)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bladeseg.build.layout import fit_count



@dataclass(frozen=True)
class BladeLayout:
    """The blade: ``ny`` rows of ``nx`` spheres [m].

    Rows touch along the blade (spacing one diameter in its plane). A
    vertical blade (``lean = 0``) stands in the plane ``z = z0``; an inclined
    one leans by ``lean = tan(inclination)``: a row at height ``y`` sits at
    ``z0 + (y - pivot) lean``, ``pivot`` being the wall top, so a positive
    inclination puts the blade's top ahead of its foot (in the direction it
    moves). Across ``x`` the spacing ``sx`` is fitted so ``nx * sx == L_x``.
    The top sphere's top is exactly at ``wall_top + h_b`` (the height is
    measured vertically at any inclination); the lowest row may dip into the
    wall layer, so nothing passes beneath the blade."""
    diameter: float
    nx: int
    ny: int
    sx: float
    y_top_centre: float
    z0: float
    lean: float = 0.0
    pivot: float = 0.0

    @property
    def count(self) -> int:
        return self.nx * self.ny

    @property
    def row_rise(self) -> float:
        """Vertical distance [m] between neighbouring rows: one diameter along the blade."""
        return self.diameter * math.cos(math.atan(self.lean))

    @property
    def hole_radius(self) -> float:
        """Radius [m] of the largest sphere that could pass between four blade
        spheres (in the blade's plane, so the same at any inclination)."""
        return 0.5 * math.hypot(self.sx, self.diameter) - 0.5 * self.diameter

    def row_heights(self) -> np.ndarray:
        """Centre height [m] of each row, from the top."""
        return self.y_top_centre - np.arange(self.ny) * self.row_rise

    def row_offsets(self) -> np.ndarray:
        """Streamwise offset [m] of each row's centres from ``z0``, from the top (0 when vertical)."""
        return (self.row_heights() - self.pivot) * self.lean

    def footprint(self) -> tuple[float, float]:
        """How far [m] the rows' centres reach behind (``-``) and ahead (``+``)
        of ``z0``: ``(min, max)`` of :meth:`row_offsets` with 0 included (both 0 when vertical)."""
        offsets = self.row_offsets()
        return min(0.0, float(offsets.min())), max(0.0, float(offsets.max()))

    def footprint_from_top(self) -> tuple[float, float]:
        """How far [m] the rows reach behind (``<= 0``) and ahead (``>= 0``) of
        the top row: the extent the blade window adds to its margins (both 0 when vertical)."""
        offsets = self.row_offsets()
        rel = offsets - offsets[0]
        return float(rel.min()), float(rel.max())

    def positions(self) -> np.ndarray:
        """Centres, shape (count, 3) [m], row by row from the top."""
        x = (np.arange(self.nx) + 0.5) * self.sx
        y = self.row_heights()
        xx, yy = np.meshgrid(x, y)
        zz = self.z0 + (yy - self.pivot) * self.lean
        return np.stack([xx.ravel(), yy.ravel(), zz.ravel()], axis=1)


def blade_layout(scene) -> BladeLayout:
    """The blade's spheres, spacing fitted to ``L_x``, top at ``Scene.blade_top``,
    leaning by ``blade.inclination`` (degrees from vertical)."""
    d = scene.blade.diameter
    nx = fit_count(scene.L_x, d)
    lean = math.tan(math.radians(scene.blade.inclination))
    rise = d * math.cos(math.atan(lean))
    ny = max(1, int(math.ceil(scene.h_b / rise * (1.0 - 1e-12))))
    return BladeLayout(d, nx, ny, scene.L_x / nx, scene.blade_top - 0.5 * d, scene.blade_z0,
                       lean, scene.wall_top)
