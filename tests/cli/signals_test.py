"""How a bladeseg process ends when something outside stops it: SIGTERM and
SIGHUP like Ctrl-C (checkpoint, one line, exit 128 + the signal), a second
writer refused while the first one runs, a reader that goes away
(``bladeseg presets | head``). Real processes (``python3 -m bladeseg``)."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from bladeseg.io.metrics import read_metrics

pytestmark = pytest.mark.filterwarnings("ignore:.*measured settled depth:UserWarning")

BLADESEG = [sys.executable, "-m", "bladeseg"]
QUIET = ["--no-progress", "--no-frames", "--no-movie"]


def wait_for(path, text, proc, timeout=300.0):
    """Wait until ``text`` is in the file ``path`` (the process must still run)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists() and text in path.read_text():
            return
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        time.sleep(0.1)
    raise AssertionError(f"{text!r} never appeared in {path}")


def checkpoint_meta(out):
    with np.load(out / "checkpoint.npz", allow_pickle=False) as z:
        return json.loads(str(z["run_meta"]))


def stop(proc, signum):
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err.strip()


def test_sigterm_and_sighup_checkpoint_and_a_second_writer_is_refused(tmp_path):
    out = tmp_path / "run"
    run = subprocess.Popen(BLADESEG + ["run", "--preset", "tiny", "--passes", "500", "--out", str(out)] + QUIET,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(out / "run.log", "pass    1:", run)
        # a resume started while the run goes on: refused, in one line naming the run (before: both ran and
        # metrics.csv got the same passes twice)
        second = subprocess.run(BLADESEG + ["resume", str(out)] + QUIET, capture_output=True, text=True,
                                timeout=300)
        assert second.returncode == 2, second.stderr[-2000:]
        lines = second.stderr.strip().splitlines()
        assert lines[-1].startswith(f"bladeseg: error: {out} is being written by pid {run.pid} (bladeseg run, "
                                    f"started ") and lines[-1].endswith("wait for it or stop it"), lines
        assert not any("Traceback" in line for line in lines)
        code, err = stop(run, signal.SIGTERM)  # before: killed at once (-15), nothing after the last checkpoint
    finally:
        if run.poll() is None:
            run.kill()
    assert code == 128 + signal.SIGTERM, err[-2000:]
    assert err.splitlines()[-1].startswith("bladeseg: interrupted by SIGTERM at pass "), err[-2000:]
    meta = checkpoint_meta(out)
    passes = [r["pass"] for r in read_metrics(out)]
    assert passes == list(range(meta["passes_done"] + 1))  # no record twice, none missing
    assert f"interrupted by SIGTERM at pass {meta['passes_done']} " in (out / "run.log").read_text()
    stopped_at = meta["step"]

    resumed = subprocess.Popen(BLADESEG + ["resume", str(out)] + QUIET, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)
    try:
        wait_for(out / "run.log", f"pass {meta['passes_done'] + 1:4d}:", resumed)
        deadline = time.time() + 60  # the resumed run has checkpointed a later pass (not only logged it)
        while checkpoint_meta(out)["step"] <= stopped_at and resumed.poll() is None and time.time() < deadline:
            time.sleep(0.1)
        code, err = stop(resumed, signal.SIGHUP)
    finally:
        if resumed.poll() is None:
            resumed.kill()
    assert code == 128 + signal.SIGHUP, err[-2000:]
    assert err.splitlines()[-1].startswith("bladeseg: interrupted by SIGHUP at pass "), err[-2000:]
    later = checkpoint_meta(out)
    assert later["step"] > stopped_at
    assert [r["pass"] for r in read_metrics(out)] == list(range(later["passes_done"] + 1))
    assert sorted(p.name for p in out.rglob("*") if ".tmp" in p.name) == []


def test_a_reader_that_goes_away_ends_the_command_quietly():
    proc = subprocess.Popen(BLADESEG + ["presets"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # like `| head` that has read what it wanted before bladeseg writes
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert err == "" and proc.returncode == 141  # before: a BrokenPipeError traceback, exit 1
