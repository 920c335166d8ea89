"""Frames of the blade-segregation bed: side view, perspective view, overlays.

Two backends draw the spheres and produce the same picture:

* ``"ggui"``: Taichi's GGUI (Vulkan) in an off-screen window. Headless
  machines need a software Vulkan driver (on Debian/Ubuntu
  ``apt-get install mesa-vulkan-drivers libvulkan1``).
* ``"numpy"``: a vectorised z-buffered disc rasteriser
  (:mod:`bladeseg.render_fallback`) that mimics GGUI's particle shader.

``backend="auto"`` tries GGUI once per process and falls back to numpy with a
message saying why. Both backends share the camera, the colours, the shading
and the overlay code (text, scale bar, legend and blade marker are composited
onto the image with Pillow, because GGUI draws no text into an off-screen
image), so a frame's layout does not depend on the backend.

Views (coordinates: x spanwise, y up, z streamwise; the blade moves +z):

* ``"side"``: orthographic projection along +x through the full width; the
  screen's horizontal axis is z (0 .. L_z, left to right) and its vertical
  axis y. Spheres are true to scale. Periodic images are drawn across z = 0
  and z = L_z, so the strip is seamless.
* ``"perspective"``: a 3/4 view from the x = 0 side, above the bed.

Typical use::

    renderer = FrameRenderer(1280, 720, mode="side")
    image = renderer.render(position, radius, kind, box,
                            overlays=dict(pass_number=3, time=12.9, y_cm_index=0.21))
    renderer.save("frame_0003.png", position, radius, kind, box)
    show(image)                       # inline in Jupyter

``python -m bladeseg.render --benchmark`` times both backends on a bed of
~14 500 spheres; ``python -m bladeseg.render SNAPSHOT.npz OUT.png`` renders a file.

Taichi 1.7.4 GGUI behaviours this module works around (checked against its
shaders and by the tests):

* destroying a second window after another one was destroyed segfaults, so
  the process keeps a single off-screen window, shared by all renderers;
* Dear ImGui writes ``imgui.ini`` into the working directory when a window is
  destroyed, so windows are destroyed from a scratch directory (on close(),
  garbage collection or exit);
* perspective sphere sprites come out ``width/height`` times too large, so
  their radii are scaled down before drawing (the sphere's depth bulge, used
  where spheres interpenetrate, is then that much flatter than the numpy
  backend's);
* orthographic sprites are sized from the camera's field of view and the eye
  distance, so the side view's eye sits far away with a matching fov;
* ``Window.show()`` crashes off-screen; frames are read with
  ``get_image_buffer_as_numpy`` only.
"""
from __future__ import annotations

import atexit
import contextlib
import math
import os
import shutil
import sys
import tempfile
import time
import weakref
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bladeseg import kinds as K
from bladeseg.particles import Box
from bladeseg.viz.raster import rasterise_spheres

# --- look -------------------------------------------------------------------

#: Sphere colours by kind code (RGB in [0, 1]), as in the study: large blue,
#: small gold; the kinematic blade red and the bottom wall grey.
SPECIES_RGB = {
    K.SMALL: (0.96, 0.72, 0.10),
    K.LARGE: (0.13, 0.35, 0.85),
    K.WALL: (0.55, 0.55, 0.55),
    K.BLADE: (0.86, 0.08, 0.08),
}
BACKGROUND_RGB = (1.0, 1.0, 1.0)
#: Default top of the frame: this many times the top of the highest bed sphere.
BED_HEADROOM = 1.3
#: Share of ambient light: a sphere's centre shows its exact colour and its
#: rim darkens to this fraction of it (the rest comes from a light at the eye).
AMBIENT = 0.5
TEXT_RGB = (25, 25, 25)
MARKER_RGB = (180, 20, 20)

MODES = ("side", "perspective")
COLOR_BY = ("species", "speed", "displacement")
BACKENDS = ("auto", "ggui", "numpy")
OVERLAY_KEYS = ("pass_number", "time", "y_cm_index", "blade_z", "label")
DEFAULT_COLORMAPS = {"speed": "viridis", "displacement": "coolwarm"}

VULKAN_HINT = ("GGUI needs Vulkan; on Debian/Ubuntu install a (software) driver with "
               "`apt-get install mesa-vulkan-drivers libvulkan1`")


# --- camera -----------------------------------------------------------------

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


# --- layout -----------------------------------------------------------------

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


