"""``bladeseg render``: re-render a run's saved snapshots.

    bladeseg render RUN_DIR [--pass N ...] [--mode side|perspective] [--color-by species|speed|displacement]
                            [--size WxH] [--backend auto|ggui|numpy] [--out DIR]

Snapshots (``snapshots/pass_NNNN.npz``) become ``RUN_DIR/renders/pass_NNNN.png``
(``pass_NNNN_<mode>_<color>.png`` for other modes and colourings), every pass
by default. The framing is the run's: the y range of the settled bed (N = 0
snapshot); a side view's height fits the bed strip unless ``--size`` gives
one; displacement is measured from N = 0 (:func:`bladeseg.viz.snapshots.render_passes`).
"""
from __future__ import annotations

from pathlib import Path

from bladeseg.cli.common import UsageError, one_line, parse_size
from bladeseg.viz.colours import COLOR_BY
from bladeseg.viz.ggui import BACKENDS
from bladeseg.viz.renderer import MODES

__all__ = ["register", "run", "run_dir_arg"]


def register(subparsers):
    p = subparsers.add_parser("render", help="re-render a run's saved snapshots into RUN_DIR/renders",
                              description="re-render a run's saved snapshots into RUN_DIR/renders",
                              examples=(("bladeseg render outputs/demo --pass 30", "the last pass of the demo"),
                                        ("bladeseg render outputs/demo --mode perspective --color-by speed", "")))
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run directory (its snapshots/ are rendered)")
    p.add_argument("--pass", dest="passes", type=int, action="append", metavar="N",
                   help="pass to render (repeatable; default: every saved pass)")
    p.add_argument("--mode", default="side", choices=MODES)
    p.add_argument("--color-by", default="species", choices=COLOR_BY)
    p.add_argument("--size", help="WIDTHxHEIGHT (default 1280 wide; side view: height fitted to the bed)")
    p.add_argument("--backend", default="auto", choices=BACKENDS)
    p.add_argument("--out", help="output directory (default RUN_DIR/renders)")
    p.set_defaults(handler=run)


def run_dir_arg(text) -> Path:
    """A run directory named on the command line (one with a scene, snapshots or frames)."""
    path = Path(text)
    if not path.is_dir():
        raise UsageError(f"{path} is not a directory (give a bladeseg run directory)")
    if not (path / "scene.toml").exists() and not (path / "snapshots").is_dir() and not (path / "frames").is_dir():
        raise UsageError(f"{path} is not a bladeseg run directory (no scene.toml, snapshots or frames)")
    return path


def run(args) -> int:
    from bladeseg.viz.snapshots import render_passes
    run_dir = run_dir_arg(args.run_dir)
    size = parse_size(args.size) if args.size else None
    from bladeseg.io.lock import holding_for
    try:
        with holding_for(run_dir, args.out):  # no other process writes the run directory meanwhile
            written = render_passes(run_dir, args.passes, mode=args.mode, color_by=args.color_by, size=size,
                                    backend=args.backend, out_dir=args.out)
    except (FileNotFoundError, ValueError, KeyError) as err:
        raise UsageError(one_line(err.args[0] if isinstance(err, KeyError) and err.args else err)) from None
    print(f"wrote {len(written)} frame{'s' if len(written) != 1 else ''} into {written[0].parent}")
    return 0

