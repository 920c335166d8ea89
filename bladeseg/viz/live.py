"""The live viewer: a scene run live in a window (``bladeseg view``,
:mod:`bladeseg.cli.view`).

    bladeseg view (--preset NAME | SCENE.toml) [--set KEY=VALUE ...] [--size WxH]
                  [--steps-per-frame N] [--color-by species|speed|displacement]
                  [--max-frames K] [--screenshot PNG] [--keys SEQUENCE] [--no-cache]
                  [--arch ARCH] [--precision f64|f32] [--threads N]

The bed is settled (from the cache when it holds this scene's bed, otherwise
built and settled, then cached), then the blade runs while a GGUI window
(``ti.ui.Window(show_window=True)``) shows the side view with the same layout,
colours and overlays as the run's frames (label with the blade speed, pass,
time, Y_CM outside the fixed blade window, scale bar, legend, blade marker).

Keys:

* ``space`` pause / resume
* ``n`` advance one chunk of steps (``--steps-per-frame``) and pause
* ``+`` (or ``=``) / ``-`` blade speed up / down by a factor 1.25
  (:meth:`bladeseg.engine.Engine.set_blade_velocity`)
* ``c`` colour mode: species -> speed -> vertical displacement (since the start)
* ``s`` screenshot: a PNG of the frame shown (``--screenshot`` PATH, else
  ``<scene>-view-NNNN.png`` in the working directory)
* ``Esc`` or ``q`` quit

For scripts and tests: ``--max-frames K`` stops after K frames, writing the
last one to ``--screenshot`` when given; ``--keys`` plays a key sequence, one
key per frame (``space`` for a space; e.g. ``--keys "c,n,+,s"``).

The frame is drawn with the numpy rasteriser (:mod:`bladeseg.viz.raster`) and
shown through the window's canvas: Taichi 1.7.4 GGUI keeps one window per
process safely (see :mod:`bladeseg.viz.ggui`), and that window is this one.
Without a display (no ``DISPLAY``/``WAYLAND_DISPLAY`` on Linux, or a window
that cannot open) :class:`NoDisplayError` says so in one line (the command
exits with status 2); use
``bladeseg run --frames-every`` for frames without a display, or ``xvfb-run``.
Dear ImGui's ``imgui.ini`` is kept out of the working directory.
"""
from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from bladeseg.errors import UsageError
from bladeseg.viz.ggui import inside_scratch_dir, taichi_log_level
from bladeseg.viz.renderer import FrameRenderer
from bladeseg.viz.run_view import framing, overlays_for, scene_box, side_view

__all__ = ["LiveViewer", "NoDisplayError", "display_problem", "parse_keys", "SPEED_FACTOR", "COLOR_CYCLE"]

SPEED_FACTOR = 1.25
COLOR_CYCLE = ("species", "speed", "displacement")
KEY_NAMES = {"space": " ", "esc": "Escape", "escape": "Escape", "plus": "+", "minus": "-"}
DEFAULT_CHUNK_SECONDS = 0.004
"""Simulated time advanced between frames unless ``steps_per_frame`` is given [s]."""


class NoDisplayError(UsageError):
    """No display, or the window cannot open: one line, exit code 2."""


def display_problem() -> str | None:
    """Why no window can open here, or None when a display seems available."""
    if sys.platform.startswith("linux") or "bsd" in sys.platform:
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            return ("no display (DISPLAY is not set): 'bladeseg view' needs a window; write frames with "
                    "'bladeseg run --frames-every DT' instead, or run it under xvfb-run")
    return None


def parse_keys(text: str) -> list[str]:
    """A comma-separated key script (``"space,c,n,+"``) as key names GGUI reports."""
    keys = []
    for item in (text or "").split(","):
        item = item.strip()
        if item:
            keys.append(KEY_NAMES.get(item.lower(), item))
    return keys