def _bands(width, height):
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
    strip). Fix it for a movie (frames share one range; :mod:`bladeseg.frames`
    takes it from the settled bed)."""
    headroom = BED_HEADROOM if headroom is None else float(headroom)
    box = _as_box(box)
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
    box = _as_box(box)
    y_span = float(y_range[1]) - float(y_range[0])
    height = max(16, int(width) * 9 // 16)
    for _ in range(6):
        bands = _bands(width, height)
        left, _, right, _ = bands["area"]
        needed = bands["top"] + bands["bottom"] + 2 * bands["marker"] + (right - left) * y_span / box.lz
        new = max(16, int(math.ceil(needed)) + 1)
        if even:
            new += new % 2
        if new == height:
            break
        height = new
    return height


def _side_camera(width, height, box: Box, y_range, bands):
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


def _perspective_camera(width, height, box: Box, y_range, bands, direction, fov_deg):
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


# --- colours ----------------------------------------------------------------

def _colormap(name):
    import matplotlib
    return matplotlib.colormaps[name]


def particle_colours(kind, color_by="species", velocity=None, displacement=None,
                     color_range=None, colormap=None):
    """(n, 3) RGB in [0, 1] and the legend that explains it.

    Kinematic spheres (wall, blade) keep their species colours in every mode,
    so the blade stays visible in speed and displacement maps.
    ``displacement``: (n,) vertical displacement or (n, 3) (its y is used).
    ``color_range``: (low, high) of the map; None picks it from the data
    (speed: 0 to the 99th percentile; displacement: symmetric, 99th
    percentile of |dy|). Fix it for movies so colours mean the same each frame.
    """
    kind = np.asarray(kind, dtype=np.int32)
    palette = np.array([SPECIES_RGB[c] for c in range(K.N_KINDS)])
    colours = palette[kind]
    if color_by == "species":
        present = [c for c in (K.LARGE, K.SMALL, K.BLADE, K.WALL) if np.any(kind == c)]
        return colours, dict(kind="species", entries=[(K.NAMES[c], SPECIES_RGB[c]) for c in present])
    bed = kind < K.FIRST_KINEMATIC
    if color_by == "speed":
        if velocity is None:
            raise ValueError("color_by='speed' needs velocity (n, 3)")
        values = np.linalg.norm(np.asarray(velocity, dtype=np.float64).reshape(-1, 3), axis=1)
        default = (0.0, float(np.percentile(values[bed], 99)) if bed.any() else 1.0)
        title, unit, factor = "speed", "m/s", 1.0
    elif color_by == "displacement":
        if displacement is None:
            raise ValueError("color_by='displacement' needs displacement ((n,) vertical or (n, 3))")
        d = np.asarray(displacement, dtype=np.float64)
        values = d[:, 1] if d.ndim == 2 else d.reshape(-1)
        top = float(np.percentile(np.abs(values[bed]), 99)) if bed.any() else 1.0
        default = (-top, top)
        title, unit, factor = "vertical displacement", "mm", 1e3
    else:
        raise ValueError(f"unknown color_by {color_by!r}; one of {COLOR_BY}")
    if len(values) != len(kind):
        raise ValueError(f"{color_by} values have {len(values)} entries for {len(kind)} particles")
    low, high = default if color_range is None else map(float, color_range)
    if not high > low:
        high = low + 1e-12
    cmap = _colormap(colormap or DEFAULT_COLORMAPS[color_by])
    mapped = cmap(np.clip((values - low) / (high - low), 0.0, 1.0))[:, :3]
    colours = np.where(bed[:, None], mapped, colours)
    return colours, dict(kind="colorbar", title=title, cmap=cmap,
                         low=f"{low * factor:.3g}", high=f"{high * factor:.3g} {unit}")


# --- GGUI backend -----------------------------------------------------------

_ggui_failure: str | None = None     # why GGUI could not start, once known
_fallback_announced = False
_live_ggui = weakref.WeakSet()
_exit_hook_registered = False


@contextlib.contextmanager
def _taichi_log_level(level):
    """Temporarily change Taichi's log level (its own GGUI kernels warn about
    f64 -> f32 narrowing when the runtime's default float is f64)."""
    import taichi as ti
    levels = ("trace", "debug", "info", "warn", "error", "critical")
    previous = next((lv for lv in levels if ti._logging.is_logging_effective(lv)), "info")
    ti.set_logging_level(level)
    try:
        yield
    finally:
        ti.set_logging_level(previous)


@contextlib.contextmanager
def _inside_scratch_dir():
    """Dear ImGui writes ``imgui.ini`` into the working directory when a GGUI
    window is destroyed; destroy windows from a throw-away directory."""
    scratch = tempfile.mkdtemp(prefix="bladeseg-ggui-")
    here = os.getcwd()
    os.chdir(scratch)
    try:
        yield
    finally:
        os.chdir(here)
        shutil.rmtree(scratch, ignore_errors=True)


class _WindowPool:
    """The process's one off-screen GGUI window, shared by all GGUI renderers.

    Taichi 1.7.4 segfaults when a second window is destroyed while another
    has been destroyed before it with both alive, so at most one window ever
    exists: renderers of the same size share it, and a renderer of another
    size replaces it (costing a window creation, ~0.3 s, at each switch).
    """

    def __init__(self):
        self.window = None
        self.size = None
        self.canvas = None
        self.scene = None
        self.users = 0

    def get(self, size):
        size = (int(size[0]), int(size[1]))
        if self.window is None or self.size != size:
            self.destroy()
            import taichi as ti
            with _taichi_log_level("error"):
                self.window = ti.ui.Window("bladeseg", size, vsync=False, show_window=False)
            self.size = size
            self.canvas = self.window.get_canvas()
            self.scene = self.window.get_scene()
        return self

    def release(self):
        self.users -= 1
        if self.users <= 0:
            self.users = 0
            self.destroy()

    def destroy(self):
        if self.window is not None:
            window, self.window, self.canvas, self.scene, self.size = self.window, None, None, None, None
            with _inside_scratch_dir():
                window.destroy()


_windows = _WindowPool()


def _close_all_ggui():
    for backend in list(_live_ggui):
        backend.close()
    _windows.destroy()


