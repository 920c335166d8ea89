"""The Dask executor of ``bladeseg sweep``: every run a task on a Dask
distributed cluster (``--dask-scheduler ADDRESS``, an existing one, or
``--dask-local N``, a ``LocalCluster`` of N single-threaded worker processes
started for the sweep and closed at its end).

Each task calls :func:`bladeseg.sweep.task.run_task` on a worker, which runs
the run as a child process of that worker (Taichi allows one runtime per
process; the worker itself never starts one) and continues its run directory
exactly. So:

* **Shared filesystem.** The workers read and write the sweep folder at the
  same absolute path as the driver: it must be on a filesystem they share (an
  NFS or Lustre home or project space, not a node's /tmp). A worker that does
  not see the folder fails the run with that message instead of writing
  elsewhere.
* **A worker that dies mid-run loses nothing.** Its child dies with it
  (``PR_SET_PDEATHSIG``), the scheduler gives the task to another worker, and
  the retried task resumes from the run's last checkpoint. After
  ``distributed.scheduler.allowed-failures`` such deaths (3 by default) the
  scheduler gives up with ``KilledWorker``; the run is then ``failed`` with
  that reason and ``--retry-failed`` continues it from its checkpoint.
* **A run stopped by a signal the driver did not send** (a batch job's end
  sends SIGTERM to its processes) returns interrupted, with a checkpoint; the
  driver submits it again, up to :data:`RESUBMITS` times.
* **Ctrl-C** in the driver tells every worker to start no more runs of this
  sweep and to interrupt the ones it runs (each checkpoints and exits), waits
  for them, records them as queued, cancels the rest and closes the cluster it
  started. Re-running the command continues the sweep. The LocalCluster's
  workers share the driver's terminal and ignore its Ctrl-C
  (:class:`KeepLocalWorkersOnCtrlC`); the runs have their own sessions, so
  each gets exactly one interrupt, the driver's.

``started(spec)`` is called when a task is submitted: the driver cannot see
when a remote task starts, so every submitted run shows as ``running`` in the
status table until its result comes back (the host column then says where it
ran). ``finished(result)`` is called from :func:`distributed.as_completed` in
the driver's thread, so the status table keeps one writer.
"""
from __future__ import annotations

import signal
import socket
import threading
import uuid
from pathlib import Path
from typing import Optional

from bladeseg.errors import RunError, UsageError
from bladeseg.sweep.executors import Executor
from bladeseg.sweep.plan import PLAN_FILE
from bladeseg.sweep.task import run_dir_progress, run_task

__all__ = ["DaskExecutor", "run_on_worker", "stop_runs", "import_distributed", "interrupted_on_worker",
           "KeepLocalWorkersOnCtrlC", "STOP_WAIT_SECONDS", "RESUBMITS"]

STOP_WAIT_SECONDS = 120.0
"""How long Ctrl-C waits for the interrupted runs to write their checkpoints."""
RESUBMITS = 3
"""Times one sweep submits a run again after a signal stopped it on its worker."""
LOST_WORKER_TIMEOUT = "1 hour"
"""How long a LocalCluster waits for a dead worker's restart to register before it
closes that worker for good (Dask's default, 15 s, is shorter than a restart on
a loaded machine: the cluster was left with no worker and the sweep waited forever)."""

INSTALL_HINT = "pip install 'bladeseg[dask]'"

# The runs this worker process holds, by (sweep token, run id), and the sweeps
# whose driver asked to stop. Module state because a Dask worker runs every task
# of a sweep in this one module; the lock guards it between the task threads
# and the worker's event loop (where client.run calls stop_runs).
_RUNNING: dict = {}
_STOPPED: set = set()
_LOCK = threading.Lock()

try:
    from distributed import WorkerPlugin as _WorkerPlugin
except ImportError:  # the extra is missing: import_distributed says so when a Dask executor is asked for
    _WorkerPlugin = object


class KeepLocalWorkersOnCtrlC(_WorkerPlugin):
    """The LocalCluster's worker processes share the driver's terminal, so a
    Ctrl-C would kill them (and the runs they hold, without a checkpoint): they
    ignore it and the driver stops the runs itself (:func:`stop_runs`). A
    Python handler, not SIG_IGN, so the runs' own processes still get the
    default. Registered as a plugin so a worker the nanny restarts has it too."""
    name = "bladeseg-keep-local-workers-on-ctrl-c"

    def setup(self, worker):
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, _ignore_signal)


