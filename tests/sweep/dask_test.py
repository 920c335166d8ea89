"""The Dask executor of ``bladeseg sweep``: the same bits as local processes,
a worker killed mid-run retried by Dask from the run's checkpoint, Ctrl-C
checkpointing the runs, and one clear line when Dask cannot be used.

The sweeps are real (``bladeseg sweep`` in a subprocess, the ``tiny`` preset,
one single-threaded run per worker); the engine is deterministic, so a run
continued from a checkpoint must equal the uninterrupted one bit for bit in
every column but the wall-clock ones."""
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")
import psutil  # noqa: E402  (a dependency of distributed)

from support import same_metrics  # noqa: E402

from bladeseg.cli import main  # noqa: E402
from bladeseg.io.metrics import read_metrics  # noqa: E402
from bladeseg.sweep import dask_executor as D  # noqa: E402
from bladeseg.sweep.executors import LocalExecutor  # noqa: E402

PASSES = 4
"""Passes per run: the kills and the Ctrl-C land after pass 1 or 2, with passes left to redo or continue."""
WAIT = 900.0
"""Seconds a step of a test may take on a loaded machine before the test gives up (unloaded: seconds)."""


def sweep_cmd(out, seeds, *executor):
    return [sys.executable, "-m", "bladeseg", "sweep", "--preset", "tiny", "--seeds", str(seeds), "--passes",
            str(PASSES), "--threads", "1", "--out", str(out), *executor]


