"""Determinism: a run does not depend on the thread count (1, 2 and 3 threads,
f64), and a resumed run is bit for bit the uninterrupted one (f32, 1 thread).

The engine sums pair forces without float atomics, in a fixed order (each
pair once, by its row owner; partners gather through reverse slots), so the
thread count cannot change a single bit. Each configuration runs in its own
process (one Taichi runtime per process) on the ``tiny`` preset: ~600
particles with friction, rotation and the moving blade, settled from the
insertion grid and then driven for two passes (thousands of steps and
hundreds of neighbour rebuilds). Every array the next step depends on is
compared: positions, velocities, angular velocities, the tangential history
and the neighbour rows, and the metrics.
"""
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from bladeseg.sim import run as R
from support import same_metrics

TESTS = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent("""
    import json, sys
    import numpy as np
    sys.path.insert(0, {tests!r})
    from bladeseg.sim import run as R
    from support import same_metrics, tiny_scene

    precision, threads, out, resume = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4] == "resume"
    knobs = [f"numerics.precision={{precision}}", f"numerics.threads={{threads}}"]
    straight = R.Run.create(tiny_scene(*knobs, "run.checkpoint_every_passes=0"), out + "/straight",
                            passes=2, console=False)
    straight.run()
    e = straight.engine
    state = e.state_dict()
    np.savez(out + "/state.npz", **state)
    report = dict(rebuilds=e.stats.rebuilds, steps=e.stats.steps,
                  spinning=int((np.abs(e.angular_velocities()).sum(1) > 0).sum()),
                  history=len(e.contact_history()) // 2, resumed_equal=None)

    if resume:
        class Crash(Exception):
            pass

        def crash(run, row):
            if row["pass"] == 2:
                raise Crash()

        crashed = R.Run.create(tiny_scene(*knobs), out + "/crashed", passes=2, console=False)
        crashed.pass_callbacks.append(crash)
        try:
            crashed.run()
        except Crash:
            pass
        crashed.close()
        resumed = R.Run.resume(out + "/crashed", console=False)
        report["resumed_from_pass"] = resumed.passes_done
        resumed.run()
        other = resumed.engine.state_dict()
        report["resumed_equal"] = sorted(k for k in state if not np.array_equal(state[k], other[k]))
        same_metrics(R.read_metrics(out + "/crashed"), R.read_metrics(out + "/straight"))
        resumed.close()
    straight.close()
    print(json.dumps(report))
""").format(tests=str(TESTS))


def run_config(tmp_path, precision, threads, resume=False):
    out = tmp_path / f"{precision}-{threads}"
    out.mkdir()
    env = dict(os.environ, BLADESEG_CACHE=str(out / "cache"))  # each settles its own bed
    proc = subprocess.run([sys.executable, "-c", SCRIPT, precision, str(threads), str(out),
                           "resume" if resume else "straight"],
                          env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    with np.load(out / "state.npz") as z:
        state = {k: z[k] for k in z.files}
    return report, state, R.read_metrics(out / "straight")


def assert_same_state(a, b, label):
    assert sorted(a) == sorted(b)
    differ = [k for k in a if not np.array_equal(a[k], b[k])]
    assert differ == [], f"{label}: {differ} differ"


THREADS = tuple(int(t) for t in os.environ.get("BLADESEG_TEST_THREADS", "2").split(","))
"""Thread counts compared with 1: 2 in CI; ``BLADESEG_TEST_THREADS=2,3`` adds 3 (docs/engine.md)."""


@pytest.mark.slow
def test_one_two_and_three_threads_are_bit_identical(tmp_path):
    one, state1, metrics1 = run_config(tmp_path, "f64", 1)
    print("f64, 1 thread:", one)
    # the case exercises what could break determinism: rebuilds, spin, stored history
    assert one["rebuilds"] > 100 and one["spinning"] > 100 and one["history"] > 100, one
    for key in ("state.position", "state.velocity", "state.angular_velocity", "rows.history"):
        assert key in state1, key
    for threads in THREADS:
        report, state, metrics = run_config(tmp_path, "f64", threads)
        assert report["rebuilds"] == one["rebuilds"], (threads, report, one)
        assert_same_state(state1, state, f"{threads} threads vs 1")
        same_metrics(metrics, metrics1)


@pytest.mark.long  # CI: f64 resumes bit-exact after a crash, Ctrl-C and SIGKILL (run_test)
def test_single_precision_with_one_thread_resumes_bit_exact(tmp_path):
    """A crash after pass 2 is recorded, resumed from pass 1's checkpoint, in
    f32 and with one thread (tests/sim/run_test.py resumes f64 with 2)."""
    report, state, _ = run_config(tmp_path, "f32", 1, resume=True)
    assert state["state.velocity"].dtype == np.float32 and state["rows.history"].dtype == np.float32
    assert report["resumed_from_pass"] == 1 and report["resumed_equal"] == [], report
