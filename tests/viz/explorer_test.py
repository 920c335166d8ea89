"""The notebook explorer: the run a button launches has the controls' values,
a refused value is one line in the output area, and the live blade's speed
change keeps the blade where it stands and moves it at the new speed."""
import numpy as np
import pytest

from bladeseg import config as S
from bladeseg.viz import explorer as X

ipywidgets = pytest.importorskip("ipywidgets")
pytestmark = pytest.mark.filterwarnings("ignore:.*measured settled depth:UserWarning")


def test_controls_map_to_scene_keys():
    base = S.preset("tiny")
    values = {"height_ratio": 3.5, "speed": 0.25, "depth": 2.5, "size_ratio": 2.5, "large_fraction": 0.3,
              "friction": 0.2}
    scene = X.scene_for(base, values, passes=3, label="probe")
    assert scene.blade.height_ratio == 3.5 and scene.blade.speed == 0.25
    assert scene.bed.depth_over_dL == 2.5 and scene.bed.large_fraction == 0.3 and scene.contact.friction == 0.2
    assert scene.bed.d_small == base.bed.d_small
    assert scene.bed.d_large == pytest.approx(2.5 * base.bed.d_small, rel=1e-15)
    assert scene.run.passes == 3 and scene.name == "probe"
    assert X.values_of(base) == {"height_ratio": 2.5, "speed": 0.4, "depth": 2.0, "size_ratio": 2.0,
                                 "large_fraction": 0.5, "friction": 0.4}


@pytest.mark.slow
@pytest.mark.long  # CI: the explorer's live run (the blade speed test)
def test_button_runs_the_controls_values_and_keeps_the_result(tmp_path):
    explorer = X.Explorer("tiny", passes=1, out=tmp_path, width=320)
    explorer.widget()
    explorer.controls["friction"].value = 0.25
    explorer.controls["height_ratio"].value = 3.0
    explorer.button.click()                       # what a click does: the button's handlers
    (result,) = explorer.results
    scene = S.Scene.from_toml(result.run_dir / "scene.toml")
    assert scene.contact.friction == 0.25 and scene.blade.height_ratio == 3.0 and scene.run.passes == 1
    assert result.values["friction"] == 0.25
    assert list(result.passes) == [0, 1] and np.all((result.ycm > -1) & (result.ycm < 1))
    rows = explorer.table()
    assert list(rows.index) == ["run-1"] and rows.loc["run-1", "friction"] == 0.25
    assert rows.loc["run-1", "Y_CM last"] == result.ycm[-1]
    (line,) = explorer.figure().axes[0].get_lines()
    assert list(line.get_ydata()) == list(result.ycm)


def test_a_refused_value_is_one_line_in_the_output_not_a_traceback(tmp_path):
    explorer = X.Explorer("tiny", passes=1, out=tmp_path)
    explorer.widget()
    explorer.controls["large_fraction"].value = 1.0
    assert explorer.launch_from_controls() is None
    assert explorer.results == [] and not (tmp_path / "run-1").exists()
    (text,) = [o["text"] for o in explorer.output.outputs]
    assert text.count("\n") == 1 and text.startswith("bladeseg: error: ")
    assert "bed.large_fraction" in text and "Traceback" not in text


@pytest.mark.slow
def test_live_blade_speed_change_is_continuous_and_takes_the_new_speed(tmp_path):
    live = X.LiveBlade("tiny", out=tmp_path, batch=20, width=320)
    try:
        engine, L_z = live.engine, live.scene.L_z
        old = live.speed
        assert old == live.scene.blade.speed
        live.advance()
        before = X.blade_positions(engine)
        live.widget()
        live.slider.value = 0.15                   # the slider's observer calls set_speed
        assert live.speed == 0.15
        assert np.array_equal(X.blade_positions(engine), before)     # it continues from where it stands
        t0 = engine.time
        live.advance(2)
        dz = X.blade_positions(engine)[:, 2] - before[:, 2]
        dz -= L_z * np.round(dz / L_z)                                # periodic in z
        elapsed = engine.time - t0
        # the blade is kinematic: every sphere moves at v_b exactly, up to the position's round-off
        assert np.allclose(dz / elapsed, 0.15, rtol=0, atol=1e-9 / elapsed)
        dxy = X.blade_positions(engine)[:, :2] - before[:, :2]
        assert np.abs(dxy).max() < 1e-12
    finally:
        live.close()
