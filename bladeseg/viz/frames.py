"""Frames of a run while it runs: numbered PNGs, the current frame, notebook watching, movies.

During a run
------------
With ``run.frames_every = DT`` in the scene (``bladeseg run --frames-every DT``),
:class:`~bladeseg.run.Run` attaches a :class:`FrameWriter` to its
``frame_callbacks``: at the blade start and every ``DT`` simulated seconds
after it, it writes ``frames/frame_NNNNNN.png`` (numbered from 0) into the run
directory and a line of ``frames/index.csv`` (``frame, step, time, pass,
blade_z, segregation_index``). The frames are side views of the bed
(:class:`bladeseg.render.FrameRenderer`) with the run's name, the pass number
(passes completed), the simulated time, the current ``Y_CM`` and the blade
marked. ``Y_CM`` of a frame is computed on the current state outside the fixed
window ``[blade_z - L_z/20, blade_z + L_z/10]`` (the per-pass records use the
window detected from the surface bump, so values at pass ends may differ
slightly from ``metrics.csv``). All frames of a run share one framing: the y
range is :func:`bladeseg.render.fit_y_range` of the settled bed (the N = 0
snapshot), the frame height fits that strip (:func:`bladeseg.render.side_view_height`).

Writing frames only reads the engine, so the trajectory is bit for bit the
same with frames on or off (tested). When the run is resumed, frames written
after its checkpoint are removed (:func:`rollback_frames`) and the numbering
continues, so a resumed run's frames are those of an uninterrupted one.
At the end of a run with frames, ``movie.mp4`` is assembled from them
(:func:`write_run_movie`; ``bladeseg run --no-movie`` skips it).

Cost (measured on the ``demo`` preset, 3881 spheres, over one pass, on 2 CPU
cores in f64 with GGUI on Mesa's software Vulkan, 1280x544 frames,
``frames_every = 0.1`` s, i.e. 5.7 frames per 0.57 s pass): 0.14-0.16 s per
frame (drawing and read-back ~0.11 s, PNG at zlib level 1 ~0.03 s; the first
frame, with the window, ~0.25 s), which slows the run by about 7 % (two
paired one-pass runs, frames off / on: 12.55 / 13.28 s and 11.02 / 11.95 s of
wall time, +5.8 % and +8.5 %; the machine was shared with another process).
On a GPU the drawing is far cheaper. ``FrameWriter.timing`` and the run log
("frames: N written ..., X ms each") report it for each run.

From a notebook
---------------
::

    from bladeseg import Run
    from bladeseg.viz import frames
    from bladeseg.viz import renderer as render
    run = Run.create("tiny", "outputs/nb", passes=3)
    render.show(frames.current_frame(run))        # the current state, inline
    run.pass_callbacks.append(frames.NotebookWatcher())   # a frame + Y_CM line after every pass
    run.run()

:func:`current_frame` takes a :class:`~bladeseg.run.Run` or an engine with its
scene; ``Run.show_frame()`` is the same, shown inline.
"""
from __future__ import annotations

import csv
import math
import os
import time
from pathlib import Path
from typing import Optional

import numpy as np

from bladeseg import analysis as A
from bladeseg import kinds as K

FRAMES_DIR = "frames"
INDEX_NAME = "index.csv"
FRAME_PATTERN = "frame_*.png"
INDEX_COLUMNS = ("frame", "step", "time", "pass", "blade_z", "segregation_index")
DEFAULT_WIDTH = 1280
PNG_COMPRESS_LEVEL = 1
FIXED_BEHIND_FRACTION = 1.0 / 20.0
FIXED_AHEAD_FRACTION = 1.0 / 10.0


def frame_path(directory, number: int) -> Path:
    return Path(directory) / f"frame_{int(number):06d}.png"


def _frame_number(path: Path) -> Optional[int]:
    stem = path.stem
    if not stem.startswith("frame_"):
        return None
    try:
        return int(stem[len("frame_"):])
    except ValueError:
        return None


# ---------------------------------------------------------------------------- what a frame shows

def blade_z_of(particles, L_z) -> float:
    blade = particles.kind == K.BLADE
    if not blade.any():
        return math.nan
    return float(A.wrap_periodic(particles.position[blade, 2], L_z)[0])


