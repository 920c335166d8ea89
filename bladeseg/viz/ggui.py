"""The GGUI (Vulkan) backend: the process's one off-screen window, the Taichi
fields it draws from, the choice between GGUI and the numpy rasteriser, and the
Taichi/ImGui housekeeping a GGUI window needs (log level, scratch directory).

Taichi 1.7.4 behaviours worked around here are listed in :mod:`bladeseg.viz.renderer`.
"""
from __future__ import annotations

import atexit
import contextlib
import math
import os
import shutil
import sys
import tempfile
import weakref

import numpy as np

from bladeseg.viz.camera import Camera
from bladeseg.viz.raster import NumpyBackend

__all__ = ["BACKENDS", "VULKAN_HINT", "taichi_log_level", "inside_scratch_dir", "WindowPool", "WINDOWS",
           "GGUIBackend", "ggui_unavailable_reason", "make_backend", "close_all_ggui"]

BACKENDS = ("auto", "ggui", "numpy")
VULKAN_HINT = ("GGUI needs Vulkan; on Debian/Ubuntu install a (software) driver with "
               "`apt-get install mesa-vulkan-drivers libvulkan1`")


_ggui_failure: str | None = None     # why GGUI could not start, once known
_fallback_announced = False
_live_ggui = weakref.WeakSet()
_exit_hook_registered = False


@contextlib.contextmanager
def taichi_log_level(level):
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
def inside_scratch_dir():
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


class WindowPool:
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
            with taichi_log_level("error"):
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
            with inside_scratch_dir():
                window.destroy()


WINDOWS = WindowPool()


def close_all_ggui():
    for backend in list(_live_ggui):
        backend.close()
    WINDOWS.destroy()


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
        WINDOWS.get((self.width, self.height))      # raises where Vulkan is missing
        WINDOWS.users += 1
        self.ggui_camera = ti.ui.Camera()
        self.capacity = 0
        # Released by close(), by garbage collection or at exit, whichever is first.
        self._resources = {}
        self._finalizer = weakref.finalize(self, GGUIBackend._release, self._resources)
        _live_ggui.add(self)
        if not _exit_hook_registered:
            # Registered after Taichi's own exit hooks, so it runs before them.
            atexit.register(close_all_ggui)
            _exit_hook_registered = True

    @staticmethod
    def _release(resources):
        tree = resources.pop("tree", None)
        if tree is not None:
            tree.destroy()
        WINDOWS.release()

    @property
    def window(self):
        """The GGUI window this backend draws into (shared; see WindowPool)."""
        return WINDOWS.get((self.width, self.height)).window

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
        pool = WINDOWS.get((self.width, self.height))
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
            with taichi_log_level("error"):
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


def ggui_unavailable_reason(width=64, height=36) -> str | None:
    """None when a GGUI window can be opened here, otherwise why not (tried once)."""
    global _ggui_failure
    if _ggui_failure is None and WINDOWS.window is not None:
        _ggui_failure = ""
    if _ggui_failure is None:
        try:
            GGUIBackend(width, height).close()
            _ggui_failure = ""
        except Exception as error:  # Taichi raises RuntimeError without Vulkan
            _ggui_failure = f"{type(error).__name__}: {error}" or "unknown error"
    return _ggui_failure or None


def make_backend(choice, width, height):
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
        print(f"bladeseg.viz: GGUI is unavailable ({reason}); using the numpy "
              f"renderer instead (equivalent frames). {VULKAN_HINT}.", file=sys.stderr)
        _fallback_announced = True
    return NumpyBackend(width, height)
