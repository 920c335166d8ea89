"""Pure-numpy sphere rasteriser: the backend used when GGUI (Vulkan) is missing.

It reproduces what GGUI's particle shader draws, so that frames from the two
backends can be compared pixel class by pixel class:

* each sphere is a disc of radius ``camera.sprite_radius_px`` around its
  projected centre; a pixel belongs to it when the pixel *centre* is strictly
  inside that disc (GGUI discards fragments with ``length(pos_2d) >= 1``);
* the depth of a covered pixel is that of the sphere surface in front of it,
  ``depth_centre - r * n_z``, and a z-buffer keeps the nearest surface, so
  spheres that overlap slightly (as touching DEM particles do) intersect as in
  GGUI rather than being stacked in draw order;
* shading is ``colour * (ambient + (1 - ambient) * n_z)``: ambient light plus
  one light at the eye, which is what the GGUI scene is given.

Work is vectorised per group of spheres with the same bounding-box size, so
the cost is a few numpy passes over the covered pixels, not a Python loop over
particles.
"""
from __future__ import annotations

import numpy as np

# Bound on the candidate pixels processed in one numpy pass (memory ~ 10 x this x 8 bytes).
_MAX_CANDIDATES_PER_PASS = 2_000_000


def rasterise_spheres(camera, centres, radii, colours, background, ambient=0.5) -> np.ndarray:
    """Draw shaded spheres; return an (H, W, 3) uint8 image.

    ``camera`` provides ``width``, ``height``, ``project(points) -> (col, row,
    depth)`` in continuous pixel coordinates (pixel ``i`` spans ``[i, i+1)``,
    rows from the top, depth growing away from the eye) and
    ``sprite_radius_px(points, radii)``. ``colours`` is (n, 3) in [0, 1].
    """
    width, height = int(camera.width), int(camera.height)
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    radii = np.asarray(radii, dtype=np.float64).reshape(-1)
    colours = np.asarray(colours, dtype=np.float64).reshape(-1, 3)
    image = np.empty((height * width, 3), dtype=np.float64)
    image[:] = np.asarray(background, dtype=np.float64)
    if len(centres):
        fragments = _fragments(camera, centres, radii, width, height)
        if fragments is not None:
            pixel, depth, owner, n_z = fragments
            nearest = np.full(height * width, np.inf)
            np.minimum.at(nearest, pixel, depth)
            front = depth <= nearest[pixel]
            shade = ambient + (1.0 - ambient) * n_z[front]
            image[pixel[front]] = colours[owner[front]] * shade[:, None]
    return _to_uint8(image.reshape(height, width, 3))


def _to_uint8(image: np.ndarray) -> np.ndarray:
    return np.rint(np.clip(image, 0.0, 1.0) * 255.0).astype(np.uint8)


def _fragments(camera, centres, radii, width, height):
    """(pixel index, surface depth, sphere index, n_z) of every covered pixel."""
    col, row, depth = camera.project(centres)
    r_px = camera.sprite_radius_px(centres, radii)
    on_screen = ((r_px > 0) & np.isfinite(col) & np.isfinite(row) & (depth > 0)
                 & (col + r_px > 0) & (col - r_px < width)
                 & (row + r_px > 0) & (row - r_px < height))
    candidates = np.nonzero(on_screen)[0]
    if len(candidates) == 0:
        return None
    half_box = np.ceil(r_px[candidates]).astype(np.int64)
    parts = []
    for half in np.unique(half_box):
        group = candidates[half_box == half]
        side = 2 * half + 1
        per_pass = max(1, _MAX_CANDIDATES_PER_PASS // (side * side))
        offsets = np.arange(-half, half + 1)
        for start in range(0, len(group), per_pass):
            members = group[start:start + per_pass]
            parts.append(_group_fragments(members, offsets, col, row, depth, r_px, radii,
                                          width, height))
    pixel = np.concatenate([p[0] for p in parts])
    if len(pixel) == 0:
        return None
    return (pixel, np.concatenate([p[1] for p in parts]),
            np.concatenate([p[2] for p in parts]), np.concatenate([p[3] for p in parts]))


def _group_fragments(members, offsets, col, row, depth, r_px, radii, width, height):
    # Pixel columns/rows of each sphere's bounding box: floor(centre) + offsets
    # covers every pixel whose centre can be within r_px <= half of the centre.
    cx, cy, r = col[members], row[members], r_px[members]
    ix = np.floor(cx).astype(np.int64)[:, None] + offsets
    iy = np.floor(cy).astype(np.int64)[:, None] + offsets
    dx2 = (ix + 0.5 - cx[:, None]) ** 2
    dy2 = (iy + 0.5 - cy[:, None]) ** 2
    rho2 = (dy2[:, :, None] + dx2[:, None, :]) / (r * r)[:, None, None]
    inside = ((rho2 < 1.0)
              & ((ix >= 0) & (ix < width))[:, None, :]
              & ((iy >= 0) & (iy < height))[:, :, None])
    k, yy, xx = np.nonzero(inside)
    n_z = np.sqrt(1.0 - rho2[k, yy, xx])
    pixel = iy[k, yy] * width + ix[k, xx]
    owner = members[k]
    surface_depth = depth[owner] - radii[owner] * n_z
    return pixel, surface_depth, owner, n_z
