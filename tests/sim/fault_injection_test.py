"""Fault injection: a run killed at any moment loses nothing. The rule:
``bladeseg resume`` continues exactly (metrics.csv identical to the
uninterrupted run's in every non-timing column, the final checkpoint's engine
state bit for bit the same), or refuses in one line with exit code 2 and
changes nothing in the run directory; after a refusal ``bladeseg run
--overwrite`` reaches the uninterrupted result.

* SIGKILL of a ``bladeseg run`` subprocess at random wall times (start-up,
  settling, passes, checkpoint writes, the figures at the end, or after it
  finished), then ``bladeseg resume`` in another subprocess: one trial here,
  eight more marked long (beyond CI's time budget).
* Deterministic, in process: the checkpoint after pass 1 dies half written,
  either as a SIGKILL leaves it (a partial temporary file beside the last
  good checkpoint) or by an exception raised inside the atomic write.

The engine is deterministic at a fixed precision whatever the thread count, so
the uninterrupted reference runs in this process and the killed runs in
subprocesses with the session's precision and threads (``tiny``, 2 passes,
a checkpoint after every pass, the bed cache of this module shared).
"""
import hashlib
import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from bladeseg import runtime
from bladeseg.io.atomic import atomic_write, temporary_path
from bladeseg.io.checkpoint import CHECKPOINT_FILE, read_checkpoint
from bladeseg.sim import run as R
from support import same_metrics, tiny_scene

# xdist_group: every test of the module on one worker, so its module fixture (real runs) is computed once
pytestmark = [pytest.mark.filterwarnings("ignore:.*measured settled depth:UserWarning"),
              pytest.mark.xdist_group("fault_injection")]

PASSES = 2
LOCK = ".lock"
"""The run-directory lock: taking it (even to refuse) may create it, and it holds no data."""


