"""Where things land in a frame: the camera shared by both backends, the
overlay bands, the layout of the last frame, and the framing of the bed (the y
range shown, the side view's height, the side and perspective cameras)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bladeseg import kinds as K
from bladeseg.space import Box

__all__ = ["BED_HEADROOM", "Camera", "Layout", "overlay_bands", "fit_y_range", "side_view_height",
           "side_camera", "perspective_camera", "as_box"]

#: Default top of the frame: this many times the top of the highest bed sphere.
BED_HEADROOM = 1.3


class Camera:
    """Maps world points to continuous pixel coordinates, identically for both
    backends (pixel ``i`` spans ``[i, i+1)``; rows count from the top).

    ``orthographic``: ``pixels_per_m`` is the scale and ``target`` the world
    point at the image centre; ``eye`` sits far behind it (GGUI sizes its
    sphere sprites by the distance to the eye, so the eye is placed far enough
    away that sizes are true to well under 0.1 %). Perspective: vertical field
    of view ``fov_deg``.
    """

    def __init__(self, width, height, eye, target, *, orthographic, pixels_per_m=0.0,
                 fov_deg=30.0, depth_range=(1e-3, 1e3), up_hint=(0.0, 1.0, 0.0)):
        self.width, self.height = int(width), int(height)
        self.eye = np.asarray(eye, dtype=np.float64)
        self.target = np.asarray(target, dtype=np.float64)
        self.orthographic = bool(orthographic)
        self.pixels_per_m = float(pixels_per_m)
        self.fov_deg = float(fov_deg)
        self.depth_range = (float(depth_range[0]), float(depth_range[1]))
        forward = self.target - self.eye
        self.forward = forward / np.linalg.norm(forward)
        right = np.cross(self.forward, np.asarray(up_hint, dtype=np.float64))
        if np.linalg.norm(right) < 1e-9:      # looking straight along the up hint
            right = np.cross(self.forward, [0.0, 0.0, 1.0])
        self.right = right / np.linalg.norm(right)
        self.up = np.cross(self.right, self.forward)
        self.focal_px = 0.5 * self.height / math.tan(math.radians(self.fov_deg) / 2)
        self.eye_distance = float(np.linalg.norm(self.target - self.eye))

    def project(self, points):
        """(col, row, depth) of world points; depth is along the view axis."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        from_eye = p - self.eye
        depth = from_eye @ self.forward
        if self.orthographic:
            rel = p - self.target
            col = 0.5 * self.width + self.pixels_per_m * (rel @ self.right)
            row = 0.5 * self.height - self.pixels_per_m * (rel @ self.up)
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = np.where(depth > 0, 1.0 / depth, np.nan)
            col = 0.5 * self.width + self.focal_px * (from_eye @ self.right) * inv
            row = 0.5 * self.height - self.focal_px * (from_eye @ self.up) * inv
        return col, row, depth

    def sprite_radius_px(self, points, radii):
        """On-screen radius of spheres, as GGUI's particle shader computes it
        (from the distance to the eye, not the depth)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        distance = np.linalg.norm(p - self.eye, axis=1)
        r = np.asarray(radii, dtype=np.float64).reshape(-1)
        if self.orthographic:
            return self.pixels_per_m * r * (self.eye_distance / distance)
        return self.focal_px * r / distance

    def length_px(self, length, at=None):
        """Pixels spanned by a world length facing the camera (at ``at`` or the target)."""
        if self.orthographic:
            return self.pixels_per_m * length
        depth = (np.asarray(self.target if at is None else at) - self.eye) @ self.forward
        return self.focal_px * length / depth


@dataclass
class Layout:
    """Where things are in the last frame, in pixels; boxes are
    ``(left, top, right, bottom)`` with right/bottom exclusive.

    ``bed_box``: the bed (side: z in [0, L_z] by the y range shown;
    perspective: the bounding box of the projected domain). The others are the
    boxes actually painted by the overlays, ``None`` when not drawn.
    """
    width: int
    height: int
    font_px: int
    bed_box: tuple
    text_box: tuple | None = None
    scale_bar_box: tuple | None = None
    legend_box: tuple | None = None
    blade_marker_box: tuple | None = None
    bands: dict = field(default_factory=dict)


def overlay_bands(width, height):
    """Font size and the strips reserved for overlays, scaled with the frame
    (with its height, or its width for wide strips such as a side view sized
    by :func:`side_view_height`, never above 6 % of the height)."""
    font_px = max(9, int(round(min(max(0.032 * height, 0.018 * width), 0.06 * height))))
    pad = max(2, int(round(0.4 * font_px)))
    top = font_px + 3 * pad                  # one line of text
    marker = max(5, int(round(0.7 * font_px)))  # blade tick above / below the bed
    bottom = font_px + 3 * pad               # scale bar and legend
    side = 2 * pad
    area = (side, top + marker, width - side, height - bottom - marker)
    return dict(font_px=font_px, pad=pad, top=top, marker=marker, bottom=bottom,
                side=side, area=area)


def fit_y_range(position, radius, kind, box, headroom=None) -> tuple:
    """The y range a frame shows by default: from min(0, the lowest sphere
    bottom) to ``headroom`` (default :data:`BED_HEADROOM`) times the top of
    the highest bed (non-kinematic) sphere, at least two largest bed
    diameters above that top (room for the bump the blade raises), and at least the top of the kinematic ones (the whole box height would make a shallow bed a thin
    strip). Fix it for a movie (frames share one range; :mod:`bladeseg.viz.frames`
    takes it from the settled bed)."""
    headroom = BED_HEADROOM if headroom is None else float(headroom)
    box = as_box(box)
    position = np.asarray(position, dtype=np.float64).reshape(-1, 3)
    radius = np.asarray(radius, dtype=np.float64).reshape(-1)
    kind = np.asarray(kind).reshape(-1)
    if not len(position):
        return (0.0, box.ly)
    top = position[:, 1] + radius
    bed = kind < K.FIRST_KINEMATIC
    bed_top = float(top[bed].max() if bed.any() else top.max())
    largest = 2.0 * float(radius[bed].max() if bed.any() else radius.max())
    high = max(headroom * bed_top, bed_top + 2.0 * largest)
    high = max(high, float(top.max()) if not bed.any() else float(top[~bed].max(initial=0.0)))
    low = min(0.0, float((position[:, 1] - radius).min()))
    high = min(high, max(box.ly, float(top.max())))
    return (low, high) if high > low else (low, box.ly)


def side_view_height(width, box, y_range, *, even=True) -> int:
    """Frame height [px] at which a side view ``width`` px wide shows the bed
    (z over [0, L_z], y over ``y_range``) across its full width with the
    overlay bands above and below and no empty strips."""
    box = as_box(box)
    y_span = float(y_range[1]) - float(y_range[0])
    height = max(16, int(width) * 9 // 16)
    for _ in range(6):
        bands = overlay_bands(width, height)
        left, _, right, _ = bands["area"]
        needed = bands["top"] + bands["bottom"] + 2 * bands["marker"] + (right - left) * y_span / box.lz
        new = max(16, int(math.ceil(needed)) + 1)
        if even:
            new += new % 2
        if new == height:
            break
        height = new
    return height


def side_camera(width, height, box: Box, y_range, bands):
    left, top, right, bottom = bands["area"]
    z_span, y_span = box.lz, y_range[1] - y_range[0]
    scale = min((right - left) / z_span, (bottom - top) / y_span)
    bed_cx, bed_cy = 0.5 * (left + right), 0.5 * (top + bottom)
    # World point at the image centre such that the bed's centre lands at (bed_cx, bed_cy).
    z_t = 0.5 * z_span - (bed_cx - 0.5 * width) / scale
    y_t = 0.5 * (y_range[0] + y_range[1]) - (0.5 * height - bed_cy) / scale
    target = np.array([0.5 * box.lx, y_t, z_t])
    distance = 100.0 * max(box.lx, y_span, box.lz)
    eye = target - np.array([distance, 0.0, 0.0])
    margin = 2.0 * max(box.lx, y_span, box.lz)
    camera = Camera(width, height, eye, target, orthographic=True, pixels_per_m=scale,
                    depth_range=(distance - margin, distance + margin))
    bed_box = (bed_cx - 0.5 * scale * z_span, bed_cy - 0.5 * scale * y_span,
               bed_cx + 0.5 * scale * z_span, bed_cy + 0.5 * scale * y_span)
    return camera, bed_box


def _box_corners(box: Box, y_range):
    return np.array([[x, y, z] for x in (0.0, box.lx) for y in y_range for z in (0.0, box.lz)])


def perspective_camera(width, height, box: Box, y_range, bands, direction, fov_deg):
    """Camera looking along -direction that fits the domain's corners into the
    overlay-free area (a few fixed-point steps: projected size ~ 1/distance)."""
    corners = _box_corners(box, y_range)
    left, top, right, bottom = bands["area"]
    area_cx, area_cy = 0.5 * (left + right), 0.5 * (top + bottom)
    direction = np.asarray(direction, dtype=np.float64)
    direction = direction / np.linalg.norm(direction)
    target = corners.mean(axis=0)
    distance = 0.5 * np.linalg.norm(corners[-1] - corners[0]) / math.sin(math.radians(fov_deg) / 2)
    for _ in range(12):
        camera = Camera(width, height, target + distance * direction, target,
                        orthographic=False, fov_deg=fov_deg)
        col, row, _ = camera.project(corners)
        grow = max((col.max() - col.min()) / (right - left), (row.max() - row.min()) / (bottom - top))
        # Shift the target so the projected box centres in the area.
        shift_px = np.array([0.5 * (col.max() + col.min()) - area_cx,
                             0.5 * (row.max() + row.min()) - area_cy])
        target = target + (shift_px[0] * camera.right - shift_px[1] * camera.up) * distance / camera.focal_px
        distance *= grow
    camera = Camera(width, height, target + distance * direction, target, orthographic=False,
                    fov_deg=fov_deg, depth_range=(0.01 * distance, 10.0 * distance))
    col, row, _ = camera.project(corners)
    return camera, (float(col.min()), float(row.min()), float(col.max()), float(row.max()))



def as_box(box) -> Box:
    if isinstance(box, Box):
        return box
    values = np.asarray(box, dtype=np.float64).reshape(-1)
    if len(values) != 3:
        raise ValueError(f"box must be (L_x, L_y, L_z) or a Box, got {box!r}")
    return Box(*map(float, values))
