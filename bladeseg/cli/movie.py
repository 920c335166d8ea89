"""``bladeseg movie``: assemble a run's movie.

    bladeseg movie RUN_DIR [--fps 20] [--size WxH] [--gif] [--from auto|frames|snapshots]
                           [--mode ...] [--color-by ...] [--backend ...] [--out FILE]

Writes ``RUN_DIR/movie.mp4`` (and ``movie.gif`` with ``--gif``) from the run's
frames (``frames/``) when it has them, else from its snapshots, rendered on
the fly (one frame per saved pass; :func:`bladeseg.viz.movie.write_run_movie`).
"""
from __future__ import annotations

from bladeseg.cli.common import UsageError, one_line, parse_size
from bladeseg.cli.render import run_dir_arg
from bladeseg.viz.colours import COLOR_BY
from bladeseg.viz.ggui import BACKENDS
from bladeseg.viz.renderer import MODES

__all__ = ["register", "run"]


def register(subparsers):
    description = "assemble RUN_DIR/movie.mp4 from the run's frames (or its snapshots)"
    p = subparsers.add_parser("movie", help=description, description=description,
                              examples=(("bladeseg movie outputs/demo", "RUN_DIR/movie.mp4 from its frames"),
                                        ("bladeseg movie outputs/demo --from snapshots --gif", "from the snapshots, "
                                                                                              "and a GIF")))
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run directory (with frames/ or snapshots/)")
    p.add_argument("--fps", type=float, default=20.0, help="frames per second (default 20)")
    p.add_argument("--size", help="WIDTHxHEIGHT of the movie (default: the frames' size)")
    p.add_argument("--gif", action="store_true", help="also write movie.gif")
    p.add_argument("--from", dest="source", default="auto", choices=("auto", "frames", "snapshots"),
                   help="frames (frames/), snapshots (rendered now), or auto: frames when there are any")
    p.add_argument("--mode", default="side", choices=MODES, help="snapshots only")
    p.add_argument("--color-by", default="species", choices=COLOR_BY, help="snapshots only")
    p.add_argument("--backend", default="auto", choices=BACKENDS, help="snapshots only")
    p.add_argument("--out", help="output file (default RUN_DIR/movie.mp4)")
    p.set_defaults(handler=run)


def run(args) -> int:
    from bladeseg.viz.movie import write_run_movie
    if not args.fps > 0:
        raise UsageError(f"--fps must be positive, got {args.fps:g}")
    run_dir = run_dir_arg(args.run_dir)
    size = None
    if args.size:
        size = parse_size(args.size)
        if size[1] is None:
            raise UsageError("--size wants WIDTHxHEIGHT for a movie")
    from bladeseg.io.lock import holding_for
    try:
        with holding_for(run_dir, args.out):  # no other process writes the run directory meanwhile
            result = write_run_movie(run_dir, args.out, fps=args.fps, size=size, source=args.source,
                                     gif=args.gif, mode=args.mode, color_by=args.color_by, backend=args.backend)
    except (FileNotFoundError, ValueError, KeyError) as err:
        raise UsageError(one_line(err.args[0] if isinstance(err, KeyError) and err.args else err)) from None
    names = " and ".join(str(p) for p in result["paths"])
    print(f"wrote {names}: {result['frames']} frames from the {result['source']} at {args.fps:g} fps")
    return 0