class Died(BaseException):
    """The process 'dies' here: nothing after it runs, no handler catches it."""


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run: its scene file, metrics, final engine state and wall time."""
    rt = runtime.current()
    scene = tiny_scene(f"numerics.precision={rt.precision}", f"run.passes={PASSES}",
                       *([f"numerics.threads={rt.threads}"] if rt.threads else []))
    root = tmp_path_factory.mktemp("reference")
    scene.to_toml(root / "scene.toml")
    t0 = time.perf_counter()
    run = R.Run.create(scene, root / "run", console=False)
    run.make_movie = False
    run.run()
    run.close()
    return {"scene": scene, "toml": root / "scene.toml", "metrics": R.read_metrics(root / "run"),
            "state": read_checkpoint(root / "run" / CHECKPOINT_FILE)[1], "seconds": time.perf_counter() - t0}


def assert_uninterrupted_result(out, reference):
    rows = R.read_metrics(out)
    assert [r["pass"] for r in rows] == list(range(PASSES + 1))
    same_metrics(rows, reference["metrics"])
    meta, state = read_checkpoint(out / CHECKPOINT_FILE)
    assert meta["passes_done"] == PASSES
    assert sorted(state) == sorted(reference["state"])
    for key, value in reference["state"].items():
        np.testing.assert_array_equal(state[key], value, err_msg=key)
    left = [p.name for p in out.rglob(".*.tmp")]
    assert not left, f"temporary files left behind: {left}"


def directory_state(out) -> dict:
    """Every file under ``out`` (but the lock) and a hash of its bytes."""
    if not out.exists():
        return {}
    return {str(p.relative_to(out)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(out.rglob("*")) if p.is_file() and p.name != LOCK}


def bladeseg(*argv, timeout=300):
    return subprocess.run([sys.executable, "-m", "bladeseg", *argv, "--no-progress", "--no-movie"],
                          capture_output=True, text=True, timeout=timeout, env=dict(os.environ))


def killed_then_resumed(reference, out, kill_after: float):
    """Run, SIGKILL after ``kill_after`` s of wall time, resume; check the rule.
    Returns what happened (for the failure messages)."""
    argv = [sys.executable, "-m", "bladeseg", "run", str(reference["toml"]), "--out", str(out), "--no-progress",
            "--no-movie"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=dict(os.environ))
    try:
        proc.wait(timeout=kill_after)
        how = f"finished (rc {proc.returncode}) before the kill at {kill_after:.2f} s"
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        how = f"killed at {kill_after:.2f} s"
    before = directory_state(out)
    resumed = bladeseg("resume", str(out))
    if resumed.returncode == 0:
        assert_uninterrupted_result(out, reference)
        return how + ", resumed exactly"
    lines = resumed.stderr.strip().splitlines()
    assert resumed.returncode == 2, (how, resumed.returncode, resumed.stderr[-3000:])
    assert len(lines) == 1 and lines[0].startswith("bladeseg: error: "), (how, resumed.stderr[-3000:])
    assert directory_state(out) == before, (how, "a refused resume changed the run directory", lines[0])
    again = bladeseg("run", str(reference["toml"]), "--out", str(out), "--overwrite")
    assert again.returncode == 0, (how, lines[0], again.stderr[-3000:])
    assert_uninterrupted_result(out, reference)
    return how + f", resume refused ({lines[0]}), run again with --overwrite"


def kill_times(n: int, seed: int, reference) -> list:
    """``n`` wall times from start-up (imports, a few seconds) to a little past
    the end of a run in a new process (the in-process run's time plus that)."""
    rng = random.Random(seed)
    span = reference["seconds"] + 8.0
    return [rng.uniform(0.0, 1.2 * span) for _ in range(n)]


@pytest.mark.long  # CI: a checkpoint that dies half written (every way), the Ctrl-C/SIGKILL resumes of run_test
def test_a_run_killed_at_random_moments_resumes_to_the_uninterrupted_result(reference, tmp_path):
    for k, when in enumerate(kill_times(1, 12, reference)):
        killed_then_resumed(reference, tmp_path / f"trial{k}", when)


@pytest.mark.long
def test_many_random_kills_resume_to_the_uninterrupted_result(reference, tmp_path):
    for k, when in enumerate(kill_times(8, 1212, reference)):
        killed_then_resumed(reference, tmp_path / f"trial{k}", when)


@pytest.mark.parametrize("how", ["partial temporary file", "exception inside the write"])
def test_a_checkpoint_that_dies_half_written_loses_nothing(reference, tmp_path, monkeypatch, how):
    """The checkpoint after pass 1 dies half written: the one after pass 0
    stays readable, and resuming from it ends exactly where the uninterrupted
    run does, with no temporary file left."""
    out = tmp_path / "run"
    real = R.write_checkpoint

    def dies_at_pass_1(path, engine_state, meta):
        if meta["passes_done"] != 1:
            return real(path, engine_state, meta)
        if how == "partial temporary file":
            # what a SIGKILL inside atomic_write leaves: the temporary file's first bytes
            temporary_path(path).write_bytes(b"PK\x03\x04" + bytes(64))
            raise Died()

        def half(f):
            f.write(b"PK\x03\x04" + bytes(64))
            raise Died()
        return atomic_write(path, half)

    monkeypatch.setattr(R, "write_checkpoint", dies_at_pass_1)
    run = R.Run.create(reference["scene"], out, console=False)
    run.make_movie = False
    with pytest.raises(Died):
        run.run()
    run.close()
    monkeypatch.setattr(R, "write_checkpoint", real)
    assert read_checkpoint(out / CHECKPOINT_FILE)[0]["passes_done"] == 0
    assert [r["pass"] for r in R.read_metrics(out)] == [0, 1]  # pass 1 recorded after the checkpoint
    resumed = R.Run.resume(out, console=False)
    assert resumed.passes_done == 0
    resumed.make_movie = False
    resumed.run()
    resumed.close()
    assert_uninterrupted_result(out, reference)
