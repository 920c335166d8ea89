"""``bladeseg scene``: a complete, commented scene file on stdout.

    bladeseg scene (--preset NAME | SCENE.toml) [--set key=value ...] > my_scene.toml

Every key of the resolved scene with its unit and meaning
(:meth:`bladeseg.config.Scene.to_toml_string`; unset optional keys as
comments), under a header saying where it came from, what it costs and how
to run it. ``bladeseg run my_scene.toml`` reads it back to the same scene.
No Taichi runtime is started.
"""
from __future__ import annotations

import sys
import textwrap

from bladeseg.cli.common import add_scene_flags, load_scene

__all__ = ["register", "run", "scene_file_text"]

EXAMPLES = (
    ("bladeseg scene --preset demo > my_scene.toml", "the demo's scene, every key commented"),
    ("bladeseg run my_scene.toml", "runs exactly what --preset demo runs"),
    ("bladeseg scene --preset h5.7-r2.5 --set blade.speed=0.2 > fast.toml", "a study case with one key changed"),
    ("bladeseg scene outputs/demo/scene.toml", "a run's scene, with its comments"),
)


def register(subparsers):
    description = ("Print a complete scene file (TOML) to stdout: every key with its unit and meaning, unset "
                   "optional keys as comments, a header with its cost and how to run it. Edit it and run it "
                   "with 'bladeseg run FILE.toml'.")
    p = subparsers.add_parser("scene", help="print a complete, commented scene file (start a custom scene here)",
                              description=description, examples=EXAMPLES)
    add_scene_flags(p)
    p.set_defaults(handler=run)


def scene_file_text(scene, source: str) -> str:
    """The scene file: a header (``source``: the command that made it; the
    estimated cost; how to run it), then every key."""
    from bladeseg.cli.estimate import run_estimate
    from bladeseg.config import estimate_counts
    c = estimate_counts(scene)
    source = " ".join(str(source).split())  # one comment line, whatever the file name holds
    header = [
        f"# bladeseg scene {scene.name!r}, written by: {source}",
        "# Run it:  bladeseg run THIS_FILE.toml [--passes N] [--out DIR]   (default run directory: outputs/<name>)",
        "# Edit any value; each key's comment gives its unit in [brackets] and its meaning. An unset optional key",
        "# is a comment (remove the '#' and give a value to set it). Checked when read: bladeseg refuses",
        "# unknown keys and values that cannot work, naming the key.",
        *textwrap.wrap(f"{c.total} particles ({c.large} large, {c.small} small, {c.wall} wall, {c.blade} "
                       f"blade), {scene.steps_per_pass} steps per pass; {run_estimate(scene).line()}; a bed "
                       f"already in the cache is not settled again.", 104, initial_indent="# ",
                       subsequent_indent="# "),
        "",
    ]
    return "\n".join(header) + scene.to_toml_string()


def run(args) -> int:
    scene = load_scene(args)
    given = [f"--preset {args.preset}"] if args.preset else [args.scene]
    given += [f"--set {item}" for item in args.set or ()]
    sys.stdout.write(scene_file_text(scene, "bladeseg scene " + " ".join(given)))
    return 0
