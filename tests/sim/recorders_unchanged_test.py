"""The flow recorders only read the engine: a tiny run of 2 passes with every
recorder on (every in-pass sampler stopping the loop every 50 steps) has the
same metrics.csv, bit for bit in every column but the timing ones, and the
same final positions and velocities as the run with none. (metrics.csv holds
no recorder column; a recorder that wrote into the engine, or a loop that
stepped differently when stopping at the sampling steps, would change the
trajectory, which is chaotic, and so every later column.)"""
import numpy as np
import pytest

from bladeseg.sim import run as R
from support import same_metrics, tiny_scene

pytestmark = [pytest.mark.filterwarnings("ignore:.*measured settled depth:UserWarning"), pytest.mark.slow]

ALL_ON = ("record.bump=true", "record.mean_speed=true", "record.displacement=true",
          "record.velocity_field_passes=[1,2]", "record.trajectory_passes=[1,2]", "record.layer_passes=[0,1,2]",
          "record.trajectory_bands=[[0.2,0.5],[0.5,0.9]]")
ALL_OFF = ("record.bump=false", "record.mean_speed=false", "record.displacement=false",
           "record.velocity_field_passes=[]", "record.trajectory_passes=[]", "record.layer_passes=[]")
COMMON = ("run.checkpoint_every_passes=0", "run.frames_every=none")


def finished(scene, out):
    run = R.Run.create(scene, out, passes=2, console=False, frames=False)
    run.run()
    state = {"metrics": R.read_metrics(out), "position": run.engine.positions(),
             "velocity": run.engine.particles().velocity, "recorders": {w.name for w in run.writers}}
    run.close()
    return state


def test_engine_columns_are_bit_identical_with_and_without_recorders(tmp_path):
    on = finished(tiny_scene(*COMMON, *ALL_ON), tmp_path / "on")
    off = finished(tiny_scene(*COMMON, *ALL_OFF), tmp_path / "off")
    recorders = {"bump", "layer", "mean_speed", "displacement", "velocity_field", "trajectories"}
    assert recorders <= on["recorders"] and not recorders & off["recorders"]
    assert len(on["metrics"]) == 3  # N = 0, 1, 2
    same_metrics(on["metrics"], off["metrics"])
    assert np.array_equal(on["position"], off["position"])
    assert np.array_equal(on["velocity"], off["velocity"])
    assert sorted(p.name for p in (tmp_path / "on" / "flow").iterdir() if not p.name.startswith(".")) != []
    assert not (tmp_path / "off" / "flow").exists() or not any((tmp_path / "off" / "flow").glob("*.npz"))