class LiveViewer:
    """The window, the engine and the key handling (see the module docstring)."""

    def __init__(self, engine, scene, width=960, height=None, color_by="species", steps_per_frame=None,
                 screenshot=None):
        self.engine, self.scene = engine, scene
        p = side_view(scene, engine.particles())  # the annulus: unrolled, side walls hidden
        self.reference_y = p.position[:, 1].copy()
        y_range, size = framing(p.position, p.radius, p.kind, scene_box(scene), width, height, "side",
                                scene=scene)
        self.renderer = FrameRenderer(*size, mode="side", color_by=color_by, backend="numpy", y_range=y_range)
        self.size = size
        self.steps_per_frame = int(steps_per_frame or max(1, round(DEFAULT_CHUNK_SECONDS / scene.dt)))
        self.speed = float(scene.blade.speed) if scene.has_blade else 0.0
        self.travel = 0.0            # blade travel since the start [m] (passes at any speed)
        self.paused = False
        self.frames = 0
        self.image = None
        self.screenshot = Path(screenshot) if screenshot else None
        self.screenshots = []
        self.window = None
        self.quit = False

    # -------------------------------------------------------------- window
    def open(self):
        import taichi as ti
        problem = display_problem()
        if problem:
            raise NoDisplayError(problem)
        try:
            with taichi_log_level("error"):
                self.window = ti.ui.Window(f"bladeseg view: {self.scene.name}", self.size, vsync=False,
                                           show_window=True)
        except Exception as err:
            raise NoDisplayError(f"cannot open a window ({type(err).__name__}: {err}); check DISPLAY and "
                              f"Vulkan (apt-get install mesa-vulkan-drivers libvulkan1)") from None
        self.canvas = self.window.get_canvas()
        return self

    def close(self):
        if self.window is not None:
            window, self.window = self.window, None
            with inside_scratch_dir():      # ImGui writes imgui.ini on destroy
                window.destroy()

    # -------------------------------------------------------------- keys
    def press(self, key: str):
        """Apply one key (see the module docstring)."""
        if key == " ":
            self.paused = not self.paused
        elif key == "n":
            self.advance()
            self.paused = True
        elif key in ("+", "="):
            self.set_speed(self.speed * SPEED_FACTOR)
        elif key == "-":
            self.set_speed(self.speed / SPEED_FACTOR)
        elif key == "c":
            i = COLOR_CYCLE.index(self.renderer.color_by)
            self.renderer.color_by = COLOR_CYCLE[(i + 1) % len(COLOR_CYCLE)]
        elif key == "s":
            self.save_screenshot()
        elif key in ("Escape", "q"):
            self.quit = True

    def set_speed(self, speed):
        if not self.scene.has_blade:
            return
        self.speed = float(speed)
        self.engine.set_blade_velocity((0.0, 0.0, self.speed))

    def save_screenshot(self, path=None) -> Path | None:
        if self.image is None:
            return None
        import imageio.v3 as iio
        if path is None:
            path = self.screenshot or Path(f"{self.scene.name}-view-{len(self.screenshots):04d}.png")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        iio.imwrite(path, self.image)
        self.screenshots.append(path)
        print(f"screenshot: {path}", flush=True)
        return path

    # -------------------------------------------------------------- frames
    def advance(self):
        self.engine.step(self.steps_per_frame)
        self.travel += self.speed * self.steps_per_frame * self.scene.dt

    def render(self) -> np.ndarray:
        p = side_view(self.scene, self.engine.particles())
        label = f"{self.scene.name}   v_b = {self.speed:.3g} m/s" + ("   PAUSED" if self.paused else "")
        overlays = overlays_for(p, self.scene, time_s=self.engine.time, step=self.engine.step_count,
                                label=label)
        overlays["pass_number"] = int(math.floor(self.travel / self.scene.L_z + 1e-9))
        displacement = p.position[:, 1] - self.reference_y
        self.image = self.renderer.render(p.position, p.radius, p.kind, scene_box(self.scene),
                                          overlays=overlays, velocity=p.velocity, displacement=displacement)
        return self.image

    def show(self):
        image = np.ascontiguousarray(np.transpose(self.image[::-1], (1, 0, 2)))
        self.canvas.set_image(image)
        self.window.show()

    def loop(self, max_frames=None, keys=()):
        import taichi as ti
        script = list(keys)
        t0 = time.perf_counter()
        while not self.quit and self.window.running:
            for event in self.window.get_events(ti.ui.PRESS):
                self.press(event.key)
            if script:
                self.press(script.pop(0))
            if self.quit:
                break
            if not self.paused:
                self.advance()
            self.render()
            self.show()
            self.frames += 1
            if max_frames is not None and self.frames >= max_frames:
                break
        elapsed = time.perf_counter() - t0
        if max_frames is not None and self.screenshot is not None:
            self.save_screenshot(self.screenshot)
        return elapsed
