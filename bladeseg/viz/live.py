"""``bladeseg view``: run a scene live in a window.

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

The frame is drawn with the numpy rasteriser of :mod:`bladeseg.render` and
shown through the window's canvas: Taichi 1.7.4 GGUI keeps one window per
process safely (see :mod:`bladeseg.render`), and that window is this one.
Without a display (no ``DISPLAY``/``WAYLAND_DISPLAY`` on Linux, or a window
that cannot open) it prints one line saying so and exits with status 2; use
``bladeseg run --frames-every`` for frames without a display, or ``xvfb-run``.
Dear ImGui's ``imgui.ini`` is kept out of the working directory.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

EXIT_USAGE = 2
SPEED_FACTOR = 1.25
COLOR_CYCLE = ("species", "speed", "displacement")
KEY_NAMES = {"space": " ", "esc": "Escape", "escape": "Escape", "plus": "+", "minus": "-"}


class ViewerError(Exception):
    """No display, or the window cannot open: one line, exit code 2."""


def display_problem() -> str | None:
    """Why no window can open here, or None when a display seems available."""
    if sys.platform.startswith("linux") or "bsd" in sys.platform:
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            return ("no display (DISPLAY is not set): 'bladeseg view' needs a window; write frames with "
                    "'bladeseg run --frames-every DT' instead, or run it under xvfb-run")
    return None


def _parse(argv):
    from bladeseg.cli import CliError, parse_size
    from bladeseg.viz.renderer import COLOR_BY

    class P(argparse.ArgumentParser):
        def error(self, message):
            self.print_usage(sys.stderr)
            raise ViewerError(message)

    p = P(prog="bladeseg view", description="run a scene live in a window")
    p.add_argument("scene", nargs="?", help="scene TOML file")
    p.add_argument("--preset", help="preset scene name")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scene key (repeatable)")
    p.add_argument("--size", default="960", help="WIDTHxHEIGHT or WIDTH (height fitted to the bed; default 960)")
    p.add_argument("--steps-per-frame", type=int, help="steps between frames (default: 4 ms of simulated time)")
    p.add_argument("--color-by", default="species", choices=COLOR_BY)
    p.add_argument("--max-frames", type=int, help="stop after this many frames")
    p.add_argument("--screenshot", help="PNG for 's' and for the last frame with --max-frames")
    p.add_argument("--keys", default="", help="comma-separated keys played one per frame (e.g. 'c,n,+,s')")
    p.add_argument("--no-cache", action="store_true", help="settle afresh, do not read or write the bed cache")
    p.add_argument("--arch", choices=("cpu", "cuda", "vulkan", "metal", "gpu"))
    p.add_argument("--precision", choices=("f64", "f32"))
    p.add_argument("--threads", type=int)
    args = p.parse_args(argv)
    try:
        args.size = parse_size(args.size)
    except CliError as err:
        raise ViewerError(str(err)) from None
    if args.max_frames is not None and args.max_frames < 1:
        raise ViewerError("--max-frames must be at least 1")
    if args.steps_per_frame is not None and args.steps_per_frame < 1:
        raise ViewerError("--steps-per-frame must be at least 1")
    return args


def _scene(args):
    """The scene named on the command line, resolved as ``bladeseg run`` does."""
    from bladeseg.cli import CliError, _load_scene
    try:
        return _load_scene(args)
    except CliError as err:
        raise ViewerError(str(err)) from None


def parse_keys(text: str) -> list[str]:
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
        from bladeseg.viz import frames as F
        from bladeseg.viz.renderer import FrameRenderer
        self.engine, self.scene = engine, scene
        p = engine.particles()
        self.reference_y = p.position[:, 1].copy()
        y_range, size = F.framing(p.position, p.radius, p.kind, F._box_of(scene), width, height, "side",
                                    scene=scene)
        self.renderer = FrameRenderer(*size, mode="side", color_by=color_by, backend="numpy", y_range=y_range)
        self.size = size
        self.steps_per_frame = int(steps_per_frame or max(1, round(0.004 / scene.dt)))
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
        from bladeseg.viz.renderer import _taichi_log_level
        problem = display_problem()
        if problem:
            raise ViewerError(problem)
        try:
            with _taichi_log_level("error"):
                self.window = ti.ui.Window(f"bladeseg view: {self.scene.name}", self.size, vsync=False,
                                           show_window=True)
        except Exception as err:
            raise ViewerError(f"cannot open a window ({type(err).__name__}: {err}); check DISPLAY and "
                              f"Vulkan (apt-get install mesa-vulkan-drivers libvulkan1)") from None
        self.canvas = self.window.get_canvas()
        return self

    def close(self):
        if self.window is not None:
            from bladeseg.viz.renderer import _inside_scratch_dir
            window, self.window = self.window, None
            with _inside_scratch_dir():      # ImGui writes imgui.ini on destroy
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
        from bladeseg.viz import frames as F
        p = self.engine.particles()
        label = f"{self.scene.name}   v_b = {self.speed:.3g} m/s" + ("   PAUSED" if self.paused else "")
        overlays = F.overlays_for(p, self.scene, time_s=self.engine.time, step=self.engine.step_count, label=label)
        overlays["pass_number"] = int(math.floor(self.travel / self.scene.L_z + 1e-9))
        displacement = p.position[:, 1] - self.reference_y
        self.image = self.renderer.render(p.position, p.radius, p.kind, F._box_of(self.scene),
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


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = _parse(argv)
        problem = display_problem()
        if problem:
            raise ViewerError(problem)
        scene = _scene(args)
        from bladeseg.sim import settle as prepare
        from bladeseg import runtime
        n = scene.numerics
        try:
            runtime.init(arch=n.arch, precision=n.precision, threads=n.threads)
        except (RuntimeError, ValueError) as err:
            raise ViewerError(str(err)) from None
        print(f"bladeseg view {scene.name}: {scene.summary()}", flush=True)
        engine, report = prepare.settled_engine(scene, use_cache=not args.no_cache,
                                                log=lambda m: print(m, flush=True))
        width, height = args.size
        viewer = LiveViewer(engine, scene, width, height, args.color_by, args.steps_per_frame,
                            args.screenshot)
        viewer.open()
        try:
            print("keys: space pause/resume, n step, +/- blade speed, c colours, s screenshot, Esc quit",
                  flush=True)
            elapsed = viewer.loop(args.max_frames, parse_keys(args.keys))
        finally:
            viewer.close()
        if viewer.frames:
            print(f"{viewer.frames} frames in {elapsed:.1f} s ({viewer.renderer.timing.seconds_per_frame * 1e3:.0f} "
                  f"ms drawing each), t = {engine.time:.3f} s", flush=True)
        return 0
    except ViewerError as err:
        print(f"bladeseg view: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as err:   # scene validation, unknown presets and keys
        from bladeseg.cli import _one_line
        print(f"bladeseg view: error: {_one_line(err)}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
