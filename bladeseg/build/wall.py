"""The bottom wall: one layer of frozen spheres on a lattice that repeats
exactly over the periodic box (cheap: no particles are built here)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bladeseg.build.layout import fit_count



@dataclass(frozen=True)
class WallLattice:
    """One layer of wall spheres, centres at ``y = diameter/2``, repeating exactly
    over the periodic box: ``nx * ax == L_x``, ``nz * az == L_z`` [m].

    Triangular: rows along ``x`` with spacing ``ax``, odd rows shifted by
    ``ax/2``, rows ``az`` apart (as close as the spheres allow); ``nz`` is even so
    the shift pattern repeats across the ``z`` boundary. Square: ``ax`` by ``az``."""
    lattice: str
    diameter: float
    nx: int
    nz: int
    ax: float
    az: float

    @property
    def count(self) -> int:
        return self.nx * self.nz

    @property
    def nearest_neighbour_distance(self) -> float:
        """Centre distance [m] to the nearest neighbours (periodic)."""
        if self.lattice == "triangular":
            return min(self.ax, math.hypot(0.5 * self.ax, self.az))
        return min(self.ax, self.az)

    @property
    def hole_radius(self) -> float:
        """Radius [m] of the largest sphere that could pass through a hole of the
        layer (centred in the hole, in the layer's plane)."""
        r = 0.5 * self.diameter
        if self.lattice == "triangular":
            b2 = (0.5 * self.ax) ** 2 + self.az ** 2
            if self.az >= 0.5 * self.ax:  # acute triangle: the circumcentre is inside it
                return b2 / (2.0 * self.az) - r
            return 0.5 * max(self.ax, math.sqrt(b2)) - r
        return 0.5 * math.hypot(self.ax, self.az) - r

    def positions(self) -> np.ndarray:
        """Centres, shape (count, 3) [m], rows of ``nx`` along ``x``, row by row in ``z``."""
        i = np.arange(self.nx, dtype=np.float64)
        k = np.arange(self.nz)
        if self.lattice == "triangular":
            # Shifts of ax/4 and 3ax/4 keep both row types inside (0, L_x) with no wrap.
            shift = np.where(k % 2 == 0, 0.25, 0.75)
        else:
            shift = np.full(self.nz, 0.5)
        x = (i[None, :] + shift[:, None]) * self.ax
        z = np.broadcast_to(((k + 0.5) * self.az)[:, None], x.shape)
        y = np.full(x.shape, 0.5 * self.diameter)
        return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


def wall_lattice(scene) -> WallLattice:
    """The bottom wall's lattice, spacings fitted to ``L_x`` and ``L_z``."""
    d = scene.wall.diameter
    nx = fit_count(scene.L_x, d)
    ax = scene.L_x / nx
    if scene.wall.lattice == "triangular":
        # Closest row spacing at which spheres of neighbouring rows do not overlap.
        row_min = math.sqrt(d * d - (0.5 * ax) ** 2)  # > 0: nx = floor(L_x/d) makes ax < 2d
        nz = fit_count(scene.L_z, row_min)
        nz = max(2, nz - nz % 2)
    else:
        nz = fit_count(scene.L_z, d)
    return WallLattice(scene.wall.lattice, d, nx, nz, ax, scene.L_z / nz)
