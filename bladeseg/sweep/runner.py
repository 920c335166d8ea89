"""Driving a sweep: write (or check) the plan, bring the status table up to
date with the run directories, estimate the cost, hand the runs that are left
to an executor, and record every result as it comes.

Re-running the same sweep continues it: done runs are kept, interrupted ones
continue from their checkpoints (:func:`bladeseg.sweep.task.run_task`),
failed ones are retried only with ``retry_failed``. One driver at a time: the
sweep folder is locked while a driver writes it. SIGINT, SIGTERM and SIGHUP
stop the driver alike: runs not started stay queued, running ones are asked
to checkpoint and stop.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Optional

from bladeseg.errors import RunError
from bladeseg.sweep.plan import PLAN_FILE, SweepPlan
from bladeseg.sweep.status import StatusTable
from bladeseg.sweep.task import run_dir_progress, task_spec

__all__ = ["run_sweep", "prepare_sweep", "estimate", "SweepLock"]

LOCK_FILE = ".sweep.lock"


class SweepLock:
    """An exclusive lock on the sweep folder for the driver's lifetime
    (``flock``: released by the kernel if the driver dies)."""

    def __init__(self, out: Path):
        self.path = Path(out) / LOCK_FILE
        self.fd = None

    def __enter__(self):
        import fcntl
        import os
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(self.fd, 200).decode("utf-8", "replace").strip() or "another process"
            os.close(self.fd)
            self.fd = None
            raise RunError(f"{self.path.parent} is being driven by {holder}; wait for it, or stop it "
                           f"and re-run this command to continue the sweep") from None
        os.ftruncate(self.fd, 0)
        os.write(self.fd, f"pid {os.getpid()} (bladeseg sweep, started {time.strftime('%Y-%m-%d %H:%M:%S')})"
                 .encode())
        return self

    def __exit__(self, *exc):
        import os
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def estimate(plan: SweepPlan, status: StatusTable, rate: Optional[float] = None) -> tuple:
    """(particle-steps left, seconds left on 2 CPU cores) from the scenes' sizes
    and ``rate`` (particle-steps/s per run; default: the measured CPU rates of
    :func:`bladeseg.config.resources.estimated_rate`)."""
    from bladeseg.config import estimate_cost, estimate_counts
    from bladeseg.config.resources import estimated_rate
    steps = seconds = 0.0
    for run in plan.runs:
        row = status.rows[run.id]
        if row["state"] == "done":
            continue
        left = estimate_cost(run.scene) * max(run.scene.run.passes - int(row["passes_done"]), 0)
        steps += left
        seconds += left / (rate or estimated_rate(estimate_counts(run.scene).total))
    return steps, seconds


def prepare_sweep(plan: SweepPlan, out: Path) -> StatusTable:
    """Write the plan (or check it against the recorded one) and the status
    table brought up to date with what the run directories hold."""
    out = Path(out)
    if (out / PLAN_FILE).exists():
        diffs = plan.differences(out)
        if diffs:
            shown = "; ".join(diffs[:4]) + (f"; and {len(diffs) - 4} more" if len(diffs) > 4 else "")
            raise RunError(f"{out} holds another sweep ({shown}); continue it with 'bladeseg sweep --out {out}', "
                           f"or choose another --out")
    plan.write(out)
    status = StatusTable(out, plan)
    for run in plan.runs:
        row = status.rows[run.id]
        checkpointed, last = run_dir_progress(out / run.dir)
        row["passes_done"] = max(last, 0)
        if checkpointed >= run.scene.run.passes and last >= run.scene.run.passes:
            row["state"] = "done"
        elif row["state"] == "done":  # recorded done but the run directory says otherwise
            row["state"] = "queued"
    status.save()
    return status


def run_sweep(plan: SweepPlan, out: Path, executor, *, retry_failed: bool = False,
              echo: Callable = print, rate: Optional[float] = None) -> StatusTable:
    """Run what is left of ``plan`` in ``out`` on ``executor``; returns the status table."""
    out = Path(out)
    with SweepLock(out):
        status = prepare_sweep(plan, out)
        for run_id in status.interrupted:
            echo(f"{run_id}: was running when its sweep stopped; it continues from its checkpoint")
        if retry_failed:
            for row in status.rows.values():
                if row["state"] == "failed":
                    row["state"] = "queued"
            status.save()
        by_id = {r.id: r for r in plan.runs}
        todo = [r for r in plan.runs if status.rows[r.id]["state"] == "queued"]
        n_failed = status.counts()["failed"]
        steps, seconds = estimate(plan, status, rate)
        echo(f"sweep {plan.name}: {len(plan.runs)} runs, {status.counts()['done']} done, {len(todo)} to run"
             + (f", {n_failed} failed (--retry-failed to run them again)" if n_failed else "")
             + f"; {steps:.3g} particle-steps left, about {seconds / 3600:.2g} h of 2 CPU cores at the rates of "
               f"'bladeseg presets'; {executor.describe()}")
        if not todo:
            return status
        specs = [task_spec(out, r, threads=getattr(executor, "threads", None)) for r in todo]
        t0 = time.perf_counter()
        done_cost = [0.0]

        def started(spec):
            status.mark_running(spec["id"])

        def finished(result):
            status.mark_result(result["id"], result)
            run = by_id[result["id"]]
            if result["state"] == "done":
                from bladeseg.config import estimate_cost
                done_cost[0] += estimate_cost(run.scene) * run.scene.run.passes
            c = status.counts()
            elapsed = time.perf_counter() - t0
            left, _ = estimate(plan, status, rate)
            eta = (f", ETA {left / (done_cost[0] / elapsed) / 60:.1f} min" if done_cost[0] > 0 and left > 0 else "")
            note = f": {result['error']}" if result.get("error") else ""
            echo(f"[{c['done']}/{len(plan.runs)} done, {c['failed']} failed, {c['running']} running] "
                 f"{result['id']} {result['state']} after {result.get('wall_seconds', 0.0) / 60:.1f} min{note}{eta}")

        from bladeseg.sim.stopping import StopSignals
        with StopSignals(immediate=True):  # SIGTERM and SIGHUP stop a sweep like Ctrl-C
            executor.run(specs, started, finished)
    return status
