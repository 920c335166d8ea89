"""``bladeseg view``: run a scene live in a window (:mod:`bladeseg.viz.live`).

    bladeseg view (--preset NAME | SCENE.toml) [--set KEY=VALUE ...] [--size WxH]
                  [--steps-per-frame N] [--color-by species|speed|displacement]
                  [--max-frames K] [--screenshot PNG] [--keys SEQUENCE] [--no-cache]
                  [--arch ARCH] [--precision f64|f32] [--threads N]

Without a display it prints one line saying so and exits with status 2.
"""
from __future__ import annotations

from bladeseg.cli.common import UsageError, add_numerics_flags, add_scene_flags, load_scene, one_line, \
    parse_size, start_runtime
from bladeseg.viz.colours import COLOR_BY

__all__ = ["register", "run"]


def register(subparsers):
    p = subparsers.add_parser("view", help="run a scene live in a window", description="run a scene live in a window")
    add_scene_flags(p)
    p.add_argument("--size", default="960", help="WIDTHxHEIGHT or WIDTH (height fitted to the bed; default 960)")
    p.add_argument("--steps-per-frame", type=int, help="steps between frames (default: 4 ms of simulated time)")
    p.add_argument("--color-by", default="species", choices=COLOR_BY)
    p.add_argument("--max-frames", type=int, help="stop after this many frames")
    p.add_argument("--screenshot", help="PNG for 's' and for the last frame with --max-frames")
    p.add_argument("--keys", default="", help="comma-separated keys played one per frame (e.g. 'c,n,+,s')")
    p.add_argument("--no-cache", action="store_true", help="settle afresh, do not read or write the bed cache")
    add_numerics_flags(p, progress=False)
    p.set_defaults(handler=run)


def run(args) -> int:
    from bladeseg.viz import live
    width, height = parse_size(args.size)
    if args.max_frames is not None and args.max_frames < 1:
        raise UsageError("--max-frames must be at least 1")
    if args.steps_per_frame is not None and args.steps_per_frame < 1:
        raise UsageError("--steps-per-frame must be at least 1")
    problem = live.display_problem()
    if problem:
        raise live.NoDisplayError(problem)
    try:
        return view_scene(args, width, height)
    except ValueError as err:      # scene validation, unknown presets and keys
        raise UsageError(one_line(err)) from None


def view_scene(args, width, height) -> int:
    """Settle the scene named by ``args`` and run it in the viewer's window."""
    from bladeseg.sim import settle
    from bladeseg.viz import live
    scene = load_scene(args)
    start_runtime(scene.numerics)
    print(f"bladeseg view {scene.name}: {scene.summary()}", flush=True)
    engine, _ = settle.settled_engine(scene, use_cache=not args.no_cache, log=lambda m: print(m, flush=True))
    viewer = live.LiveViewer(engine, scene, width, height, args.color_by, args.steps_per_frame, args.screenshot)
    viewer.open()
    try:
        print("keys: space pause/resume, n step, +/- blade speed, c colours, s screenshot, Esc quit", flush=True)
        elapsed = viewer.loop(args.max_frames, live.parse_keys(args.keys))
    finally:
        viewer.close()
    if viewer.frames:
        print(f"{viewer.frames} frames in {elapsed:.1f} s ({viewer.renderer.timing.seconds_per_frame * 1e3:.0f} "
              f"ms drawing each), t = {engine.time:.3f} s", flush=True)
    return 0
