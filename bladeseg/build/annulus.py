"""The annulus (``annulus.enabled``): the experiment's geometry in place of
the periodic slab. Cheap layouts, no particles built here.

Where things go:

* The box is square in ``x`` and ``z``, the annulus centred in it, with a
  margin past the outer wall wider than the neighbour cutoff, so the
  periodic images the engine knows never meet.
* The bed, the blade and their insertion grid are laid out as in the slab
  (:mod:`bladeseg.build.bed`, :mod:`bladeseg.build.blade`) on a strip
  ``L_x`` (the channel's width) by ``Scene.insertion_length`` (the inner
  wall's circumference), then mapped onto the annulus: ``x -> r = r_inner + x``,
  ``z -> theta = z / r_inner``. Arc lengths only grow outwards under this map,
  so cells that are clear of each other on the strip stay clear.
  An inclined blade's lean is kept as a distance at each radius (``theta =
  z0 / r_inner + lean / r``), so its inclination is the same across the channel.
* The bottom: rings of wall spheres from under the inner side wall to under
  the outer one, ``sqrt(3)/2`` of a diameter apart, every other ring turned by
  half a spacing. Each side wall: rows of spheres on a cylinder just outside
  the channel (centres half a diameter beyond its face), rows ``sqrt(3)/2`` of
  a diameter apart and alternately shifted, from the bottom to the top of the
  box. All frozen (kind WALL).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bladeseg.build.blade import BladeLayout
from bladeseg.build.layout import fit_count
from bladeseg.space import AnnulusChannel

ROW_SPACING = math.sqrt(3.0) / 2.0
"""Distance between rings (bottom) and rows (side walls), in wall diameters."""


def box_side(scene) -> float:
    """Side [m] of the square box around the annulus: the outer bottom ring's
    reach plus two neighbour cutoffs on each side."""
    d = scene.wall.diameter
    return 2.0 * (0.5 * scene.annulus.outer_diameter + 2.0 * d + 2.0 * scene.cutoff)


def annulus_channel(scene) -> AnnulusChannel:
    """The channel coordinates of the scene's annulus (centred in its box)."""
    half = 0.5 * box_side(scene)
    return AnnulusChannel(half, half, 0.5 * scene.annulus.inner_diameter, 0.5 * scene.annulus.outer_diameter)


@dataclass(frozen=True)
class RingRows:
    """Rows of spheres of one ``diameter``, row ``k`` with ``counts[k]``
    spheres evenly around the axis at radius ``radii[k]`` and height
    ``heights[k]`` [m], odd rows turned by half a spacing."""
    diameter: float
    radii: np.ndarray
    heights: np.ndarray
    counts: np.ndarray

    @property
    def count(self) -> int:
        return int(self.counts.sum())

    @property
    def widest_spacing(self) -> float:
        """Largest arc spacing [m] between neighbours of one row."""
        return float(np.max(2.0 * np.pi * self.radii / self.counts))

    @property
    def hole_radius(self) -> float:
        """Radius [m] of the largest sphere that could pass between four
        spheres of two neighbouring rows, at their worst alignment (square)."""
        gap = self.row_gap
        return 0.5 * math.hypot(self.widest_spacing, gap) - 0.5 * self.diameter

    @property
    def row_gap(self) -> float:
        """Largest distance [m] between neighbouring rows (in radius for the
        bottom's rings, in height for a side wall's rows)."""
        if len(self.radii) < 2:
            return self.diameter * ROW_SPACING
        step = np.abs(np.diff(self.radii))
        rise = np.abs(np.diff(self.heights))
        # neighbours: rings at one height (the bottom), rows on one cylinder (a side wall)
        gaps = np.concatenate([step[rise == 0], rise[step == 0]])
        return float(gaps.max()) if gaps.size else self.diameter * ROW_SPACING

    def positions(self, channel: AnnulusChannel) -> np.ndarray:
        """Centres, shape (count, 3) [m], row by row."""
        k = np.repeat(np.arange(len(self.counts)), self.counts)
        first = np.cumsum(self.counts) - self.counts
        j = np.arange(self.count) - first[k]
        turn = np.where(k % 2 == 0, 0.0, 0.5)
        theta = 2.0 * np.pi * (j + turn) / self.counts[k]
        return channel.cartesian(self.radii[k], self.heights[k], theta)


def ring_count(radius: float, diameter: float) -> int:
    """Spheres of ``diameter`` that fit around a circle of ``radius``, at least 3."""
    return max(3, fit_count(2.0 * math.pi * radius, diameter))


def bottom_rings(scene) -> RingRows:
    """The rough bottom: rings from under the inner side wall to under the outer one."""
    d = scene.wall.diameter
    a = scene.annulus
    r0, r1 = 0.5 * a.inner_diameter - d, 0.5 * a.outer_diameter + d
    n = fit_count(r1 - r0, d * ROW_SPACING) + 1
    radii = r0 + np.arange(n) * ((r1 - r0) / (n - 1))
    counts = np.array([ring_count(r, d) for r in radii])
    return RingRows(d, radii, np.full(n, 0.5 * d), counts)


def side_walls(scene) -> RingRows:
    """Both side walls: rows from the wall top to the top of the box, the inner
    cylinder's rows first."""
    d = scene.wall.diameter
    a = scene.annulus
    y0 = scene.wall_top + 0.5 * d
    rows = max(1, int(math.floor((scene.ly - 0.5 * d - y0) / (d * ROW_SPACING))) + 1)
    heights = y0 + np.arange(rows) * (d * ROW_SPACING)
    radii = np.concatenate([np.full(rows, 0.5 * a.inner_diameter - 0.5 * d),
                            np.full(rows, 0.5 * a.outer_diameter + 0.5 * d)])
    counts = np.array([ring_count(r, d) for r in radii])
    return RingRows(d, radii, np.concatenate([heights, heights]), counts)


def wall_count(scene) -> int:
    """Wall spheres of the annulus: the bottom and both side walls."""
    return bottom_rings(scene).count + side_walls(scene).count


def strip_to_annulus(scene, position) -> np.ndarray:
    """Positions on the insertion strip (``x`` across, ``z`` along the inner
    wall's circumference) mapped onto the annulus."""
    ch = annulus_channel(scene)
    p = np.asarray(position, dtype=np.float64)
    return ch.cartesian(ch.r_inner + p[:, 0], p[:, 1], p[:, 2] / ch.r_inner)


def blade_positions(scene, layout: BladeLayout) -> np.ndarray:
    """The blade's spheres on the annulus: the layout's rows across the
    channel at the angle of its foot, each row's lean kept as a distance at its radius."""
    ch = annulus_channel(scene)
    p = layout.positions()
    r = ch.r_inner + p[:, 0]
    return ch.cartesian(r, p[:, 1], layout.z0 / ch.r_inner + (p[:, 2] - layout.z0) / r)
