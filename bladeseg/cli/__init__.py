"""The ``bladeseg`` command line.

    bladeseg run (--preset NAME | SCENE.toml) [--passes N] [--set key=value ...] [--out DIR]
                 [--arch ARCH] [--precision f64|f32] [--threads N] [--no-cache] [--overwrite]
                 [--frames-every DT] [--frame-size WxH] [--no-frames] [--no-movie]
    bladeseg resume RUN_DIR [--passes N] [--threads N] [--no-frames] [--no-movie]
    bladeseg presets [--rate PARTICLE_STEPS_PER_S]
    bladeseg fit RUN_DIR
    bladeseg validate [--json] [--case NAME ...]
    bladeseg bench engine ...
    bladeseg study accuracy [--quick] ...
    bladeseg render RUN_DIR [--pass N ...] [--mode side|perspective] [--color-by ...] [--size WxH]
    bladeseg movie RUN_DIR [--fps 20] [--size WxH] [--gif] [--from auto|frames|snapshots]
    bladeseg view (--preset NAME | SCENE.toml) [--size WxH] [--max-frames K] [--screenshot PNG]

A run with frames (``--frames-every``; the ``demo`` preset has them on) ends
with ``movie.mp4`` in its run directory; every run ends with ``ycm.png``.

Bad input gives one line on stderr (``bladeseg: error: ...``) and exit code 2;
an interrupted run (Ctrl-C) exits with 130 after writing its checkpoint.
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import math
import sys
from pathlib import Path
from typing import Optional, Sequence

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
MEASURED_RATES = ((3881, 3.4e6), (14790, 1.05e7))
"""Throughput [particle-steps/s] measured on 2 CPU cores in f64: the ``demo``
preset (3881 particles, 30 passes) and one full pass of ``h5.7-r2.5`` (14 790
particles). ``bladeseg presets`` interpolates in the particle count between
them and holds the larger value beyond (small systems pay more fixed cost per
step; larger ones were not measured)."""


def estimated_rate(n_particles: int) -> float:
    (n0, r0), (n1, r1) = MEASURED_RATES
    w = min(1.0, max(0.0, (n_particles - n0) / (n1 - n0)))
    return r0 + w * (r1 - r0)


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


def _one_line(message: str) -> str:
    lines = [part.strip() for part in str(message).splitlines() if part.strip()]
    return "; ".join(line.lstrip("- ") for line in lines) if lines else "unknown error"


# ---------------------------------------------------------------------------- run / resume

def _load_scene(args):
    from bladeseg import config as S
    if args.preset and args.scene:
        raise CliError("give either --preset NAME or a SCENE.toml, not both")
    if args.preset:
        scene = S.preset(args.preset)
    elif args.scene:
        path = Path(args.scene)
        if not path.exists():
            raise CliError(f"scene file {path} does not exist (or name a preset with --preset; "
                           f"'bladeseg presets' lists them)")
        scene = S.Scene.from_toml(path)
    else:
        raise CliError("name a scene: --preset NAME (see 'bladeseg presets') or a SCENE.toml file")
    overrides = list(args.set or [])
    for key in ("arch", "precision", "threads"):
        value = getattr(args, key)
        if value is not None:
            overrides.append(f"numerics.{key}={value}")
    if getattr(args, "passes", None) is not None:
        overrides.append(f"run.passes={args.passes}")
    if getattr(args, "frames_every", None) is not None:
        if not args.frames_every > 0:
            raise CliError(f"--frames-every must be a positive time in seconds, got {args.frames_every:g}")
        overrides.append(f"run.frames_every={args.frames_every!r}")
    return scene.with_overrides(overrides) if overrides else scene


def _start_runtime(numerics):
    from bladeseg import runtime
    try:
        return runtime.init(arch=numerics.arch, precision=numerics.precision, threads=numerics.threads)
    except (ValueError, RuntimeError) as err:
        raise CliError(str(err)) from None


def cmd_run(args) -> int:
    from bladeseg.sim import run as R
    scene = _load_scene(args)
    _start_runtime(scene.numerics)  # before anything builds Taichi fields
    progress = False if args.no_progress else None
    run = R.Run.create(scene, args.out, use_cache=not args.no_cache, overwrite=args.overwrite,
                       progress=progress, frames=_frame_options(args))
    run.make_movie = not args.no_movie
    run.run()
    print(f"run directory: {run.out_dir}")
    return 0


def parse_size(text: str, what: str = "--size") -> tuple:
    """``WIDTHxHEIGHT`` -> (width, height); ``WIDTH`` or ``WIDTHx`` -> (width, None)."""
    parts = str(text).lower().replace("*", "x").split("x")
    try:
        if len(parts) == 1 or (len(parts) == 2 and parts[1] == ""):
            width, height = int(parts[0]), None
        elif len(parts) == 2:
            width, height = int(parts[0]), int(parts[1])
        else:
            raise ValueError
    except ValueError:
        raise CliError(f"{what} wants WIDTHxHEIGHT in pixels (e.g. 1280x720), got {text!r}") from None
    if width < 16 or (height is not None and height < 16):
        raise CliError(f"{what} {text!r} is too small (at least 16x16 pixels)")
    return width, height


def _frame_options(args):
    if getattr(args, "no_frames", False):
        return False
    size = getattr(args, "frame_size", None)
    if not size:
        return True
    width, height = parse_size(size, "--frame-size")
    return {"width": width, "height": height}


def cmd_resume(args) -> int:
    from bladeseg.sim import run as R
    from bladeseg import config as S
    toml = Path(args.run_dir) / "scene.toml"
    if not toml.exists():
        raise CliError(f"{args.run_dir} is not a bladeseg run directory (no scene.toml)")
    scene = S.Scene.from_toml(toml)
    numerics = {k: getattr(args, k) for k in ("arch", "precision", "threads") if getattr(args, k) is not None}
    if numerics:
        scene = scene.with_overrides({f"numerics.{k}": v for k, v in numerics.items()})
    _start_runtime(scene.numerics)
    run = R.Run.resume(args.run_dir, passes=args.passes, numerics=numerics or None,
                       progress=False if args.no_progress else None, frames=_frame_options(args))
    run.make_movie = not args.no_movie
    run.run()
    print(f"run directory: {run.out_dir}")
    return 0


# ---------------------------------------------------------------------------- presets

def cmd_presets(args) -> int:
    from bladeseg import config as S
    rows = []
    for name in S.list_presets():
        scene = S.preset(name)
        c = S.estimate_counts(scene)
        steps = max(1, int(round(scene.L_z / (scene.blade.speed * scene.dt))))
        cost = c.total * steps
        rate = args.rate or estimated_rate(c.total)
        rows.append((name, c.large, c.small, c.wall, c.blade, c.total, steps, cost, cost / rate,
                     scene.run.passes, S.preset_description(name)))
    header = ("preset", "large", "small", "wall", "blade", "total", "steps/pass", "p-steps/pass",
              "wall/pass", "passes")
    table = [header] + [(r[0], *(f"{v:d}" for v in r[1:7]), f"{r[7]:.3g}", _duration(r[8]), str(r[9]))
                        for r in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]
    for k, row in enumerate(table):
        print("  ".join(cell.ljust(w) if i == 0 else cell.rjust(w) for i, (cell, w) in enumerate(zip(row, widths))))
        if k == 0:
            print("  ".join("-" * w for w in widths))
    how = (f"{args.rate:.3g} particle-steps/s (--rate)" if args.rate else
           "throughputs measured on 2 CPU cores in f64 (3.4e6 particle-steps/s for demo, 1.05e7 for "
           "one pass of h5.7-r2.5; --rate to override)")
    print(f"\nwall/pass estimated at {how}; a GPU runs large beds faster. Settling is extra (cached).")
    if args.describe:
        print()
        for r in rows:
            print(f"{r[0]}: {r[10]}")
    return 0


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} d"


# ---------------------------------------------------------------------------- fit

def cmd_fit(args) -> int:
    from bladeseg.sim import run as R
    run_dir = Path(args.run_dir)
    if not (run_dir / "metrics.csv").exists():
        raise CliError(f"{run_dir} has no metrics.csv (not a bladeseg run directory?)")
    fit = R.refit(run_dir)
    rows = R.read_metrics(run_dir)
    plot = run_dir / "ycm.png"
    _plot_fit(rows, fit, plot)
    print(fit.get("verdict", "n/a"))
    print(f"wrote {run_dir / 'fit.json'} and {plot}")
    return 0


def _plot_fit(rows, fit, path: Path):
    from bladeseg.sim.run import plot_ycm
    plot_ycm(rows, fit, path)


# ---------------------------------------------------------------------------- validate / bench / render

def cmd_validate(args) -> int:
    from bladeseg.studies import validate as V
    names = args.case or None
    known = getattr(V, "CASES", None)
    if names and known is not None:
        unknown = [n for n in names if n not in known]
        if unknown:
            import difflib
            guess = difflib.get_close_matches(unknown[0], list(known), n=1)
            hint = f"; did you mean {guess[0]!r}?" if guess else ""
            raise CliError(f"unknown validation case {unknown[0]!r}{hint} (cases: {', '.join(known)})")
    from bladeseg import runtime
    runtime.init(arch=args.arch, precision=args.precision, threads=args.threads)
    checks = V.run_all(names)
    if args.json:
        print(json.dumps([_clean(c.to_dict()) for c in checks], indent=2))
    else:
        width = max([len(f"{c.case}: {c.quantity}") for c in checks] + [10])
        print(f"{'check'.ljust(width)}  {'expected':>12}  {'measured':>12}  {'error':>9}  {'tolerance':>9}  result")
        for c in checks:
            label = f"{c.case}: {c.quantity}".ljust(width)
            print(f"{label}  {c.expected:12.6g}  {c.measured:12.6g}  {c.error:9.3g}  {c.tolerance:9.3g}  "
                  f"{'pass' if c.passed else 'FAIL'}")
        n_fail = sum(not c.passed for c in checks)
        print(f"{len(checks) - n_fail}/{len(checks)} checks passed")
    return 1 if any(not c.passed for c in checks) else 0


def _clean(d):
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def cmd_bench(args, rest) -> int:
    if args.what != "engine":
        raise CliError(f"unknown benchmark {args.what!r}; available: engine")
    from bladeseg.studies import bench
    result = bench.main(list(rest))
    return int(result) if isinstance(result, int) else 0


def cmd_render(name: str, rest) -> int:
    if importlib.util.find_spec("bladeseg.cli.render") is None:
        print(f"bladeseg {name}: rendering is not installed in this version of bladeseg "
              f"(no bladeseg.cli.render module)", file=sys.stderr)
        return EXIT_USAGE
    module = importlib.import_module("bladeseg.cli.render")
    result = module.main([name, *rest])
    return int(result) if isinstance(result, int) else 0


# ---------------------------------------------------------------------------- parser

class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.print_usage(sys.stderr)
        raise CliError(message)


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="bladeseg", description="DEM simulation of size segregation by a moving "
                                              "subsurface blade.")
    ap.add_argument("--version", action="store_true", help="print the version and exit")
    sub = ap.add_subparsers(dest="command", parser_class=_Parser)

    def numerics(p):
        p.add_argument("--arch", choices=("cpu", "cuda", "vulkan", "metal", "gpu"),
                       help="Taichi backend (overrides numerics.arch)")
        p.add_argument("--precision", choices=("f64", "f32"), help="overrides numerics.precision")
        p.add_argument("--threads", type=int, help="CPU threads (overrides numerics.threads)")
        p.add_argument("--no-progress", action="store_true", help="no live progress bar (log lines only)")

    def frame_flags(p):
        p.add_argument("--frame-size", metavar="WxH", help="frame size in pixels (default 1280 wide, "
                       "the height fitted to the bed)")
        p.add_argument("--no-frames", action="store_true", help="write no frames even if the scene "
                       "sets run.frames_every")
        p.add_argument("--no-movie", action="store_true", help="do not assemble movie.mp4 from the "
                       "frames at the end")

    p = sub.add_parser("run", help="settle (cached), drive the blade, record every pass")
    p.add_argument("scene", nargs="?", help="scene TOML file")
    p.add_argument("--preset", help="preset scene name ('bladeseg presets' lists them)")
    p.add_argument("--passes", type=int, help="number of passes (overrides run.passes)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scene key, "
                   "e.g. --set blade.height_ratio=5 (repeatable)")
    p.add_argument("--out", help="run directory (default outputs/<scene name>)")
    p.add_argument("--no-cache", action="store_true", help="settle afresh, do not read or write the bed cache")
    p.add_argument("--overwrite", action="store_true", help="replace a run already in the run directory")
    p.add_argument("--frames-every", type=float, metavar="DT",
                   help="write a PNG frame into RUN_DIR/frames every DT simulated seconds "
                        "(overrides run.frames_every)")
    frame_flags(p)
    numerics(p)

    p = sub.add_parser("resume", help="continue a stopped or killed run from its checkpoint")
    p.add_argument("run_dir")
    p.add_argument("--passes", type=int, help="new total number of passes")
    frame_flags(p)
    numerics(p)

    p = sub.add_parser("presets", help="list the preset scenes with their cost")
    p.add_argument("--rate", type=float, default=None,
                   help="throughput for the estimates, particle-steps/s (default: measured rates)")
    p.add_argument("--describe", action="store_true", help="also print each preset's description")

    p = sub.add_parser("fit", help="refit Y_CM(N) of a run, write fit.json and ycm.png")
    p.add_argument("run_dir")

    p = sub.add_parser("validate", help="engine checks against analytic results")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--case", action="append", help="run only this case (repeatable)")
    p.add_argument("--arch", choices=("cpu", "cuda", "vulkan", "metal", "gpu"), default="cpu")
    p.add_argument("--precision", choices=("f64", "f32"), default="f64")
    p.add_argument("--threads", type=int, default=None)

    p = sub.add_parser("bench", help="benchmarks: 'bladeseg bench engine --help'")
    p.add_argument("what", help="engine")

    for name, text in (("render", "render frames of a run"), ("movie", "make a movie of a run"),
                       ("view", "interactive viewer"),
                       ("study", "accuracy against wall time: 'bladeseg study accuracy --help'")):
        sub.add_parser(name, help=text, add_help=False)
    return ap


PASSTHROUGH = {"bench", "render", "movie", "view", "study"}


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        return _main(argv)
    except CliError as err:
        print(f"bladeseg: error: {_one_line(err)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as err:
        msg = str(err) or "interrupted"
        print(f"bladeseg: {_one_line(msg)}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (ValueError, FileNotFoundError, IsADirectoryError, PermissionError) as err:
        # scene validation, unknown keys and presets, run-directory problems
        print(f"bladeseg: error: {_one_line(err)}", file=sys.stderr)
        return EXIT_USAGE
    except RuntimeError as err:
        if type(err).__name__ in ("InvalidStateError", "CapacityError"):
            # the simulation failed; the run directory keeps its last checkpoint
            print(f"bladeseg: simulation failed: {_one_line(err)}", file=sys.stderr)
            return 1
        raise


def _main(argv) -> int:
    parser = build_parser()
    # Commands that forward their arguments: split before argparse sees them.
    if argv and argv[0] in PASSTHROUGH:
        command, rest = argv[0], argv[1:]
        if command == "bench":
            if not rest or rest[0].startswith("-"):
                if rest and rest[0] in ("-h", "--help"):
                    print("usage: bladeseg bench engine [options]  (see 'bladeseg bench engine --help')")
                    return 0
                raise CliError("name a benchmark: bladeseg bench engine [options]")
            return cmd_bench(argparse.Namespace(what=rest[0]), rest[1:])
        if command == "study":
            from bladeseg.studies import accuracy as study
            return int(study.main(rest) or 0)
        return cmd_render(command, rest)
    args = parser.parse_args(argv)
    if args.version:
        from bladeseg import __version__
        print(__version__)
        return 0
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    handler = {"run": cmd_run, "resume": cmd_resume, "presets": cmd_presets, "fit": cmd_fit,
               "validate": cmd_validate}[args.command]
    return handler(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
