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
* shading is GGUI's Lambertian model for the scene it is given: ambient
  light plus one point light at the eye, ``colour * (ambient + (1 - ambient)
  * max(N.L, 0))`` with the sprite's normal ``N = (u, v, n_z)`` in camera
  space (``u, v`` the offsets from the disc centre in radii) and ``L`` the
  direction from that surface point to the eye.

Work is vectorised per group of spheres with the same bounding-box size, so
the cost is a few numpy passes over the covered pixels, not a Python loop over
particles.
"""
from __future__ import annotations

import numpy as np

__all__ = ["rasterise_spheres", "NumpyBackend"]

# Bound on the candidate pixels processed in one numpy pass (a few arrays of this size).
_MAX_CANDIDATES_PER_PASS = 2_000_000


def rasterise_spheres(camera, centres, radii, colours, background, ambient=0.5) -> np.ndarray:
    """Draw shaded spheres; return an (H, W, 3) uint8 image.

    ``camera`` provides ``width``, ``height``, ``eye``, ``right``, ``up``,
    ``forward``, ``project(points) -> (col, row, depth)`` in continuous pixel
    coordinates (pixel ``i`` spans ``[i, i+1)``, rows from the top, depth
    growing away from the eye) and ``sprite_radius_px(points, radii)``.
    ``colours`` is (n, 3) in [0, 1].
    """
    width, height = int(camera.width), int(camera.height)
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    radii = np.asarray(radii, dtype=np.float64).reshape(-1)
    colours = np.asarray(colours, dtype=np.float64).reshape(-1, 3)
    image = np.empty((height * width, 3), dtype=np.uint8)
    image[:] = _to_uint8(np.asarray(background, dtype=np.float64))
    if len(centres):
        fragments = _fragments(camera, centres, radii, width, height)
        if fragments is not None:
            pixel, depth, owner, u, v, n_z = fragments
            nearest = np.full(height * width, np.inf)
            np.minimum.at(nearest, pixel, depth)
            front = np.nonzero(depth <= nearest[pixel])[0]
            pixel, owner = pixel[front], owner[front]
            diffuse = _eye_light(camera, centres, radii, owner, u[front], v[front], n_z[front])
            shade = ambient + (1.0 - ambient) * diffuse
            image[pixel] = _to_uint8(colours[owner] * shade[:, None])
    return image.reshape(height, width, 3)


def _eye_light(camera, centres, radii, owner, u, v, n_z):
    """max(N.L, 0) for a point light at the eye, in camera space (x right,
    y up, the eye at the origin looking down -z)."""
    from_eye = centres - camera.eye
    # Camera-space centres once per sphere, gathered per pixel afterwards.
    cx, cy, cz = from_eye @ camera.right, from_eye @ camera.up, -(from_eye @ camera.forward)
    r = radii[owner]
    sx = cx[owner] + u * r
    sy = cy[owner] + v * r
    sz = cz[owner] + n_z * r
    dot = -(sx * u + sy * v + sz * n_z) / np.sqrt(sx * sx + sy * sy + sz * sz)
    return np.maximum(dot, 0.0)


def _to_uint8(values: np.ndarray) -> np.ndarray:
    return (np.clip(values, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def _fragments(camera, centres, radii, width, height):
    """(pixel index, surface depth, sphere index, u, v, n_z) of every covered pixel."""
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
    return (pixel,) + tuple(np.concatenate([p[i] for p in parts]) for i in range(1, 6))


def _group_fragments(members, offsets, col, row, depth, r_px, radii, width, height):
    # Pixel columns/rows of each sphere's bounding box: floor(centre) + offsets
    # covers every pixel whose centre can be within r_px <= half of the centre.
    cx, cy, r = col[members], row[members], r_px[members]
    ix = np.floor(cx).astype(np.int64)[:, None] + offsets
    iy = np.floor(cy).astype(np.int64)[:, None] + offsets
    # Offsets of pixel centres from the disc centre in radii; v points up.
    u = ((ix + 0.5 - cx[:, None]) / r[:, None]).astype(np.float32)
    v = ((cy[:, None] - (iy + 0.5)) / r[:, None]).astype(np.float32)
    rho2 = v[:, :, None] ** 2 + u[:, None, :] ** 2
    inside = ((rho2 < 1.0)
              & ((ix >= 0) & (ix < width))[:, None, :]
              & ((iy >= 0) & (iy < height))[:, :, None])
    k, yy, xx = np.nonzero(inside)
    n_z = np.sqrt(1.0 - rho2[k, yy, xx])
    pixel = iy[k, yy] * width + ix[k, xx]
    owner = members[k]
    surface_depth = depth[owner] - radii[owner] * n_z
    return pixel, surface_depth, owner, u[k, xx], v[k, yy], n_z


class NumpyBackend:
    """The numpy backend of :class:`bladeseg.viz.renderer.FrameRenderer`."""

    name = "numpy"

    def __init__(self, width, height):
        self.width, self.height = int(width), int(height)

    def draw(self, camera, centres, radii, colours, background, ambient):
        return rasterise_spheres(camera, centres, radii, colours, background, ambient)

    def close(self):
        pass