class GGUIBackend:
    """Draws with GGUI in the shared off-screen window; keeps Taichi fields
    sized for the largest particle count seen (grown by powers of two)."""

    name = "ggui"

    def __init__(self, width, height):
        global _exit_hook_registered
        from bladeseg import runtime
        runtime.ensure_init()
        import taichi as ti
        self._ti = ti
        self.width, self.height = int(width), int(height)
        _windows.get((self.width, self.height))      # raises where Vulkan is missing
        _windows.users += 1
        self.ggui_camera = ti.ui.Camera()
        self.capacity = 0
        # Released by close(), by garbage collection or at exit, whichever is first.
        self._resources = {}
        self._finalizer = weakref.finalize(self, GGUIBackend._release, self._resources)
        _live_ggui.add(self)
        if not _exit_hook_registered:
            # Registered after Taichi's own exit hooks, so it runs before them.
            atexit.register(_close_all_ggui)
            _exit_hook_registered = True

    @staticmethod
    def _release(resources):
        tree = resources.pop("tree", None)
        if tree is not None:
            tree.destroy()
        _windows.release()

    @property
    def window(self):
        """The GGUI window this backend draws into (shared; see _WindowPool)."""
        return _windows.get((self.width, self.height)).window

    def close(self):
        self._finalizer()
        self.capacity = 0

    def _ensure_capacity(self, n):
        if n <= self.capacity:
            return
        ti = self._ti
        capacity = max(1024, 1 << (int(n) - 1).bit_length())
        old_tree = self._resources.pop("tree", None)
        if old_tree is not None:
            old_tree.destroy()
        builder = ti.FieldsBuilder()
        self.centres = ti.Vector.field(3, ti.f32)
        self.radii = ti.field(ti.f32)
        self.colours = ti.Vector.field(3, ti.f32)
        builder.dense(ti.i, capacity).place(self.centres, self.radii, self.colours)
        self._resources["tree"] = builder.finalize()
        self.capacity = capacity
        self._host_centres = np.zeros((capacity, 3), np.float32)
        self._host_radii = np.zeros(capacity, np.float32)
        self._host_colours = np.zeros((capacity, 3), np.float32)

    def _set_camera(self, camera: Camera):
        ti, cam = self._ti, self.ggui_camera
        if camera.orthographic:
            cam.projection_mode(ti.ui.ProjectionMode.Orthogonal)
            half_w = 0.5 * camera.width / camera.pixels_per_m
            half_h = 0.5 * camera.height / camera.pixels_per_m
            # Taichi's orthographic matrix flips y relative to its perspective
            # one unless top < bottom; this keeps both modes upright.
            cam.left(-half_w)
            cam.right(half_w)
            cam.top(-half_h)
            cam.bottom(half_h)
            # The particle shader sizes sprites by radius / (tan(fov/2) * distance)
            # in units of the horizontal half-extent: match it to the ortho box.
            cam.fov(2.0 * math.degrees(math.atan(half_w / camera.eye_distance)))
        else:
            cam.projection_mode(ti.ui.ProjectionMode.Perspective)
            cam.fov(camera.fov_deg)
        cam.z_near(camera.depth_range[0])
        cam.z_far(camera.depth_range[1])
        cam.position(*camera.eye)
        cam.lookat(*camera.target)
        cam.up(*camera.up)

    def draw(self, camera: Camera, centres, radii, colours, background, ambient):
        if not self._finalizer.alive:
            raise RuntimeError("this renderer was closed")
        n = len(centres)
        pool = _windows.get((self.width, self.height))
        canvas, scene = pool.canvas, pool.scene
        self._set_camera(camera)
        canvas.set_background_color(tuple(float(c) for c in background))
        scene.set_camera(self.ggui_camera)
        scene.ambient_light((ambient,) * 3)
        scene.point_light(tuple(camera.eye), (1.0 - ambient,) * 3)
        if n:
            self._ensure_capacity(n)
            sprite_radii = np.asarray(radii, dtype=np.float64)
            if not camera.orthographic:
                # Taichi 1.7's perspective sprites come out width/height too large.
                sprite_radii = sprite_radii * (camera.height / camera.width)
            self._host_centres[:n] = centres
            self._host_radii[:n] = sprite_radii
            self._host_radii[n:] = 0.0
            self._host_colours[:n] = colours
            self.centres.from_numpy(self._host_centres)
            self.radii.from_numpy(self._host_radii)
            self.colours.from_numpy(self._host_colours)
            with _taichi_log_level("error"):
                scene.particles(self.centres, radius=0.0, per_vertex_color=self.colours,
                                per_vertex_radius=self.radii, index_count=n)
        canvas.scene(scene)
        # Window buffer is (width, height, 4) with row 0 at the bottom.
        raw = pool.window.get_image_buffer_as_numpy()
        image = np.empty((self.height, self.width, 3), np.float32)
        image[...] = np.transpose(raw[:, ::-1, :3], (1, 0, 2))
        # Values are already in [0, 1] (an 8-bit UNORM target read back as floats).
        image *= 255.0
        image += 0.5
        return image.astype(np.uint8)


class NumpyBackend:
    name = "numpy"

    def __init__(self, width, height):
        self.width, self.height = int(width), int(height)

    def draw(self, camera, centres, radii, colours, background, ambient):
        return rasterise_spheres(camera, centres, radii, colours, background, ambient)

    def close(self):
        pass


