"""A plausible bed for demos and timing, and the renderer benchmark.

``python -m bladeseg.viz.benchmark --benchmark`` times both backends on a bed
of ~14 500 spheres; ``python -m bladeseg.viz.benchmark SNAPSHOT.npz OUT.png``
renders a file.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from bladeseg import kinds as K
from bladeseg.viz.colours import COLOR_BY
from bladeseg.viz.ggui import BACKENDS
from bladeseg.viz.renderer import MODES, FrameRenderer, render_snapshot_file

__all__ = ["plausible_bed", "benchmark", "main"]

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
    parser = argparse.ArgumentParser(prog="python -m bladeseg.viz.benchmark", description=__doc__.split("\n")[0])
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