def current_segregation_index(particles, scene, blade_z=None) -> float:
    """Y_CM of a state outside the fixed blade window (cheap: no surface
    detection); NaN when a species is missing from the region."""
    if blade_z is None:
        blade_z = blade_z_of(particles, scene.L_z)
    mask = None
    if scene.has_blade and math.isfinite(blade_z):
        region = A.fixed_blade_region(blade_z, scene.L_z, FIXED_BEHIND_FRACTION * scene.L_z,
                                      FIXED_AHEAD_FRACTION * scene.L_z)
        mask = region.outside(particles.position)
    try:
        return A.segregation_index(particles.position, particles.radius, particles.kind,
                                   scene.wall_top, mask).segregation_index
    except ValueError:
        return math.nan


def overlays_for(particles, scene, *, time_s, step, blade_start_step=None, steps_per_pass=None,
                 label=None) -> dict:
    """The overlay dict of a frame: label, pass (completed), time, Y_CM, blade z."""
    blade_z = blade_z_of(particles, scene.L_z)
    overlays = dict(time=float(time_s), y_cm_index=current_segregation_index(particles, scene, blade_z))
    if not math.isfinite(overlays["y_cm_index"]):
        overlays.pop("y_cm_index")
    if blade_start_step is not None and steps_per_pass:
        overlays["pass_number"] = max(0, (int(step) - int(blade_start_step)) // int(steps_per_pass))
    if math.isfinite(blade_z):
        overlays["blade_z"] = blade_z
    if label:
        overlays["label"] = label
    return overlays


def _box_of(scene):
    return (scene.L_x, scene.ly, scene.L_z)


def reference_state(run_dir) -> Optional[dict]:
    """The N = 0 snapshot of a run directory (position, radius, kind, box), or None."""
    path = Path(run_dir) / "snapshots" / "pass_0000.npz"
    if not path.exists():
        return None
    with np.load(path) as z:
        return {k: z[k] for k in ("position", "radius", "kind", "box") if k in z.files}


BUMP_ROOM = 1.5
"""Frames of a run show y up to at least wall_top + h + BUMP_ROOM * h_b (the
bump the blade raises; measured on the demo: up to about h + 1.2 h_b)."""


def framing(position, radius, kind, box, width=DEFAULT_WIDTH, height=None, mode="side", scene=None):
    """(y_range, (width, height)) shared by all frames of a run: the y range
    fitted to this (settled) state (:func:`bladeseg.render.fit_y_range`), with
    room for the blade's bump when ``scene`` is given; a side view's height
    fits the strip (None), a perspective view is 16:9 unless given."""
    from bladeseg.viz import renderer as render
    y_range = render.fit_y_range(position, radius, kind, box)
    if scene is not None and scene.has_blade:
        top = min(float(box[1]), scene.wall_top + scene.h + BUMP_ROOM * scene.h_b)
        y_range = (y_range[0], max(y_range[1], top))
    if height is None:
        height = render.side_view_height(width, box, y_range) if mode == "side" else int(width) * 9 // 16
    return y_range, (int(width), int(height) + int(height) % 2)


# ---------------------------------------------------------------------------- the writer

class FrameWriter:
    """A ``Run.frame_callbacks`` entry writing ``frames/frame_NNNNNN.png``.

    ``run``: the :class:`~bladeseg.run.Run` (its scene, directory, blade start
    and pass length give the overlays). ``width``/``height``: frame size
    (height None: fitted to the bed strip for the side view, 16:9 for the
    perspective view); ``mode``, ``color_by``, ``backend``: as
    :class:`~bladeseg.render.FrameRenderer` (``color_by="displacement"`` is
    the vertical displacement since the N = 0 snapshot). Numbering continues
    after the frames already listed in ``frames/index.csv``.
    ``timing`` (:class:`~bladeseg.render.FrameTiming`) holds seconds per frame,
    PNG writing included.
    """

    def __init__(self, run, directory=None, *, width=DEFAULT_WIDTH, height=None, mode="side",
                 color_by="species", backend="auto"):
        from bladeseg.viz.renderer import FrameTiming
        self.run = run
        self.scene = run.scene
        self.directory = Path(directory) if directory is not None else Path(run.out_dir) / FRAMES_DIR
        self.width, self.height = int(width), None if height is None else int(height)
        self.mode, self.color_by, self.backend = mode, color_by, backend
        self.renderer = None
        self.y_range = None
        self._reference = None
        self.timing = FrameTiming()
        self.directory.mkdir(parents=True, exist_ok=True)
        self.next_number = next_frame_number(self.directory)

    @property
    def count(self) -> int:
        """Frames in the directory's index (this process's and earlier ones')."""
        return self.next_number

    def _setup(self, particles):
        from bladeseg.viz.renderer import FrameRenderer
        ref = reference_state(self.run.out_dir)
        if ref is None:
            ref = dict(position=particles.position, radius=particles.radius, kind=particles.kind)
        self._reference = ref
        self.y_range, size = framing(ref["position"], ref["radius"], ref["kind"], _box_of(self.scene),
                                     self.width, self.height, self.mode, scene=self.scene)
        self.renderer = FrameRenderer(*size, mode=self.mode, color_by=self.color_by, backend=self.backend,
                                      y_range=self.y_range)

    def render(self, engine) -> np.ndarray:
        p = engine.particles()
        if self.renderer is None:
            self._setup(p)
        overlays = overlays_for(p, self.scene, time_s=engine.time, step=engine.step_count,
                                blade_start_step=self.run.blade_start_step,
                                steps_per_pass=self.run.steps_per_pass, label=self.scene.name)
        displacement = None
        if self.color_by == "displacement":
            displacement = p.position[:, 1] - np.asarray(self._reference["position"])[:, 1]
        self._last_overlays = overlays
        return self.renderer.render(p.position, p.radius, p.kind, _box_of(self.scene), overlays=overlays,
                                    velocity=p.velocity, displacement=displacement)

    def __call__(self, engine):
        from PIL import Image
        start = time.perf_counter()
        image = self.render(engine)
        number = self.next_number
        path = frame_path(self.directory, number)
        tmp = path.with_name(f".{path.name}.tmp.png")
        # zlib level 1: a third of the default level's time for files ~15 % larger
        Image.fromarray(image).save(tmp, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
        os.replace(tmp, path)
        o = self._last_overlays
        index = self.directory / INDEX_NAME
        new = not index.exists()
        with open(index, "a", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            if new:
                w.writerow(INDEX_COLUMNS)
            w.writerow([number, engine.step_count, repr(float(engine.time)), o.get("pass_number", ""),
                        repr(o["blade_z"]) if "blade_z" in o else "",
                        repr(o["y_cm_index"]) if "y_cm_index" in o else ""])
        self.next_number = number + 1
        self.timing.add(time.perf_counter() - start)
        return path

    def close(self):
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None


def read_index(directory) -> list[dict]:
    """Rows of ``frames/index.csv`` (frame, step as int; time, blade_z, Y_CM as float)."""
    path = Path(directory) / INDEX_NAME
    if not path.exists():
        return []
    rows = []
    with open(path, newline="", encoding="utf-8") as f:
        for r in csv.DictReader(f):
            try:
                rows.append({"frame": int(r["frame"]), "step": int(r["step"]), "time": float(r["time"]),
                             "pass": int(r["pass"]) if r["pass"] else None,
                             "blade_z": float(r["blade_z"]) if r["blade_z"] else math.nan,
                             "segregation_index": float(r["segregation_index"]) if r["segregation_index"]
                             else math.nan})
            except (KeyError, ValueError):
                break  # a line cut short by a kill: it and what follows are dropped by rollback
    return rows


def next_frame_number(directory) -> int:
    rows = read_index(directory)
    return rows[-1]["frame"] + 1 if rows else 0


def rollback_frames(run_dir, step: int) -> int:
    """Remove the frames of ``run_dir/frames`` written after engine step
    ``step`` (a checkpoint's), and any frame file the index does not list;
    rewrite the index. Returns the number of files removed."""
    directory = Path(run_dir) / FRAMES_DIR
    if not directory.is_dir():
        return 0
    rows = read_index(directory)
    keep = [r for r in rows if r["step"] <= int(step)]
    kept = {r["frame"] for r in keep}
    removed = 0
    for f in directory.glob(FRAME_PATTERN):
        number = _frame_number(f)
        if number is not None and number not in kept:
            f.unlink()
            removed += 1
    for tmp in directory.glob(".*.tmp*"):
        tmp.unlink()
    index = directory / INDEX_NAME
    if rows or index.exists():
        tmp = index.with_name(index.name + ".tmp")
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(INDEX_COLUMNS)
            for r in keep:
                w.writerow([r["frame"], r["step"], repr(r["time"]), "" if r["pass"] is None else r["pass"],
                            "" if math.isnan(r["blade_z"]) else repr(r["blade_z"]),
                            "" if math.isnan(r["segregation_index"]) else repr(r["segregation_index"])])
        os.replace(tmp, index)
    return removed


def clear_frames(run_dir):
    """Delete a run directory's frames (``bladeseg run --overwrite``)."""
    directory = Path(run_dir) / FRAMES_DIR
    if directory.is_dir():
        for f in list(directory.glob(FRAME_PATTERN)) + [directory / INDEX_NAME]:
            if f.exists():
                f.unlink()


# ---------------------------------------------------------------------------- current frame, notebooks

_shared = {}


def _shared_renderer(size, mode, color_by, backend, y_range):
    from bladeseg.viz.renderer import FrameRenderer
    key = (size, mode, color_by, backend, y_range)
    if key not in _shared:
        for old in _shared.values():
            old.close()
        _shared.clear()
        _shared[key] = FrameRenderer(*size, mode=mode, color_by=color_by, backend=backend, y_range=y_range)
    return _shared[key]


def current_frame(run_or_engine, scene=None, *, width=960, height=None, mode="side", color_by="species",
                  backend="auto") -> np.ndarray:
    """The current state as a frame ((H, W, 3) uint8), with the run's overlays.

    ``run_or_engine``: a :class:`~bladeseg.run.Run`, or an
    :class:`~bladeseg.engine.Engine` with its ``scene``. Show it with
    :func:`bladeseg.render.show`. The renderer is kept between calls with the
    same settings (one GGUI window per process)."""
    if hasattr(run_or_engine, "engine") and hasattr(run_or_engine, "scene"):
        run = run_or_engine
        engine, scene = run.engine, run.scene
        start, per_pass = run.blade_start_step, run.steps_per_pass
        ref = reference_state(run.out_dir)
    else:
        if scene is None:
            raise ValueError("current_frame(engine, scene): an engine needs its scene")
        engine, run, start, per_pass, ref = run_or_engine, None, None, None, None
    p = engine.particles()
    if ref is None:
        ref = dict(position=p.position, radius=p.radius, kind=p.kind)
    y_range, size = framing(ref["position"], ref["radius"], ref["kind"], _box_of(scene), width, height, mode,
                            scene=scene)
    renderer = _shared_renderer(size, mode, color_by, backend, y_range)
    overlays = overlays_for(p, scene, time_s=engine.time, step=engine.step_count, blade_start_step=start,
                            steps_per_pass=per_pass, label=scene.name)
    displacement = p.position[:, 1] - np.asarray(ref["position"])[:, 1] if color_by == "displacement" else None
    return renderer.render(p.position, p.radius, p.kind, _box_of(scene), overlays=overlays,
                           velocity=p.velocity, displacement=displacement)


class NotebookWatcher:
    """A ``Run.pass_callbacks`` entry that keeps one IPython display area up
    to date while the run advances: the current frame and a line with the
    pass, ``Y_CM`` and the wall time of the pass. ::

        run.pass_callbacks.append(NotebookWatcher(every=1, width=800))
        run.run()

    Outside IPython it prints the line only. ``frames``: the images shown
    (kept when ``keep=True``, for a look afterwards)."""

    def __init__(self, every: int = 1, width: int = 800, mode: str = "side", color_by: str = "species",
                 keep: bool = False):
        self.every, self.width, self.mode, self.color_by, self.keep = int(every), width, mode, color_by, keep
        self.handle = None
        self.frames = []

    def __call__(self, run, row):
        if self.every > 1 and row["pass"] % self.every:
            return
        text = (f"pass {row['pass']}: Y_CM = {row['segregation_index']:+.4f}  "
                f"(wall {row['wall_seconds']:.1f} s)")
        image = current_frame(run, width=self.width, mode=self.mode, color_by=self.color_by)
        if self.keep:
            self.frames.append(image)
        try:
            from IPython import get_ipython
            from IPython.display import HTML, display
        except ImportError:
            print(text)
            return
        if get_ipython() is None:
            print(text)
            return
        from bladeseg.viz.renderer import png_bytes
        import base64
        html = HTML(f"<div><code>{text}</code><br><img src='data:image/png;base64,"
                    f"{base64.b64encode(png_bytes(image)).decode('ascii')}'></div>")
        if self.handle is None:
            self.handle = display(html, display_id=True)
        else:
            self.handle.update(html)


# ---------------------------------------------------------------------------- movies

def snapshot_paths(run_dir) -> list[Path]:
    snap = Path(run_dir) / "snapshots"
    paths = []
    for f in sorted(snap.glob("pass_*.npz")) if snap.is_dir() else []:
        try:
            int(f.stem[5:])
        except ValueError:
            continue
        paths.append(f)
    return paths


def snapshot_frames(run_dir, paths=None, *, width=DEFAULT_WIDTH, height=None, mode="side",
                    color_by="species", backend="auto", label=None):
    """Frames rendered from a run's snapshots (a generator, one renderer):
    the same framing as the run's frames (y range of the N = 0 snapshot),
    ``color_by="displacement"`` relative to it."""
    from bladeseg.viz.renderer import FrameRenderer
    paths = snapshot_paths(run_dir) if paths is None else [Path(p) for p in paths]
    if not paths:
        return
    scene = _run_scene(run_dir)
    ref = reference_state(run_dir)
    renderer = None
    try:
        for path in paths:
            with np.load(path) as z:
                a = {k: z[k] for k in z.files}
            box = tuple(np.asarray(a["box"], dtype=np.float64).reshape(3))
            if renderer is None:
                base = ref if ref is not None else a
                y_range, size = framing(base["position"], base["radius"], base["kind"], box, width, height, mode,
                                        scene=scene)
                renderer = FrameRenderer(*size, mode=mode, color_by=color_by, backend=backend, y_range=y_range)
            overlays = {"pass_number": int(a["pass_number"]), "time": float(a["time"])}
            if "segregation_index" in a and math.isfinite(float(a["segregation_index"])):
                overlays["y_cm_index"] = float(a["segregation_index"])
            if "blade_z" in a and math.isfinite(float(a["blade_z"])):
                overlays["blade_z"] = float(a["blade_z"])
            if label:
                overlays["label"] = label
            displacement = None
            if color_by == "displacement":
                origin = ref["position"] if ref is not None else a["position"]
                displacement = a["position"][:, 1] - np.asarray(origin)[:, 1]
            yield renderer.render(a["position"], a["radius"], a["kind"], box, overlays=overlays,
                                  velocity=a.get("velocity"), displacement=displacement)
    finally:
        if renderer is not None:
            renderer.close()


def run_frame_paths(run_dir) -> list[Path]:
    """The run's frame PNGs in order (those its index lists, else all)."""
    from bladeseg.viz.movie import frames_from_dir
    directory = Path(run_dir) / FRAMES_DIR
    if not directory.is_dir():
        return []
    return frames_from_dir(directory, FRAME_PATTERN)


def write_run_movie(run_dir, out=None, *, fps=20, size=None, source="auto", gif=False, mode="side",
                    color_by="species", backend="auto") -> dict:
    """``movie.mp4`` (and ``movie.gif`` with ``gif``) in ``run_dir`` from its
    frames (``source="frames"``), its snapshots rendered on the fly
    (``"snapshots"``), or frames when it has them (``"auto"``). ``size``:
    (width, height) of the movie (default: the frames' own). Returns
    ``{"source", "frames", "paths"}``."""
    from bladeseg.viz.movie import write_movie
    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / "movie.mp4"
    frames = run_frame_paths(run_dir) if source in ("auto", "frames") else []
    if source == "frames" and not frames:
        raise FileNotFoundError(f"{run_dir} has no frames ({run_dir / FRAMES_DIR}); run with --frames-every, "
                                f"or make the movie from the snapshots (--from snapshots)")
    used = "frames" if frames else "snapshots"
    if used == "snapshots" and not snapshot_paths(run_dir):
        raise FileNotFoundError(f"{run_dir} has neither frames nor snapshots (not a bladeseg run directory?)")
    name = _run_name(run_dir)

    def source_frames():
        if used == "frames":
            return iter(frames)
        width, height = (size[0], size[1]) if size else (DEFAULT_WIDTH, None)
        return snapshot_frames(run_dir, width=width, height=height, mode=mode, color_by=color_by,
                               backend=backend, label=name)

    paths = []
    count = write_movie(source_frames(), out, fps=fps, size=size)
    paths.append(out)
    if gif:
        gif_path = out.with_suffix(".gif")
        write_movie(source_frames(), gif_path, fps=fps, size=size)
        paths.append(gif_path)
    return {"source": used, "frames": count, "paths": paths}


def _run_scene(run_dir):
    toml = Path(run_dir) / "scene.toml"
    if not toml.exists():
        return None
    try:
        from bladeseg import config as S
        return S.Scene.from_toml(toml)
    except Exception:
        return None


def _run_name(run_dir) -> Optional[str]:
    scene = _run_scene(run_dir)
    return scene.name if scene is not None else None