def ggui_unavailable_reason(width=64, height=36) -> str | None:
    """None when a GGUI window can be opened here, otherwise why not (tried once)."""
    global _ggui_failure
    if _ggui_failure is None and _windows.window is not None:
        _ggui_failure = ""
    if _ggui_failure is None:
        try:
            GGUIBackend(width, height).close()
            _ggui_failure = ""
        except Exception as error:  # Taichi raises RuntimeError without Vulkan
            _ggui_failure = f"{type(error).__name__}: {error}" or "unknown error"
    return _ggui_failure or None


def _make_backend(choice, width, height):
    global _fallback_announced, _ggui_failure
    if choice == "numpy":
        return NumpyBackend(width, height)
    if _ggui_failure:
        reason = _ggui_failure
    else:
        try:
            backend = GGUIBackend(width, height)
            _ggui_failure = ""
            return backend
        except Exception as error:
            reason = _ggui_failure = f"{type(error).__name__}: {error}"
    if choice == "ggui":
        raise RuntimeError(f"GGUI backend unavailable ({reason}). {VULKAN_HINT}.")
    if not _fallback_announced:
        print(f"bladeseg.render: GGUI is unavailable ({reason}); using the numpy "
              f"renderer instead (equivalent frames). {VULKAN_HINT}.", file=sys.stderr)
        _fallback_announced = True
    return NumpyBackend(width, height)


# --- overlays ---------------------------------------------------------------

_fonts = {}


def _font(size):
    if size not in _fonts:
        from PIL import ImageFont
        try:
            from matplotlib import font_manager
            path = font_manager.findfont(font_manager.FontProperties(family="DejaVu Sans"),
                                         fallback_to_default=True)
            _fonts[size] = ImageFont.truetype(path, size)
        except Exception:  # no matplotlib font: Pillow's built-in one
            _fonts[size] = ImageFont.load_default(size=size)
    return _fonts[size]


def _int_box(box):
    left, top, right, bottom = box
    return (int(math.floor(left)), int(math.floor(top)), int(math.ceil(right)), int(math.ceil(bottom)))


def overlay_text(overlays: dict) -> str:
    """The status line: label, pass number, simulated time, Y_CM."""
    parts = []
    if overlays.get("label"):
        parts.append(str(overlays["label"]))
    if overlays.get("pass_number") is not None:
        parts.append(f"pass {int(overlays['pass_number'])}")
    if overlays.get("time") is not None:
        parts.append(f"t = {float(overlays['time']):.2f} s")
    if overlays.get("y_cm_index") is not None:
        parts.append(f"Y_CM = {float(overlays['y_cm_index']):.3f}")
    return "   ".join(parts)


def _scale_bar_label(length):
    mm = length * 1e3
    return f"{mm:g} mm" if mm < 1000 else f"{length:g} m"