def run_sweep(out, seeds, *executor, timeout=WAIT):
    done = subprocess.run(sweep_cmd(out, seeds, *executor), capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stdout + done.stderr
    return done


def statuses(out) -> dict:
    import csv
    with open(Path(out) / "status.csv", newline="") as f:
        return {row["id"]: row for row in csv.DictReader(f)}


def wait_for(predicate, what, timeout=WAIT):
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def passes_recorded(run_dir) -> int:
    try:
        rows = read_metrics(run_dir) if (run_dir / "metrics.csv").exists() else []
    except ValueError:  # being replaced
        return -1
    return rows[-1]["pass"] if rows else -1


def run_child(run_dir, verbs=("run", "resume")):
    """The live process running ``run_dir`` (``bladeseg run`` or ``resume``), or None."""
    for proc in psutil.process_iter(["cmdline", "status"]):
        cmd = proc.info["cmdline"] or []
        if ("bladeseg" in cmd and str(run_dir) in cmd and set(verbs) & set(cmd)
                and proc.info["status"] != psutil.STATUS_ZOMBIE):
            return proc
    return None


def started_commands(sweep_dir, run_id) -> list:
    """``run`` / ``resume`` of every child a task started, from the task's log."""
    lines = (Path(sweep_dir) / "logs" / f"{run_id}.log").read_text().splitlines()
    return [line.split(" -m bladeseg ")[1].split()[0] for line in lines if line.startswith("# ")]


def assert_same_run(ref_dir, run_dir):
    ref, got = read_metrics(ref_dir), read_metrics(run_dir)
    assert [r["pass"] for r in got] == list(range(PASSES + 1))  # each pass once, none lost
    same_metrics(ref, got)
    tau = [json.loads((d / "fit.json").read_text())["tau"] for d in (ref_dir, run_dir)]
    assert tau[0] == tau[1]


# every test of the module on one worker: its module fixture (real runs) is computed once
pytestmark = pytest.mark.xdist_group("dask")


@pytest.fixture(scope="module")
def reference(tmp_path_factory, bed_cache):
    """Two tiny runs (seeds 0 and 1) on local processes, uninterrupted."""
    out = tmp_path_factory.mktemp("sweeps") / "local"
    run_sweep(out, 2, "--workers", "2")
    return out


@pytest.mark.slow
def test_dask_local_cluster_gives_the_bits_of_local_processes(reference, tmp_path):
    out = tmp_path / "dask"
    done = run_sweep(out, 2, "--dask-local", "2")
    assert "Dask LocalCluster of 2" in done.stdout
    rows = statuses(out)
    assert [rows[i]["state"] for i in ("tiny_s0", "tiny_s1")] == ["done", "done"]
    for run_id in ("tiny_s0", "tiny_s1"):
        assert_same_run(reference / "runs" / run_id, out / "runs" / run_id)


@pytest.mark.long  # CI: the Dask cluster's bits test; kill-and-continue: the local sweep's test
def test_killed_worker_and_terminated_run_both_continue_from_their_checkpoints(reference, tmp_path):
    """SIGKILL the Dask worker process after pass 1: its run's child dies with
    it and the scheduler gives the task to the restarted worker, which resumes
    the run from its checkpoint. Then SIGTERM the resumed run after pass 2, as a
    batch job's end does: the driver submits it again and it resumes once more.
    Nothing lost or repeated."""
    out = tmp_path / "killed"
    run_dir = out / "runs" / "tiny_s0"
    driver = subprocess.Popen(sweep_cmd(out, 1, "--dask-local", "1"), stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: passes_recorded(run_dir) >= 1 and (run_dir / "checkpoint.npz").exists(), "pass 1")
        child = wait_for(lambda: run_child(run_dir), "the run's process")
        worker = child.parent()
        assert "spawn_main" in " ".join(worker.cmdline())  # a worker process, not the driver
        assert passes_recorded(run_dir) < PASSES
        worker.send_signal(signal.SIGKILL)
        resumed = wait_for(lambda: passes_recorded(run_dir) >= 2 and run_child(run_dir, ["resume"]), "pass 2")
        assert passes_recorded(run_dir) < PASSES
        resumed.send_signal(signal.SIGTERM)
        out_text, err_text = driver.communicate(timeout=WAIT)
    finally:
        if driver.poll() is None:
            driver.kill()
    assert driver.returncode == 0, out_text + err_text
    assert "submitted again" in out_text
    row = statuses(out)["tiny_s0"]
    assert row["state"] == "done" and row["attempts"] == "2", row  # the scheduler's retry is its own
    assert started_commands(out, "tiny_s0") == ["run", "resume", "resume"]
    assert_same_run(reference / "runs" / "tiny_s0", run_dir)


@pytest.mark.long
def test_ctrl_c_checkpoints_the_runs_and_the_rerun_continues_them(reference, tmp_path):
    """SIGINT to the driver's process group, as a terminal's Ctrl-C: the
    LocalCluster's workers survive it, the run gets one SIGINT (from the
    driver), checkpoints and is queued; the re-run (local processes) ends it."""
    out = tmp_path / "stopped"
    run_dir = out / "runs" / "tiny_s0"
    driver = subprocess.Popen(sweep_cmd(out, 1, "--dask-local", "1"), stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        child = wait_for(lambda: passes_recorded(run_dir) >= 1 and run_child(run_dir), "pass 1")
        assert passes_recorded(run_dir) < PASSES
        assert os.getsid(child.pid) != os.getsid(driver.pid)  # the terminal's Ctrl-C does not reach it
        os.killpg(driver.pid, signal.SIGINT)
        out_text, err_text = driver.communicate(timeout=WAIT)
    finally:
        if driver.poll() is None:
            driver.kill()
    assert driver.returncode == 130, out_text + err_text
    assert "KeyboardInterrupt" not in err_text  # no worker died of it
    row = statuses(out)["tiny_s0"]
    assert row["state"] == "queued" and "interrupted" in row["error"], row  # its result came back
    assert "checkpoint written" in (run_dir / "run.log").read_text()
    assert passes_recorded(run_dir) < PASSES
    run_sweep(out, 1)
    assert statuses(out)["tiny_s0"]["state"] == "done"
    assert started_commands(out, "tiny_s0") == ["run", "resume"]
    assert_same_run(reference / "runs" / "tiny_s0", run_dir)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_gives_one_line_and_exit_2(tmp_path):
    address = f"tcp://127.0.0.1:{free_port()}"
    env = {**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"}
    t0 = time.perf_counter()
    done = subprocess.run(sweep_cmd(tmp_path / "sw", 1, "--dask-scheduler", address), capture_output=True,
                          text=True, env=env, timeout=120)
    elapsed = time.perf_counter() - t0
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(f"bladeseg: error: cannot reach the Dask scheduler at {address} within 2 s: ")
    assert "is it running?" in lines[0]
    assert elapsed < 60  # the wait is the 2 s asked for, not Dask's default 30 s (plus start-up)
    assert statuses(tmp_path / "sw")["tiny_s0"]["state"] == "queued"


def test_missing_distributed_names_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    rc = main(["sweep", "--preset", "tiny", "--out", str(tmp_path / "sw"), "--dask-local", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith("bladeseg: error: --dask-scheduler and --dask-local need the 'distributed' package")
    assert "pip install 'bladeseg[dask]'" in err[0]
    assert not (tmp_path / "sw").exists()  # refused before anything was written


def test_a_worker_that_does_not_see_the_sweep_folder_fails_the_run_without_writing(tmp_path):
    spec = {"sweep_dir": str(tmp_path / "elsewhere"), "id": "tiny_s0", "dir": "runs/tiny_s0",
            "scene": "scenes/tiny_s0.toml", "passes": 2, "threads": 1, "arch": None, "precision": None}
    result = D.run_on_worker(spec, "token")
    assert result["state"] == "failed"
    assert "is not visible on worker host" in result["error"] and "share with the driver" in result["error"]
    assert not (tmp_path / "elsewhere").exists()


def test_stopped_sweep_starts_no_more_runs(tmp_path):
    spec = {"sweep_dir": str(tmp_path), "id": "tiny_s0", "dir": "runs/tiny_s0", "scene": "scenes/tiny_s0.toml",
            "passes": 2, "threads": 1, "arch": None, "precision": None}
    (tmp_path / "sweep.toml").write_text("[sweep]\n")
    assert D.stop_runs("stopped-token") == 0
    result = D.run_on_worker(spec, "stopped-token")
    assert result["state"] == "queued" and "not started" in result["error"]
    assert not (tmp_path / "logs").exists()  # no child was started


class FakeFuture:
    def __init__(self, error):
        self.error = error

    def result(self):
        raise self.error


def test_killed_worker_fails_the_run_with_the_reason(tmp_path):
    from distributed import KilledWorker

    class LastWorker:
        address = "tcp://10.0.0.7:40000"

    spec = {"sweep_dir": str(tmp_path), "id": "tiny_s0", "dir": "runs/tiny_s0"}
    result = D.DaskExecutor(local_workers=1)._result(FakeFuture(KilledWorker("key", LastWorker(), 3)), spec)
    assert result["state"] == "failed"
    assert result["error"].startswith("KilledWorker: the Dask worker running it died 4 times (last "
                                      "tcp://10.0.0.7:40000; distributed.scheduler.allowed-failures = 3)")
    assert "--retry-failed" in result["error"]


def test_local_executor_calls_back_from_one_thread_at_a_time(monkeypatch):
    """started() runs in the pool's threads, finished() in the driver's: the
    status table they both write must never see two writers at once."""
    import bladeseg.sweep.executors as E
    monkeypatch.setattr(E, "run_task", lambda spec, on_start=None: {"id": spec["id"], "state": "done"})
    inside, overlaps, lock = [0], [], threading.Lock()

    def callback(_):
        with lock:
            inside[0] += 1
            if inside[0] > 1:
                overlaps.append(True)
        time.sleep(0.02)
        with lock:
            inside[0] -= 1

    specs = [{"id": f"r{i}"} for i in range(8)]
    LocalExecutor(workers=2, threads=1).run(specs, callback, callback)
    assert not overlaps

