"""Where a sweep's runs execute. Every executor runs :func:`bladeseg.sweep.task.run_task`
on each task and reports to the driver through two callbacks:

* ``started(spec)`` when a task is handed to a worker,
* ``finished(result)`` when it ends (done, interrupted or failed), always in
  the driver's thread, so the status table has one writer.

:class:`LocalExecutor` runs up to ``workers`` child processes on this machine
(each run is its own process; each child uses ``threads`` CPU threads).
The Dask executor is in :mod:`bladeseg.sweep.dask_executor` (optional extra
``dask``). Both call the same task with the same arguments, and the engine is
deterministic, so a sweep gives the same bits on either.
"""
from __future__ import annotations

import os
import signal
import threading
from concurrent.futures import ThreadPoolExecutor, as_completed
from typing import Callable, Optional

from bladeseg.sweep.task import run_task

__all__ = ["Executor", "LocalExecutor", "default_local_layout"]


class Executor:
    """Base: ``name`` for the log, :meth:`run` to execute tasks."""
    name = "executor"

    def run(self, specs: list, started: Callable, finished: Callable) -> None:
        raise NotImplementedError

    def describe(self) -> str:
        return self.name


def default_local_layout(cpus: Optional[int] = None) -> tuple:
    """(workers, threads per run) for this machine: one single-threaded run per
    core. Measured on 2 cores (docs/measurements/2026-12-17-sweep-layout.md):
    two single-threaded runs side by side give 1.42x the aggregate blade-phase
    particle-steps/s of one two-threaded run at a time (1.55x in whole wall time)."""
    if cpus is None:
        cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, int(cpus)), 1


class LocalExecutor(Executor):
    """Child processes on this machine, ``workers`` at a time."""
    name = "local"

    def __init__(self, workers: Optional[int] = None, threads: Optional[int] = None):
        dw, dt = default_local_layout()
        self.workers = int(workers or dw)
        self.threads = int(threads or dt)
        if self.workers < 1 or self.threads < 1:
            raise ValueError(f"--workers and --threads must be at least 1, got {self.workers} and {self.threads}")

    def describe(self) -> str:
        return f"local processes: {self.workers} at a time, {self.threads} thread(s) each"

    def run(self, specs, started, finished):
        children, lock = {}, threading.Lock()

        def job(spec):
            with lock:
                started(spec)

            def remember(child):
                with lock:
                    children[spec["id"]] = child

            try:
                return run_task({**spec, "threads": spec.get("threads") or self.threads}, on_start=remember)
            finally:
                with lock:
                    children.pop(spec["id"], None)

        pool = ThreadPoolExecutor(max_workers=self.workers, thread_name_prefix="bladeseg-sweep")
        futures = {pool.submit(job, spec): spec for spec in specs}
        try:
            for fut in as_completed(futures):
                spec = futures[fut]
                try:
                    result = fut.result()
                except Exception as err:  # a bug or an OS error starting the child
                    result = {"id": spec["id"], "state": "failed", "error": f"{type(err).__name__}: {err}"}
                with lock:  # started() runs in the pool's threads: one status writer at a time
                    finished(result)
        except KeyboardInterrupt:
            # Ctrl-C: queued tasks never start; running children checkpoint and exit (130)
            for fut in futures:
                fut.cancel()
            with lock:
                for child in children.values():
                    try:
                        child.send_signal(signal.SIGINT)
                    except OSError:
                        pass
            for fut in futures:
                if fut.cancelled():
                    continue
                try:
                    result = fut.result()
                    with lock:
                        finished(result)
                except Exception:
                    pass
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
