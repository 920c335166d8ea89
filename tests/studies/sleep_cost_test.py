"""``bladeseg study sleep``: paired runs from one settled bed."""
import pytest

from bladeseg.studies import sleep_cost as SC
from support import tiny_scene

pytestmark = pytest.mark.filterwarnings("ignore:.*measured settled depth:UserWarning")


@pytest.mark.long  # CI: the engine's nobody-asleep step equals the step without the effect
def test_thresholds_that_never_trigger_give_the_awake_run_bit_for_bit(tmp_path):
    scene = tiny_scene("sleep.speed=1e-12", "sleep.wake_behind=1.0")
    result = SC.sleep_cost(scene, passes=2, chunks_per_pass=4, log=None, max_chunks=3)
    (row,) = result["rows"]  # stopped after 3 of the first pass's 4 chunks
    assert row["chunks"] == 3 and result["summary"]["max_chunks"] == 3
    assert row["awake_mean"] == 1.0 and row["awake_min"] == 1.0
    assert row["ycm_on"] == row["ycm_off"]  # nobody asleep: the same trajectory
    assert row["max_overlap_on_over_dS"] == row["max_overlap_off_over_dS"]
    assert row["wall_on"] > 0 and row["speedup_min"] <= row["speedup_median"] <= row["speedup_max"]
    assert row["far_field_median_speed"] > row["sleep_speed"]  # why nobody slept
    paths = SC.write(result, tmp_path)
    assert "| 1 (3) |" in (tmp_path / "sleep.md").read_text() and len(paths) == 2