def _ignore_signal(signum, frame):
    pass


def import_distributed():
    """The ``distributed`` module, or a one-line UsageError naming the extra."""
    try:
        import distributed
    except ImportError as err:
        raise UsageError(f"--dask-scheduler and --dask-local need the 'distributed' package ({err}); "
                         f"install it with {INSTALL_HINT}, or run the sweep on local processes "
                         f"(leave both out)") from None
    return distributed


def run_on_worker(spec: dict, token: str) -> dict:
    """The Dask task: :func:`run_task` of ``spec``, unless the sweep folder is
    not visible here or the driver of sweep ``token`` has asked to stop."""
    host = socket.gethostname()
    base = {"id": spec["id"], "host": host, "rc": 0, "wall_seconds": 0.0}
    if not (Path(spec["sweep_dir"]) / PLAN_FILE).exists():
        return {**base, "state": "failed", "passes_done": 0,
                "error": f"the sweep folder {spec['sweep_dir']} is not visible on worker host {host}: put the "
                         f"sweep folder on a filesystem the workers share with the driver, at the same path"}
    with _LOCK:
        if token in _STOPPED:
            return {**base, "state": "queued", "error": "not started: the sweep was stopped"}

    def remember(child):
        with _LOCK:
            _RUNNING[(token, spec["id"])] = child
            stopping = token in _STOPPED
        if stopping:  # the stop came between the check above and the child's start
            _interrupt(child)

    try:
        return run_task(spec, on_start=remember)
    finally:
        with _LOCK:
            _RUNNING.pop((token, spec["id"]), None)


def _interrupt(child) -> None:
    try:
        child.send_signal(signal.SIGINT)  # the run checkpoints and exits (130)
    except OSError:
        pass


def stop_runs(token: str) -> int:
    """On a worker (``client.run``): start no more runs of sweep ``token`` and
    interrupt the ones running here. Returns how many were interrupted."""
    with _LOCK:
        _STOPPED.add(token)
        children = [child for (t, _), child in _RUNNING.items() if t == token]
    for child in children:
        _interrupt(child)
    return len(children)


def interrupted_on_worker(result: dict) -> bool:
    """A run stopped by a signal the driver did not send (a batch job's end
    sends SIGTERM to its processes): it has a checkpoint to continue from."""
    return result["state"] == "queued" and result.get("rc") not in (None, 0)


def connect_timeout(distributed, given: Optional[float]) -> float:
    """Seconds to wait for the scheduler: ``given``, else Dask's
    ``distributed.comm.timeouts.connect`` (``DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT``)."""
    if given is not None:
        return float(given)
    import dask
    from dask.utils import parse_timedelta
    return float(parse_timedelta(dask.config.get("distributed.comm.timeouts.connect"), default="s"))


