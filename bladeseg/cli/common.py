"""What every ``bladeseg`` subcommand shares: exit codes, the usage error,
one-line messages, scene loading from flags, sizes, the runtime start.

Every subcommand is a module of :mod:`bladeseg.cli` with ``register(subparsers)``
(adds its parser and ``set_defaults(handler=run)``) and ``run(args) -> int``.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from bladeseg.errors import UsageError
from bladeseg.backends import ARCHES, PRECISIONS

__all__ = ["EXIT_USAGE", "EXIT_INTERRUPTED", "EXIT_FAILED", "UsageError", "one_line", "load_scene",
           "start_runtime", "parse_size", "add_numerics_flags", "add_scene_flags", "ArgumentParser"]

EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class ArgumentParser(argparse.ArgumentParser):
    """argparse that raises :class:`UsageError` (one line, exit 2) instead of exiting."""

    def error(self, message):
        raise UsageError(f"{self.prog}: {message}")


def one_line(message) -> str:
    """A (possibly multi-line) message as one line."""
    lines = [part.strip() for part in str(message).splitlines() if part.strip()]
    # drop list bullets ("- item"), keep flags ("--size ...")
    return "; ".join(line[2:] if line.startswith("- ") else line for line in lines) if lines else "unknown error"


def add_scene_flags(p):
    """``SCENE.toml``, ``--preset``, ``--set`` (repeatable)."""
    p.add_argument("scene", nargs="?", help="scene TOML file")
    p.add_argument("--preset", help="preset scene name ('bladeseg presets' lists them)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scene key, "
                   "e.g. --set blade.height_ratio=5 (repeatable)")


def add_numerics_flags(p, progress: bool = True):
    """``--arch``, ``--precision``, ``--threads`` (and ``--no-progress``)."""
    p.add_argument("--arch", choices=ARCHES, help="Taichi backend (overrides numerics.arch)")
    p.add_argument("--precision", choices=PRECISIONS, help="overrides numerics.precision")
    p.add_argument("--threads", type=int, help="CPU threads (overrides numerics.threads)")
    if progress:
        p.add_argument("--no-progress", action="store_true", help="no live progress bar (log lines only)")


def load_scene(args):
    """The scene named by ``args`` (``--preset`` or ``scene``), with ``--set``,
    numerics flags, ``--passes`` and ``--frames-every`` applied."""
    from bladeseg import config
    preset, scene_file = getattr(args, "preset", None), getattr(args, "scene", None)
    if preset and scene_file:
        raise UsageError("give either --preset NAME or a SCENE.toml, not both")
    if preset:
        scene = config.preset(preset)
    elif scene_file:
        path = Path(scene_file)
        if not path.exists():
            raise UsageError(f"scene file {path} does not exist (or name a preset with --preset; "
                             f"'bladeseg presets' lists them)")
        scene = config.Scene.from_toml(path)
    else:
        raise UsageError("name a scene: --preset NAME (see 'bladeseg presets') or a SCENE.toml file")
    overrides = list(getattr(args, "set", None) or [])
    for key in ("arch", "precision", "threads"):
        value = getattr(args, key, None)
        if value is not None:
            overrides.append(f"numerics.{key}={value}")
    if getattr(args, "passes", None) is not None:
        overrides.append(f"run.passes={args.passes}")
    if getattr(args, "frames_every", None) is not None:
        if not args.frames_every > 0:
            raise UsageError(f"--frames-every must be a positive time in seconds, got {args.frames_every:g}")
        overrides.append(f"run.frames_every={args.frames_every!r}")
    return scene.with_overrides(overrides) if overrides else scene


def start_runtime(numerics):
    """Start the one Taichi runtime of this process for a scene's numerics."""
    from bladeseg import runtime
    try:
        return runtime.init(arch=numerics.arch, precision=numerics.precision, threads=numerics.threads)
    except (ValueError, RuntimeError) as err:
        raise UsageError(str(err)) from None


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
        raise UsageError(f"{what} wants WIDTHxHEIGHT in pixels (e.g. 1280x720), got {text!r}") from None
    if width < 16 or (height is not None and height < 16):
        raise UsageError(f"{what} {text!r} is too small (at least 16x16 pixels)")
    return width, height