def _draw_overlays(image, layout: Layout, camera: Camera, bands, text, legend, scale_bar_m,
                   blade_tip):
    """Paint the status text (top left), scale bar (bottom left), legend
    (bottom right) and blade marker (above the bed at the blade) in place."""
    from PIL import Image, ImageDraw
    canvas = Image.fromarray(image)
    draw = ImageDraw.Draw(canvas)
    font = _font(layout.font_px)
    pad, width, height = bands["pad"], layout.width, layout.height
    line_y = bands["top"] // 2                      # text centre line of the top band
    base_y = height - bands["bottom"] // 2          # centre line of the bottom band

    if text:
        draw.text((bands["side"], line_y), text, fill=TEXT_RGB, font=font, anchor="lm")
        layout.text_box = draw.textbbox((bands["side"], line_y), text, font=font, anchor="lm")

    if scale_bar_m:
        length_px = max(1, int(round(camera.length_px(scale_bar_m))))
        thick = max(2, layout.font_px // 6)
        x0 = int(round(max(bands["side"], layout.bed_box[0]))) if camera.orthographic else bands["side"]
        draw.rectangle((x0, base_y - thick // 2, x0 + length_px - 1, base_y + (thick - 1) // 2), fill=(0, 0, 0))
        tick = max(3, layout.font_px // 3)
        for x in (x0, x0 + length_px - 1):
            draw.rectangle((x, base_y - tick, x + thick // 2, base_y + tick), fill=(0, 0, 0))
        label_box = draw.textbbox((x0 + length_px + pad, base_y), _scale_bar_label(scale_bar_m),
                                  font=font, anchor="lm")
        draw.text((x0 + length_px + pad, base_y), _scale_bar_label(scale_bar_m), fill=TEXT_RGB,
                  font=font, anchor="lm")
        layout.scale_bar_box = (x0, min(base_y - tick, label_box[1]), label_box[2] + 1,
                                max(base_y + tick + 1, label_box[3]))

    if legend:
        layout.legend_box = _draw_legend(draw, font, legend, width - bands["side"], base_y,
                                         layout.font_px, pad)

    if blade_tip is not None:
        tip_x, tip_y = blade_tip
        size = bands["marker"]
        if -size <= tip_x <= width + size:
            triangle = [(tip_x - 0.6 * size, tip_y - size), (tip_x + 0.6 * size, tip_y - size),
                        (tip_x, tip_y)]
            draw.polygon(triangle, fill=MARKER_RGB)
            marker = (tip_x - 0.6 * size, tip_y - size, tip_x + 0.6 * size, tip_y + 1)
            if camera.orthographic:
                # A matching tick under the bed: the blade's column, top and bottom.
                bottom = layout.bed_box[3]
                line_w = max(2, size // 3)
                draw.rectangle((tip_x - line_w / 2, bottom + 1, tip_x + line_w / 2, bottom + size),
                               fill=MARKER_RGB)
                marker = (marker[0], marker[1], marker[2], bottom + size + 1)
            layout.blade_marker_box = _int_box(marker)
    image[...] = np.asarray(canvas)


def _draw_legend(draw, font, legend, right_x, centre_y, font_px, pad):
    """Right-aligned legend ending at right_x; returns its box."""
    if legend["kind"] == "species":
        items = []
        for name, rgb in legend["entries"]:
            items.append((name, tuple(int(round(255 * c)) for c in rgb)))
        # Lay out from the right: [swatch name]  [swatch name] ...
        widths = [font_px + pad // 2 + int(draw.textlength(name, font=font)) for name, _ in items]
        total = sum(widths) + 2 * pad * (len(items) - 1)
        x = right_x - total
        left = x
        for (name, rgb), w in zip(items, widths):
            r = font_px // 2 - 1
            cx = x + font_px // 2
            draw.ellipse((cx - r, centre_y - r, cx + r, centre_y + r), fill=rgb)
            draw.text((x + font_px + pad // 2, centre_y), name, fill=TEXT_RGB, font=font, anchor="lm")
            x += w + 2 * pad
        return _int_box((left, centre_y - font_px // 2 - 1, right_x, centre_y + font_px // 2 + 2))
    # Colour bar: "title low [gradient] high".
    bar_w = 6 * font_px
    high_w = int(draw.textlength(legend["high"], font=font))
    low_w = int(draw.textlength(legend["low"], font=font))
    title = legend["title"]
    title_w = int(draw.textlength(title, font=font))
    x_high = right_x - high_w
    x_bar1 = x_high - pad
    x_bar0 = x_bar1 - bar_w
    x_low = x_bar0 - pad - low_w
    x_title = x_low - 2 * pad - title_w
    half_h = max(3, font_px // 2 - 1)
    gradient = legend["cmap"](np.linspace(0.0, 1.0, bar_w))[:, :3]
    for i, rgb in enumerate(gradient):
        draw.line((x_bar0 + i, centre_y - half_h, x_bar0 + i, centre_y + half_h),
                  fill=tuple(int(round(255 * c)) for c in rgb))
    for x, words in ((x_title, title), (x_low, legend["low"]), (x_high, legend["high"])):
        draw.text((x, centre_y), words, fill=TEXT_RGB, font=font, anchor="lm")
    return _int_box((x_title, centre_y - font_px // 2 - 1, right_x, centre_y + font_px // 2 + 2))


# --- the renderer -----------------------------------------------------------

@dataclass
class FrameTiming:
    """Wall-clock seconds per rendered frame (drawing, read-back and overlays).
    The first frame includes window creation and kernel compilation, so
    ``seconds_per_frame`` averages the frames after it when there are any."""
    frames: int = 0
    first_s: float = 0.0
    last_s: float = 0.0
    total_s: float = 0.0

    def add(self, seconds):
        if self.frames == 0:
            self.first_s = seconds
        self.frames += 1
        self.last_s = seconds
        self.total_s += seconds

    @property
    def seconds_per_frame(self) -> float:
        if self.frames > 1:
            return (self.total_s - self.first_s) / (self.frames - 1)
        return self.first_s


def _as_box(box) -> Box:
    if isinstance(box, Box):
        return box
    values = np.asarray(box, dtype=np.float64).reshape(-1)
    if len(values) != 3:
        raise ValueError(f"box must be (L_x, L_y, L_z) or a Box, got {box!r}")
    return Box(*map(float, values))


def _circular_mean(z, period):
    angle = 2.0 * np.pi * np.asarray(z) / period
    mean = np.arctan2(np.sin(angle).mean(), np.cos(angle).mean())
    return float((mean / (2.0 * np.pi) * period) % period)


class FrameRenderer:
    """Renders bed snapshots to (height, width, 3) uint8 RGB images.

    Parameters
    ----------
    width, height: frame size in pixels.
    mode: ``"side"`` (orthographic along x, z horizontal) or ``"perspective"``.
    color_by: ``"species"``, ``"speed"`` (needs ``velocity``) or
        ``"displacement"`` (vertical; needs ``displacement``).
    backend: ``"auto"`` (GGUI, else numpy with a message), ``"ggui"`` (raise
        when unavailable) or ``"numpy"``.
    color_range, colormap: for speed/displacement maps (see :func:`particle_colours`).
    y_range: (low, high) of y shown; default (per frame) :func:`fit_y_range`:
        from min(0, lowest sphere bottom) to 1.3 x the top of the highest
        bed sphere, so a shallow bed fills the frame's width.
    scale_bar: its length in metres (default 10 mm); None for none.
    legend, blade_marker: draw the colour legend / blade position marker.
    periodic_images: side view: also draw spheres' images across z = 0, L_z.
    view_direction, fov_deg: perspective camera: direction from the bed
        centre to the eye, vertical field of view.
    background: RGB in [0, 1].

    The GGUI backend needs the Taichi runtime and starts the default one
    through :func:`bladeseg.runtime.ensure_init` when none is running; the
    numpy backend does not use Taichi. ``timing`` holds seconds per frame;
    ``layout`` and ``camera`` describe the last frame (see :meth:`project`).
    """

    def __init__(self, width=1280, height=720, mode="side", color_by="species", backend="auto",
                 *, color_range=None, colormap=None, y_range=None, scale_bar=0.01, legend=True,
                 blade_marker=True, periodic_images=True, view_direction=(-0.85, 0.5, -0.35),
                 fov_deg=30.0, background=BACKGROUND_RGB):
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; one of {MODES}")
        if color_by not in COLOR_BY:
            raise ValueError(f"unknown color_by {color_by!r}; one of {COLOR_BY}")
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; one of {BACKENDS}")
        if int(width) < 16 or int(height) < 16:
            raise ValueError("frames must be at least 16 x 16 pixels")
        self.width, self.height = int(width), int(height)
        self.mode, self.color_by = mode, color_by
        self.color_range, self.colormap = color_range, colormap
        self.y_range = None if y_range is None else (float(y_range[0]), float(y_range[1]))
        self.scale_bar = scale_bar
        self.legend, self.blade_marker = legend, blade_marker
        self.periodic_images = periodic_images
        self.view_direction, self.fov_deg = view_direction, float(fov_deg)
        self.background = tuple(float(c) for c in background)
        self._backend = _make_backend(backend, self.width, self.height)
        self.timing = FrameTiming()
        self.layout: Layout | None = None
        self.camera: Camera | None = None

    @property
    def backend(self) -> str:
        """The backend in use: ``"ggui"`` or ``"numpy"``."""
        return self._backend.name

    def close(self):
        """Release the GGUI window (also done at exit)."""
        self._backend.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- public --------------------------------------------------------------

    def render(self, position, radius, kind, box, overlays=None, velocity=None,
               displacement=None) -> np.ndarray:
        """One frame as an (height, width, 3) uint8 array.

        ``position`` (n, 3) [m], ``radius`` (n,) [m], ``kind`` (n,) codes of
        :mod:`bladeseg.kinds`; ``box`` (L_x, L_y, L_z) or a Box. ``overlays``:
        any of ``pass_number``, ``time`` [s], ``y_cm_index`` (Y_CM), ``blade_z``
        [m] (default: the blade spheres' mean z) and ``label`` (free text).
        """
        start = time.perf_counter()
        box = _as_box(box)
        position = np.asarray(position, dtype=np.float64).reshape(-1, 3)
        n = len(position)
        radius = np.asarray(radius, dtype=np.float64).reshape(-1)
        kind = np.asarray(kind).astype(np.int32).reshape(-1)
        if len(radius) != n or len(kind) != n:
            raise ValueError(f"position has {n} rows but radius {len(radius)} and kind {len(kind)}")
        if n and (kind.min() < 0 or kind.max() >= K.N_KINDS):
            raise ValueError(f"kind codes must be in 0..{K.N_KINDS - 1}")
        overlays = dict(overlays or {})
        unknown = set(overlays) - set(OVERLAY_KEYS)
        if unknown:
            raise ValueError(f"unknown overlay keys {sorted(unknown)}; known: {OVERLAY_KEYS}")
        colours, legend = particle_colours(kind, self.color_by, velocity, displacement,
                                           self.color_range, self.colormap)
        wrapped = position.copy()
        wrapped[:, 0] %= box.lx
        wrapped[:, 2] %= box.lz

        y_range = self.y_range or fit_y_range(wrapped, radius, kind, box)
        if not y_range[1] > y_range[0]:
            raise ValueError(f"empty y range {y_range}")
        bands = _bands(self.width, self.height)
        if self.mode == "side":
            camera, bed_box = _side_camera(self.width, self.height, box, y_range, bands)
        else:
            camera, bed_box = _perspective_camera(self.width, self.height, box, y_range, bands,
                                                  self.view_direction, self.fov_deg)
        centres, radii, draw_colours = wrapped, radius, colours
        if self.mode == "side" and self.periodic_images and n:
            centres, radii, draw_colours = _with_z_images(wrapped, radius, colours, box.lz)

        image = self._backend.draw(camera, centres, radii, draw_colours, self.background, AMBIENT)
        if self.mode == "side":
            _clear_outside_columns(image, bed_box, self.background)

        layout = Layout(self.width, self.height, bands["font_px"], bed_box, bands=bands)
        blade_tip = self._blade_tip(overlays, wrapped, radius, kind, box, camera, bed_box, y_range)
        _draw_overlays(image, layout, camera, bands, overlay_text(overlays),
                       legend if self.legend else None, self.scale_bar, blade_tip)
        self.layout, self.camera = layout, camera
        self.timing.add(time.perf_counter() - start)
        return image

    def save(self, path, position, radius, kind, box, **kwargs) -> Path:
        """Render and write a PNG (or any format imageio infers from ``path``)."""
        import imageio.v3 as iio
        image = self.render(position, radius, kind, box, **kwargs)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        iio.imwrite(path, image)
        return path

    def project(self, points):
        """Pixel (col, row) of world points in the last frame (positions are not
        wrapped here). Pixel ``(c, r)`` contains points with floor(col) == c."""
        if self.camera is None:
            raise RuntimeError("render a frame first")
        col, row, _ = self.camera.project(points)
        return np.stack([col, row], axis=1)

    # -- helpers -------------------------------------------------------------

    def _blade_tip(self, overlays, position, radius, kind, box, camera, bed_box, y_range):
        if not self.blade_marker:
            return None
        blade = kind == K.BLADE
        if overlays.get("blade_z") is not None:
            blade_z = float(overlays["blade_z"]) % box.lz
        elif blade.any():
            blade_z = _circular_mean(position[blade, 2], box.lz)
        else:
            return None
        if camera.orthographic:
            col, _, _ = camera.project([[0.5 * box.lx, y_range[1], blade_z]])
            return float(col[0]), float(bed_box[1]) - 1.0
        # Above the domain's top at mid-width, where it does not hide the bed.
        col, row, _ = camera.project([[0.5 * box.lx, y_range[1], blade_z]])
        return float(col[0]), float(row[0])


def _with_z_images(position, radius, colours, lz):
    """Add copies shifted by -+L_z of spheres that cross z = L_z or z = 0."""
    near_end = position[:, 2] + radius > lz
    near_start = position[:, 2] - radius < 0.0
    if not (near_end.any() or near_start.any()):
        return position, radius, colours
    shifted_back = position[near_end] - np.array([0.0, 0.0, lz])
    shifted_fwd = position[near_start] + np.array([0.0, 0.0, lz])
    return (np.concatenate([position, shifted_back, shifted_fwd]),
            np.concatenate([radius, radius[near_end], radius[near_start]]),
            np.concatenate([colours, colours[near_end], colours[near_start]]))


def _clear_outside_columns(image, bed_box, background):
    """Side view: keep only z in [0, L_z] (periodic images poke past the ends)."""
    width = image.shape[1]
    centres = np.arange(width) + 0.5
    outside = (centres < bed_box[0]) | (centres >= bed_box[2])
    image[:, outside] = np.rint(np.asarray(background) * 255).astype(np.uint8)


# --- notebooks, files -------------------------------------------------------

def png_bytes(image) -> bytes:
    import imageio.v3 as iio
    return iio.imwrite("<bytes>", np.asarray(image), extension=".png")


def show(frame):
    """Display a frame inline in Jupyter/IPython. ``frame``: an image array, a
    PNG path or PNG bytes. Without IPython, says so and returns the PNG bytes."""
    if isinstance(frame, (str, os.PathLike)):
        data = Path(frame).read_bytes()
    elif isinstance(frame, (bytes, bytearray)):
        data = bytes(frame)
    else:
        data = png_bytes(frame)
    try:
        from IPython.display import Image, display
    except ImportError:
        print("bladeseg.render.show: IPython is not installed, nothing displayed; "
              "write the frame with FrameRenderer.save instead.", file=sys.stderr)
        return data
    display(Image(data=data, format="png"))
    return None


def render_snapshot_file(npz_path, out_png=None, renderer: FrameRenderer | None = None,
                         **renderer_kwargs) -> np.ndarray:
    """Render an ``.npz`` snapshot (keys ``position``, ``radius``, ``kind``;
    optional ``velocity``, ``displacement``, ``box`` (3,), ``pass_number``,
    ``time``, ``segregation_index``, ``blade_z``) and optionally write a PNG.

    Pass ``renderer`` to reuse one across many snapshots (one window, fields
    allocated once); otherwise one is made from ``renderer_kwargs`` and closed.
    Without ``box``, the extent of the spheres (max of position + radius) is used.
    """
    with np.load(npz_path) as data:
        arrays = {key: data[key] for key in data.files}
    for key in ("position", "radius", "kind"):
        if key not in arrays:
            raise KeyError(f"{npz_path}: snapshot has no {key!r} array")
    position, radius = arrays["position"].reshape(-1, 3), arrays["radius"].reshape(-1)
    if "box" in arrays:
        box = tuple(np.asarray(arrays["box"], dtype=np.float64).reshape(3))
    else:
        box = tuple(np.max(position + radius[:, None], axis=0))
    overlays = {}
    for key, name in (("pass_number", "pass_number"), ("time", "time"),
                      ("segregation_index", "y_cm_index"), ("blade_z", "blade_z")):
        if key in arrays:
            overlays[name] = arrays[key].item()
    own = renderer is None
    if own:
        renderer = FrameRenderer(**renderer_kwargs)
    try:
        image = renderer.render(position, radius, arrays["kind"], box, overlays=overlays,
                                velocity=arrays.get("velocity"), displacement=arrays.get("displacement"))
    finally:
        if own:
            renderer.close()
    if out_png is not None:
        import imageio.v3 as iio
        Path(out_png).parent.mkdir(parents=True, exist_ok=True)
        iio.imwrite(out_png, image)
    return image


# --- a plausible bed, for demos and timing ----------------------------------

def plausible_bed(n_total=14_500, box=(0.048, 0.06, 0.43), d_large=8e-3, d_small=4e-3,
                  d_wall=2.2e-3, blade_z=0.1, seed=0) -> dict:
    """A random bed that looks like the study's (not a packed DEM state):
    a wall lattice of d_w spheres, a blade one sphere thick at ``blade_z``,
    and equal volumes of large and small spheres (+-10 % polydisperse)
    scattered over the settled depth, large ones biased upwards."""
    rng = np.random.default_rng(seed)
    lx, ly, lz = box
    nx, nz = max(1, round(lx / d_wall)), max(1, round(lz / d_wall))
    gx, gz = np.meshgrid((np.arange(nx) + 0.5) * lx / nx, (np.arange(nz) + 0.5) * lz / nz, indexing="ij")
    wall = np.stack([gx.ravel(), np.full(gx.size, 0.5 * d_wall), gz.ravel()], axis=1)
    n_bed_guess = n_total - len(wall)
    # Equal volumes: N_S d_S^3 = N_L d_L^3.
    ratio = (d_large / d_small) ** 3
    n_large = int(round(n_bed_guess / (1 + ratio)))
    volume = n_large * np.pi / 6 * d_large ** 3 * 2
    depth = volume / (0.62 * lx * lz)
    blade_rows = max(1, int(math.ceil(depth / 2.5 / d_wall)))
    bx, by = np.meshgrid((np.arange(nx) + 0.5) * lx / nx, d_wall * (1.5 + np.arange(blade_rows)), indexing="ij")
    blade = np.stack([bx.ravel(), by.ravel(), np.full(bx.size, blade_z)], axis=1)
    n_small = n_total - len(wall) - len(blade) - n_large
    d = np.concatenate([d_large * rng.uniform(0.9, 1.1, n_large), d_small * rng.uniform(0.9, 1.1, n_small)])
    r = d / 2
    height = rng.uniform(0, 1, len(d))
    height[:n_large] = 1 - 0.7 * rng.uniform(0, 1, n_large) ** 1.5
    bed = np.stack([rng.uniform(0, lx, len(d)), d_wall + r + height * (depth - 2 * r),
                    rng.uniform(0, lz, len(d))], axis=1)
    velocity = np.zeros((n_total, 3))
    n_bed = len(d)
    velocity[:n_bed] = rng.normal(0, 0.01, (n_bed, 3))
    near = np.abs(bed[:, 2] - blade_z) < 0.03
    velocity[:n_bed][near, 2] += 0.08
    velocity[:n_bed][near, 1] += 0.03
    return dict(
        position=np.concatenate([bed, wall, blade]),
        radius=np.concatenate([r, np.full(len(wall), 0.5 * d_wall), np.full(len(blade), 0.5 * d_wall)]),
        kind=np.concatenate([np.full(n_large, K.LARGE), np.full(n_small, K.SMALL),
                             np.full(len(wall), K.WALL), np.full(len(blade), K.BLADE)]).astype(np.int32),
        velocity=velocity, box=tuple(box), blade_z=blade_z)


def benchmark(n_total=14_500, width=1280, height=720, frames=10, backends=("ggui", "numpy"),
              modes=("side", "perspective"), out_dir=None) -> dict:
    """Seconds per frame for each (backend, mode) on :func:`plausible_bed`
    (steady state: the first frame, with window creation and compilation, is
    reported separately). A backend that cannot start is reported as its error."""
    bed = plausible_bed(n_total)
    results = {}
    for backend in backends:
        for mode in modes:
            try:
                renderer = FrameRenderer(width, height, mode=mode, backend=backend)
            except RuntimeError as error:
                results[(backend, mode)] = str(error)
                continue
            with renderer:
                for i in range(frames):
                    image = renderer.render(bed["position"], bed["radius"], bed["kind"], bed["box"],
                                            overlays=dict(pass_number=3, time=12.9 + 0.05 * i,
                                                          y_cm_index=0.21))
                if out_dir is not None:
                    import imageio.v3 as iio
                    Path(out_dir).mkdir(parents=True, exist_ok=True)
                    iio.imwrite(Path(out_dir) / f"benchmark_{backend}_{mode}.png", image)
                results[(backend, mode)] = dict(seconds_per_frame=renderer.timing.seconds_per_frame,
                                                first_frame_s=renderer.timing.first_s,
                                                spheres=len(bed["radius"]))
    return results


def main(argv=None):
    import argparse
    parser = argparse.ArgumentParser(prog="python -m bladeseg.render", description=__doc__.split("\n")[0])
    parser.add_argument("snapshot", nargs="?", help="npz snapshot to render")
    parser.add_argument("out", nargs="?", help="output PNG")
    parser.add_argument("--benchmark", action="store_true", help="time both backends")
    parser.add_argument("--size", default="1280x720", help="WIDTHxHEIGHT")
    parser.add_argument("--mode", default="side", choices=MODES)
    parser.add_argument("--color-by", default="species", choices=COLOR_BY)
    parser.add_argument("--backend", default="auto", choices=BACKENDS)
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--out-dir", help="benchmark: also write its last frames here")
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.size.lower().split("x"))
    if args.benchmark:
        backends = ("ggui", "numpy") if args.backend == "auto" else (args.backend,)
        for (backend, mode), result in benchmark(width=width, height=height, frames=args.frames,
                                                 backends=backends, out_dir=args.out_dir).items():
            if isinstance(result, dict):
                print(f"{backend:6s} {mode:12s} {result['spheres']} spheres {width}x{height}: "
                      f"{result['seconds_per_frame'] * 1e3:8.1f} ms/frame "
                      f"(first frame {result['first_frame_s']:.2f} s)")
            else:
                print(f"{backend:6s} {mode:12s} unavailable: {result}")
        return 0
    if not (args.snapshot and args.out):
        parser.error("give SNAPSHOT.npz OUT.png, or --benchmark")
    render_snapshot_file(args.snapshot, args.out, width=width, height=height, mode=args.mode,
                         color_by=args.color_by, backend=args.backend)
    return 0


if __name__ == "__main__":
    sys.exit(main())