class DaskExecutor(Executor):
    """Runs on a Dask cluster: ``address`` (an existing scheduler) or
    ``local_workers`` (a LocalCluster started here); ``threads`` CPU threads
    per run (default 1)."""
    name = "dask"

    def __init__(self, address: Optional[str] = None, local_workers: Optional[int] = None,
                 threads: Optional[int] = None, connect_timeout: Optional[float] = None):
        if (address is None) == (local_workers is None):
            raise UsageError("give either --dask-scheduler ADDRESS or --dask-local N")
        if local_workers is not None and int(local_workers) < 1:
            raise UsageError(f"--dask-local takes a number of workers of at least 1, got {local_workers}")
        if threads is not None and int(threads) < 1:
            raise UsageError(f"--threads must be at least 1, got {threads}")
        import_distributed()  # fail before anything is written when the extra is missing
        self.address = address
        self.local_workers = None if local_workers is None else int(local_workers)
        self.threads = int(threads or 1)
        self.timeout = connect_timeout

    def describe(self) -> str:
        where = (f"Dask scheduler {self.address}" if self.address else
                 f"Dask LocalCluster of {self.local_workers} single-threaded worker process(es)")
        return f"{where}: one run per worker thread, {self.threads} CPU thread(s) each"

    def _connect(self, distributed):
        """(client, cluster or None): the one clear line when the scheduler cannot be reached."""
        if self.address is None:
            try:
                cluster = distributed.LocalCluster(n_workers=self.local_workers, threads_per_worker=1,
                                                   processes=True, dashboard_address=None)
            except Exception as err:
                raise RunError(f"cannot start a Dask LocalCluster of {self.local_workers} workers: "
                               f"{type(err).__name__}: {err}") from None
            try:
                client = distributed.Client(cluster)
                client.register_plugin(KeepLocalWorkersOnCtrlC())
                return client, cluster
            except BaseException:
                cluster.close()
                raise
        timeout = connect_timeout(distributed, self.timeout)
        try:
            return distributed.Client(self.address, timeout=timeout), None
        except (OSError, TimeoutError, ValueError, TypeError) as err:
            raise RunError(f"cannot reach the Dask scheduler at {self.address} within {timeout:g} s: {err}; is it "
                           f"running? (start one with 'dask scheduler', or a cluster with dask-jobqueue, "
                           f"docs/sweeps.md; DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT sets the wait)") from None

    def run(self, specs, started, finished):
        import dask
        with dask.config.set({"distributed.deploy.lost-worker-timeout": LOST_WORKER_TIMEOUT}):
            self._run(specs, started, finished)

    def _run(self, specs, started, finished):
        distributed = import_distributed()
        client, cluster = self._connect(distributed)
        token = uuid.uuid4().hex[:12]
        left, submitted = {}, {}

        def submit(spec):
            n = submitted[spec["id"]] = submitted.get(spec["id"], 0) + 1
            task = {**spec, "threads": spec.get("threads") or self.threads}
            fut = client.submit(run_on_worker, task, token, key=f"bladeseg-run-{spec['id']}-{token}-{n}",
                                pure=False)
            left[fut] = spec
            started(spec)
            return fut

        try:
            for spec in specs:
                submit(spec)
            pending = distributed.as_completed(list(left))
            for fut in pending:
                spec = left.pop(fut)
                result = self._result(fut, spec)
                again = interrupted_on_worker(result) and submitted[spec["id"]] <= RESUBMITS
                if again:
                    result = {**result, "error": f"interrupted on its worker (rc {result['rc']}); submitted "
                                                 f"again, it continues from its checkpoint"}
                finished(result)
                if again:
                    pending.add(submit(spec))
        except KeyboardInterrupt:
            self._stop(client, distributed, token, left, finished)
            raise
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

    def _result(self, fut, spec) -> dict:
        """The task's result, or what the driver can say of a task that ended without one."""
        from concurrent.futures import CancelledError
        from distributed import KilledWorker
        try:
            return fut.result()
        except KilledWorker as err:
            state, error = "failed", (
                f"KilledWorker: the Dask worker running it died {err.allowed_failures + 1} times (last "
                f"{err.last_worker.address}; distributed.scheduler.allowed-failures = {err.allowed_failures}); "
                f"its worker logs say why; --retry-failed continues it from its checkpoint")
        except CancelledError:
            state, error = "queued", "the Dask scheduler dropped the task; it continues from its checkpoint"
        except Exception as err:  # a bug or an OS error on the worker
            state, error = "failed", f"{type(err).__name__}: {err}"
        _, last = run_dir_progress(Path(spec["sweep_dir"]) / spec["dir"])
        return {"id": spec["id"], "state": state, "error": error, "passes_done": max(last, 0)}

    def _stop(self, client, distributed, token, left, finished):
        """Ctrl-C: no new runs, the running ones checkpoint; record what comes back
        and, for what does not within :data:`STOP_WAIT_SECONDS`, that it is queued."""
        try:
            client.run(stop_runs, token, on_error="return")
            for fut in distributed.as_completed(list(left), timeout=STOP_WAIT_SECONDS):
                finished(self._result(fut, left.pop(fut)))
        except (KeyboardInterrupt, TimeoutError):
            pass  # a second Ctrl-C, or runs slow to checkpoint: stop waiting
        finally:
            client.cancel(list(left))
            for spec in left.values():
                finished({"id": spec["id"], "state": "queued", "error": "stopped; continues from its checkpoint"})
