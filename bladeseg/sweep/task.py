"""One run of a sweep, as its own process (Taichi allows one runtime per process).

:func:`run_task` is what every executor calls, on this machine or on a Dask
worker: it looks at the run directory and does what continues it exactly:
nothing if the run is complete, ``bladeseg resume`` if it holds a run
(resume also starts a run stopped while settling, and refuses, failing the
task with its reason, whatever it cannot continue exactly), ``bladeseg run``
otherwise; never ``--overwrite``. A task that is run twice, or retried after
its worker died, therefore neither repeats nor loses a pass. The child process is killed if the process
that started it dies (Linux), so a retried task never meets an orphan still
writing the same directory.

The task is a plain dict (picklable, JSON-able) made by :func:`task_spec`.
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Optional

__all__ = ["task_spec", "run_task", "run_dir_progress", "complete", "LOGS_DIR"]

LOGS_DIR = "logs"
EXIT_INTERRUPTED = 130


def task_spec(sweep_dir: Path, run, *, threads: Optional[int] = None, arch: Optional[str] = None,
              precision: Optional[str] = None) -> dict:
    """The task of planned run ``run`` (a :class:`bladeseg.sweep.plan.PlannedRun`)."""
    return {"sweep_dir": str(Path(sweep_dir).resolve()), "id": run.id, "dir": run.dir, "scene": run.scene_file,
            "passes": int(run.scene.run.passes), "threads": threads, "arch": arch, "precision": precision}


def run_dir_progress(run_dir: Path) -> tuple:
    """(passes the checkpoint holds, passes recorded in metrics.csv); -1 for none.

    A run is complete only when its checkpoint holds the last pass: metrics.csv
    gets a pass's line before the other pass-end writers and the checkpoint, so a
    run killed between them has every metrics line and is not finished."""
    from bladeseg.io.checkpoint import CHECKPOINT_FILE, read_checkpoint
    from bladeseg.io.metrics import read_metrics
    try:
        rows = read_metrics(run_dir) if (run_dir / "metrics.csv").exists() else []
    except ValueError:
        rows = []
    checkpointed = -1
    if (run_dir / CHECKPOINT_FILE).exists():
        try:
            checkpointed = int(read_checkpoint(run_dir / CHECKPOINT_FILE)[0]["passes_done"])
        except (ValueError, KeyError, TypeError, OSError):
            checkpointed = -1  # damaged: resume says why
    return checkpointed, (int(rows[-1]["pass"]) if rows else -1)


def complete(run_dir: Path, passes: int) -> bool:
    """The run holds all ``passes``: its checkpoint and its metrics reached them."""
    checkpointed, recorded = run_dir_progress(run_dir)
    return checkpointed >= passes and recorded >= passes


def _die_with_parent():  # pragma: no cover - runs in the child
    """Linux: the child gets SIGKILL when its parent dies (prctl PR_SET_PDEATHSIG)."""
    try:
        import ctypes
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)
    except (OSError, AttributeError):
        pass


def command(spec: dict, run_dir: Path) -> list:
    """The ``bladeseg`` command that continues this run exactly: ``resume`` once the
    run directory holds a scene (it continues from the checkpoint, starts a run
    stopped while settling, or refuses when it cannot continue exactly), ``run``
    otherwise. Never ``--overwrite``: a directory that cannot be continued fails
    its run with resume's reason instead of losing what it holds."""
    py = [sys.executable, "-m", "bladeseg"]
    if (run_dir / "scene.toml").exists():
        cmd = py + ["resume", str(run_dir), "--passes", str(spec["passes"])]
    else:
        cmd = py + ["run", str(Path(spec["sweep_dir"]) / spec["scene"]), "--out", str(run_dir),
                    "--passes", str(spec["passes"])]  # the sweep states its own estimate: no confirmation
    cmd += ["--no-progress", "--no-frames", "--no-movie"]
    for key in ("threads", "arch", "precision"):
        if spec.get(key) is not None:
            cmd += [f"--{key}", str(spec[key])]
    return cmd


def last_error_line(log: Path) -> str:
    try:
        lines = [x.strip() for x in log.read_text(encoding="utf-8", errors="replace").splitlines() if x.strip()]
    except OSError:
        return ""
    marked = [x for x in lines if x.startswith("bladeseg:")]
    return (marked or lines or [""])[-1][:500]


def run_task(spec: dict, on_start: Optional[Callable] = None) -> dict:
    """Continue run ``spec`` to its last pass in a child process; returns
    ``{"id", "state": "done"|"queued"|"failed", "rc", "passes_done", "wall_seconds", "error", "host"}``
    (``queued``: interrupted, it continues from its checkpoint next time).
    ``on_start(popen)`` is called once the child runs (to forward Ctrl-C)."""
    sweep_dir = Path(spec["sweep_dir"])
    run_dir = sweep_dir / spec["dir"]
    result = {"id": spec["id"], "host": socket.gethostname(), "rc": 0, "wall_seconds": 0.0, "error": ""}
    if complete(run_dir, spec["passes"]):
        return {**result, "state": "done", "passes_done": run_dir_progress(run_dir)[1]}
    logs = sweep_dir / LOGS_DIR
    logs.mkdir(parents=True, exist_ok=True)
    log = logs / f"{spec['id']}.log"
    cmd = command(spec, run_dir)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    t0 = time.perf_counter()
    with open(log, "a", encoding="utf-8") as f:
        f.write(f"\n# {time.strftime('%Y-%m-%d %H:%M:%S')} on {result['host']}: {' '.join(cmd)}\n")
        f.flush()
        # its own session: a terminal's Ctrl-C reaches only the driver, which forwards exactly one
        # (a second one would abort the run inside a step instead of checkpointing it)
        child = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                                 start_new_session=True,
                                 preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
        if on_start is not None:
            on_start(child)
        rc = child.wait()
    wall = time.perf_counter() - t0
    _, last_pass = run_dir_progress(run_dir)
    result.update(rc=rc, wall_seconds=wall, passes_done=max(last_pass, 0))
    if rc == 0 and complete(run_dir, spec["passes"]):
        return {**result, "state": "done"}
    if rc in (EXIT_INTERRUPTED, -signal.SIGINT, -signal.SIGTERM, 128 + signal.SIGTERM, 128 + signal.SIGHUP):
        return {**result, "state": "queued", "error": "interrupted; continues from its checkpoint"}
    error = last_error_line(log) or f"exit status {rc}"
    if rc == 0:
        error = f"ended at pass {last_pass} of {spec['passes']} ({error})"
    return {**result, "state": "failed", "error": f"rc {rc}: {error} (log: {log})"}
