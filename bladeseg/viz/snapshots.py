"""Frames rendered from a run's saved snapshots (``snapshots/pass_NNNN.npz``):
the same framing as the run's frames (the y range of the N = 0 snapshot),
displacement measured from it. Used by ``bladeseg render`` and by movies made
from snapshots."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import numpy as np

from bladeseg.io.atomic import atomic_write
from bladeseg.io.snapshot import read_npz
from bladeseg.viz.renderer import FrameRenderer
from bladeseg.viz.run_view import DEFAULT_WIDTH, framing, reference_state

__all__ = ["snapshot_paths", "snapshot_frames", "render_passes", "pass_ranges", "run_scene", "run_name"]


def snapshot_paths(run_dir) -> list[Path]:
    """The run's ``snapshots/pass_NNNN.npz`` files in pass order."""
    snap = Path(run_dir) / "snapshots"
    paths = []
    for f in sorted(snap.glob("pass_*.npz")) if snap.is_dir() else []:
        try:
            int(f.stem[5:])
        except ValueError:
            continue
        paths.append(f)
    return paths


def run_scene(run_dir):
    """The scene of a run directory (its ``scene.toml``), or None when it has none that reads."""
    toml = Path(run_dir) / "scene.toml"
    if not toml.exists():
        return None
    try:
        from bladeseg import config as S
        return S.Scene.from_toml(toml)
    except Exception:      # a frame without a label is better than no frame
        return None


def run_name(run_dir) -> Optional[str]:
    """The scene name of a run directory, or None."""
    scene = run_scene(run_dir)
    return scene.name if scene is not None else None


def snapshot_frames(run_dir, paths=None, *, width=DEFAULT_WIDTH, height=None, mode="side",
                    color_by="species", backend="auto", label=None):
    """Frames rendered from a run's snapshots (a generator, one renderer):
    the same framing as the run's frames (y range of the N = 0 snapshot),
    ``color_by="displacement"`` relative to it."""
    paths = snapshot_paths(run_dir) if paths is None else [Path(p) for p in paths]
    if not paths:
        return
    scene = run_scene(run_dir)
    ref = reference_state(run_dir)
    renderer = None
    try:
        for path in paths:
            a = read_npz(path)  # a damaged snapshot: one line naming it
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


def render_passes(run_dir, passes=None, *, mode="side", color_by="species", size=None, backend="auto",
                  out_dir=None) -> list[Path]:
    """Render the snapshots of ``passes`` (default all) of a run into
    ``out_dir`` (default ``RUN_DIR/renders``) as ``pass_NNNN.png``
    (``pass_NNNN_<mode>_<color>.png`` for other modes and colourings); returns
    the PNG paths. ``size``: (width, height or None: fitted) in pixels."""
    import imageio.v3 as iio
    run_dir = Path(run_dir)
    available = {int(p.stem[5:]): p for p in snapshot_paths(run_dir)}
    if not available:
        raise FileNotFoundError(f"{run_dir} has no snapshots (snapshots/pass_NNNN.npz)")
    if passes:
        missing = [n for n in passes if n not in available]
        if missing:
            raise FileNotFoundError(f"no snapshot of pass {missing[0]} in {run_dir / 'snapshots'} "
                                    f"(saved passes: {pass_ranges(sorted(available))})")
        chosen = [available[n] for n in passes]
    else:
        chosen = [available[n] for n in sorted(available)]
    out_dir = Path(out_dir) if out_dir is not None else run_dir / "renders"
    out_dir.mkdir(parents=True, exist_ok=True)
    width, height = size if size else (DEFAULT_WIDTH, None)
    suffix = "" if (mode, color_by) == ("side", "species") else f"_{mode}_{color_by}"
    written = []
    images = snapshot_frames(run_dir, chosen, width=width, height=height, mode=mode, color_by=color_by,
                             backend=backend, label=run_name(run_dir))
    for path, image in zip(chosen, images):
        target = out_dir / f"{path.stem}{suffix}.png"
        atomic_write(target, lambda f, image=image: f.write(iio.imwrite("<bytes>", image, extension=".png")))
        written.append(target)
    return written


def pass_ranges(numbers) -> str:
    """Sorted pass numbers as ranges: ``[0, 1, 2, 5]`` -> ``"0-2, 5"``."""
    if not numbers:
        return "none"
    numbers = list(numbers)
    parts, start, prev = [], numbers[0], numbers[0]
    for n in numbers[1:] + [None]:
        if n is not None and n == prev + 1:
            prev = n
            continue
        parts.append(f"{start}" if start == prev else f"{start}-{prev}")
        if n is not None:
            start = prev = n
    return ", ".join(parts)
