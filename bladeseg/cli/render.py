"""``bladeseg render``, ``bladeseg movie`` and ``bladeseg view``.

    bladeseg render RUN_DIR [--pass N ...] [--mode side|perspective] [--color-by species|speed|displacement]
                            [--size WxH] [--backend auto|ggui|numpy] [--out DIR]
    bladeseg movie RUN_DIR [--fps 20] [--size WxH] [--gif] [--from auto|frames|snapshots]
                           [--mode ...] [--color-by ...] [--out FILE]
    bladeseg view (--preset NAME | SCENE.toml) [--size WxH] [--max-frames K] [--screenshot PNG] ...

``render`` re-renders saved snapshots (``snapshots/pass_NNNN.npz``) into
``RUN_DIR/renders/pass_NNNN.png`` (``pass_NNNN_<mode>_<color>.png`` for other
modes and colourings), every pass by default. The framing is the run's: the y
range of the settled bed (N = 0 snapshot); a side view's height fits the bed
strip unless ``--size`` gives one; displacement is measured from N = 0.

``movie`` writes ``RUN_DIR/movie.mp4`` (and ``movie.gif`` with ``--gif``)
from the run's frames (``frames/``) when it has them, else from its
snapshots, rendered on the fly (one frame per saved pass).

``view`` opens a window and runs the scene live; see :mod:`bladeseg.live`.
Errors are one line on stderr with exit code 2.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.print_usage(sys.stderr)
        raise _UsageError(message)


class _UsageError(Exception):
    pass


def _size(text):
    from bladeseg.cli import CliError, parse_size
    try:
        return parse_size(text)
    except CliError as err:
        raise _UsageError(str(err)) from None


def _run_dir(text) -> Path:
    path = Path(text)
    if not path.is_dir():
        raise _UsageError(f"{path} is not a directory (give a bladeseg run directory)")
    if not (path / "scene.toml").exists() and not (path / "snapshots").is_dir() and not (path / "frames").is_dir():
        raise _UsageError(f"{path} is not a bladeseg run directory (no scene.toml, snapshots or frames)")
    return path


def render_passes(run_dir, passes=None, *, mode="side", color_by="species", size=None, backend="auto",
                  out_dir=None) -> list[Path]:
    """Render the snapshots of ``passes`` (default all) of a run into
    ``out_dir`` (default ``RUN_DIR/renders``); returns the PNG paths."""
    import imageio.v3 as iio
    from bladeseg.viz import frames as F
    run_dir = Path(run_dir)
    available = {int(p.stem[5:]): p for p in F.snapshot_paths(run_dir)}
    if not available:
        raise FileNotFoundError(f"{run_dir} has no snapshots (snapshots/pass_NNNN.npz)")
    if passes:
        missing = [n for n in passes if n not in available]
        if missing:
            raise FileNotFoundError(f"no snapshot of pass {missing[0]} in {run_dir / 'snapshots'} "
                                    f"(saved passes: {_ranges(sorted(available))})")
        chosen = [available[n] for n in passes]
    else:
        chosen = [available[n] for n in sorted(available)]
    out_dir = Path(out_dir) if out_dir is not None else run_dir / "renders"
    out_dir.mkdir(parents=True, exist_ok=True)
    width, height = size if size else (F.DEFAULT_WIDTH, None)
    suffix = "" if (mode, color_by) == ("side", "species") else f"_{mode}_{color_by}"
    written = []
    images = F.snapshot_frames(run_dir, chosen, width=width, height=height, mode=mode, color_by=color_by,
                               backend=backend, label=F._run_name(run_dir))
    for path, image in zip(chosen, images):
        target = out_dir / f"{path.stem}{suffix}.png"
        iio.imwrite(target, image)
        written.append(target)
    return written


def _ranges(numbers) -> str:
    if not numbers:
        return "none"
    parts, start, prev = [], numbers[0], numbers[0]
    for n in numbers[1:] + [None]:
        if n is not None and n == prev + 1:
            prev = n
            continue
        parts.append(f"{start}" if start == prev else f"{start}-{prev}")
        if n is not None:
            start = prev = n
    return ", ".join(parts)


def cmd_render(argv) -> int:
    from bladeseg.viz.renderer import BACKENDS, COLOR_BY, MODES
    p = _Parser(prog="bladeseg render", description="re-render a run's saved snapshots into RUN_DIR/renders")
    p.add_argument("run_dir")
    p.add_argument("--pass", dest="passes", type=int, action="append", metavar="N",
                   help="pass to render (repeatable; default: every saved pass)")
    p.add_argument("--mode", default="side", choices=MODES)
    p.add_argument("--color-by", default="species", choices=COLOR_BY)
    p.add_argument("--size", help="WIDTHxHEIGHT (default 1280 wide; side view: height fitted to the bed)")
    p.add_argument("--backend", default="auto", choices=BACKENDS)
    p.add_argument("--out", help="output directory (default RUN_DIR/renders)")
    args = p.parse_args(argv)
    run_dir = _run_dir(args.run_dir)
    size = _size(args.size) if args.size else None
    written = render_passes(run_dir, args.passes, mode=args.mode, color_by=args.color_by, size=size,
                            backend=args.backend, out_dir=args.out)
    print(f"wrote {len(written)} frame{'s' if len(written) != 1 else ''} into {written[0].parent}")
    return 0


def cmd_movie(argv) -> int:
    from bladeseg.viz.renderer import BACKENDS, COLOR_BY, MODES
    from bladeseg.viz import frames as F
    p = _Parser(prog="bladeseg movie", description="assemble RUN_DIR/movie.mp4 from the run's frames "
                                                  "(or its snapshots)")
    p.add_argument("run_dir")
    p.add_argument("--fps", type=float, default=20.0, help="frames per second (default 20)")
    p.add_argument("--size", help="WIDTHxHEIGHT of the movie (default: the frames' size)")
    p.add_argument("--gif", action="store_true", help="also write movie.gif")
    p.add_argument("--from", dest="source", default="auto", choices=("auto", "frames", "snapshots"),
                   help="frames (frames/), snapshots (rendered now), or auto: frames when there are any")
    p.add_argument("--mode", default="side", choices=MODES, help="snapshots only")
    p.add_argument("--color-by", default="species", choices=COLOR_BY, help="snapshots only")
    p.add_argument("--backend", default="auto", choices=BACKENDS, help="snapshots only")
    p.add_argument("--out", help="output file (default RUN_DIR/movie.mp4)")
    args = p.parse_args(argv)
    if not args.fps > 0:
        raise _UsageError(f"--fps must be positive, got {args.fps:g}")
    run_dir = _run_dir(args.run_dir)
    size = None
    if args.size:
        size = _size(args.size)
        if size[1] is None:
            raise _UsageError("--size wants WIDTHxHEIGHT for a movie")
    result = F.write_run_movie(run_dir, args.out, fps=args.fps, size=size, source=args.source, gif=args.gif,
                               mode=args.mode, color_by=args.color_by, backend=args.backend)
    names = " and ".join(str(p) for p in result["paths"])
    print(f"wrote {names}: {result['frames']} frames from the {result['source']} at {args.fps:g} fps")
    return 0


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in ("render", "movie", "view"):
        print("usage: bladeseg (render|movie|view) ...", file=sys.stderr)
        return EXIT_USAGE
    command, rest = argv[0], argv[1:]
    try:
        if command == "render":
            return cmd_render(rest)
        if command == "movie":
            return cmd_movie(rest)
        from bladeseg.viz import live
        return live.main(rest)
    except _UsageError as err:
        print(f"bladeseg {command}: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except (FileNotFoundError, ValueError, KeyError) as err:
        from bladeseg.cli import _one_line
        message = err.args[0] if isinstance(err, KeyError) and err.args else err
        print(f"bladeseg {command}: error: {_one_line(message)}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
