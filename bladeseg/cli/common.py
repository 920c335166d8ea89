"""What every ``bladeseg`` subcommand shares: exit codes, the usage error,
one-line messages, scene loading from flags, sizes, the runtime start.

Every subcommand is a module of :mod:`bladeseg.cli` with ``register(subparsers)``
(adds its parser and ``set_defaults(handler=run)``) and ``run(args) -> int``.
Every parser's ``--help`` ends with its examples and the exit codes of
:data:`EXIT_CODES` (:class:`ArgumentParser`), so no command can leave them out
or state them differently.
"""
from __future__ import annotations

import argparse
import textwrap
from pathlib import Path

from bladeseg.errors import UsageError
from bladeseg.backends import ARCHES, PRECISIONS

__all__ = ["EXIT_DONE", "EXIT_FAILED", "EXIT_USAGE", "EXIT_HANGUP", "EXIT_INTERRUPTED", "EXIT_TERMINATED",
           "EXIT_BROKEN_PIPE", "EXIT_CODES", "exit_codes_text", "examples_text", "UsageError", "one_line", "load_scene",
           "start_runtime", "parse_size", "add_numerics_flags", "add_scene_flags", "ArgumentParser", "help_handler"]

EXIT_DONE = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_HANGUP = 129        # 128 + SIGHUP (1): the shell's status of a command stopped by that signal
EXIT_INTERRUPTED = 130   # 128 + SIGINT (2)
EXIT_BROKEN_PIPE = 141   # 128 + SIGPIPE (13): the reader went away (bladeseg presets | head)
EXIT_TERMINATED = 143    # 128 + SIGTERM (15)

EXIT_CODES = (
    (EXIT_DONE, "done"),
    (EXIT_FAILED, "the simulation failed (the run directory keeps its last checkpoint)"),
    (EXIT_USAGE, "bad input or refused: one line on stderr says why and what to do, nothing is lost; "
                 "a command named without its subcommand prints its help"),
    (EXIT_HANGUP, "stopped by SIGHUP (the terminal closed), after the checkpoint"),
    (EXIT_INTERRUPTED, "stopped by Ctrl-C (SIGINT), after the checkpoint"),
    (EXIT_TERMINATED, "stopped by SIGTERM (kill, a batch job's end), after the checkpoint"),
    (EXIT_BROKEN_PIPE, "the reader of the output went away (bladeseg presets | head)"),
)
"""Every exit status of ``bladeseg`` and what it means; ``--help`` lists them."""
HELP_WIDTH = 78
"""Columns of the examples and exit-status blocks of the help."""


def exit_codes_text(notes=None) -> str:
    """The exit codes as the help's last block; ``notes`` (code -> text) states
    what a code means for one command (``validate``: 1 when a check failed)."""
    notes = notes or {}
    return "exit status:\n" + "".join(
        "\n".join(textwrap.wrap(notes.get(code, meaning), HELP_WIDTH, initial_indent=f"  {code:<4d} ",
                                subsequent_indent=" " * 7)) + "\n" for code, meaning in EXIT_CODES)


def examples_text(examples) -> str:
    """``(command, what it does)`` pairs as the help's examples block: what
    it does as a shell comment above the command, so each can be pasted."""
    lines = ["examples:"]
    for command, what in examples:
        lines += textwrap.wrap(what, HELP_WIDTH, initial_indent="  # ", subsequent_indent="  # ") if what else []
        lines.append(f"  {command}")
    return "\n".join(lines) + "\n"


class ArgumentParser(argparse.ArgumentParser):
    """argparse that raises :class:`UsageError` (one line, exit 2) instead of
    exiting, and whose help ends with ``examples`` (``(command, what it does)``
    pairs, shown as written) and the exit codes (``exit_notes``: see
    :func:`exit_codes_text`)."""

    def __init__(self, *args, examples=(), exit_notes=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.examples = tuple(examples)
        self.exit_notes = dict(exit_notes or {})

    def error(self, message):
        raise UsageError(f"{self.prog}: {message}")

    def format_help(self) -> str:
        text = super().format_help().rstrip("\n") + "\n\n"
        if self.examples:
            text += examples_text(self.examples) + "\n"
        return text + exit_codes_text(self.exit_notes)


def help_handler(parser):
    """The handler of a command group named without its subcommand
    (``bladeseg study``): print the group's help, exit status 2."""
    def show_help(args) -> int:
        parser.print_help()
        return EXIT_USAGE
    return show_help


def one_line(message) -> str:
    """A (possibly multi-line) message as one line."""
    lines = [part.strip() for part in str(message).splitlines() if part.strip()]
    # drop list bullets ("- item"), keep flags ("--size ...")
    return "; ".join(line[2:] if line.startswith("- ") else line for line in lines) if lines else "unknown error"


def add_scene_flags(p):
    """``SCENE.toml``, ``--preset``, ``--set`` (repeatable)."""
    p.add_argument("scene", nargs="?", metavar="SCENE.toml", help="scene TOML file (instead of --preset; "
                   "'bladeseg scene --preset NAME > SCENE.toml' writes one to edit)")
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
