"""Work in a fresh process: a Taichi runtime is one per process, with one
arch, precision and thread count, so a benchmark configuration or a study
variant in another precision runs as ``python -m <module> worker ...``.

The protocol: the worker prints its result as one JSON object on the last
non-empty line of its stdout (anything before it, e.g. Taichi's banner, is
ignored) and exits 0; stderr is for its log.
"""
from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
from typing import Callable, Sequence

__all__ = ["WORKER_COMMAND", "run_worker", "serve"]

WORKER_COMMAND = "worker"
"""The hidden first argument that makes a module's ``__main__`` run as a worker."""


def run_worker(module: str, args: Sequence[str], timeout: float | None = None, tail_chars: int = 4000):
    """Run ``python -m <module> worker <args>`` in a fresh process and return
    the JSON result it prints. RuntimeError, naming the command and showing
    the end of its stderr, when it fails or prints no JSON."""
    cmd = [sys.executable, "-m", module, WORKER_COMMAND, *map(str, args)]
    shown = shlex.join(["python", "-m", module, WORKER_COMMAND, *map(str, args)])
    proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ), timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"worker `{shown}` failed (exit {proc.returncode}):\n{proc.stderr[-tail_chars:]}")
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    try:
        return json.loads(lines[-1])
    except (IndexError, json.JSONDecodeError):
        raise RuntimeError(f"worker `{shown}` printed no JSON result; its output ended with:\n"
                           f"{proc.stdout[-tail_chars:]}{proc.stderr[-tail_chars:]}") from None


def serve(argv: Sequence[str], work: Callable[[Sequence[str]], dict], usage: str) -> int:
    """The ``__main__`` of a module with a worker: ``worker ARGS...`` calls
    ``work(ARGS)`` and prints its result as the JSON line :func:`run_worker`
    reads; anything else prints ``usage`` (the public command) and returns 2."""
    argv = list(argv)
    if not argv or argv[0] != WORKER_COMMAND:
        print(f"this module runs only as a worker; use {usage}", file=sys.stderr)
        return 2
    result = work(argv[1:])
    sys.stdout.write(json.dumps(result) + "\n")
    sys.stdout.flush()
    return 0
