"""Runs with the sleep effect: the awake fractions are recorded, and a run
interrupted mid-pass resumes bit for bit (sleepers, frozen pairs and the
recorder's partial samples included)."""
import numpy as np
import pytest

from bladeseg.io import flow as F
from bladeseg.sim import run as R
from support import same_metrics, tiny_scene

# xdist_group: every test of the module on one worker, so its module fixture (real runs) is computed once
pytestmark = [pytest.mark.filterwarnings("ignore:.*measured settled depth:UserWarning"),
              pytest.mark.xdist_group("sleep_run")]

SLEEPY = ("effects.sleep=true", "sleep.speed=1.0", "sleep.calm_time=1.0", "sleep.force_change=1000",
          "sleep.wake_behind=1.0", "record.sample_interval=0.02")
"""tiny's bed never comes to rest (its blade is fast for its size): a generous speed threshold makes
part of it sleep (and only the wake zone wakes it), which is what these tests need."""


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    out = tmp_path_factory.mktemp("sleep-straight")
    run = R.Run.create(tiny_scene(*SLEEPY, "run.checkpoint_every_passes=0"), out, passes=2, console=False)
    run.run()
    yield {"dir": out, "state": run.engine.state_dict(), "metrics": R.read_metrics(out)}
    run.close()


def test_awake_fractions_are_recorded_per_pass(straight):
    awake = F.read_awake(straight["dir"])
    assert list(awake["pass"]) == [1, 2]
    steps = R.Run.pass_steps(tiny_scene())
    assert list(awake["samples"]) == [int(np.ceil(steps / 100))] * 2  # every 0.02 s = 100 steps
    for lo, mean, hi in zip(awake["awake_fraction_min"], awake["awake_fraction_mean"], awake["awake_fraction_max"]):
        assert 0.0 < lo <= mean <= hi <= 1.0
    assert awake["awake_fraction_min"].min() < 1.0  # some of the bed did sleep


@pytest.mark.long  # CI: the engine's sleeping resume (tests/engine/sleep_test.py) and the run's ctrl-c resume
def test_ctrl_c_mid_pass_with_sleepers_resumes_bit_exact(straight, tmp_path):
    out = tmp_path / "interrupted"
    run = R.Run.create(tiny_scene(*SLEEPY, "run.frames_every=0.05"), out, passes=2, console=False)
    frames = []

    def frame(engine):
        frames.append(engine.step_count)
        if len(frames) == 7:  # half way through pass 2
            assert engine.awake_count() < engine.n_free
            raise KeyboardInterrupt

    run.frame_callbacks.append(frame)
    with pytest.raises(R.RunInterrupted):
        run.run()
    run.close()
    resumed = R.Run.resume(out, console=False)
    resumed.run()
    state = resumed.engine.state_dict()
    assert [k for k in straight["state"] if not np.array_equal(straight["state"][k], state[k])] == []
    same_metrics(R.read_metrics(out), straight["metrics"])
    a, b = F.read_awake(out), F.read_awake(straight["dir"])
    for key in F.AWAKE_COLUMNS:
        np.testing.assert_array_equal(a[key], b[key])
    resumed.close()
