"""Scenes that cannot work are refused before anything is allocated, with
the estimate and the knob: too many steps per pass or to settle, more memory
than the machine has, valid numbers that are absurd (a seed beyond 64 bits,
one species, a blade that jumps through spheres, friction or density no
material has), a backend that is not available."""
import math
import os
import subprocess
import sys

import pytest

from bladeseg import config as S
from bladeseg.config import resources as R
from bladeseg.errors import ConfigError
from tests.support import tiny_scene


def refusal(*overrides):
    with pytest.raises(ConfigError) as err:
        tiny_scene(*overrides)
    return str(err.value)


def test_a_contact_time_that_makes_a_pass_too_long_is_refused():
    # t_c = 4e-9 s at dt = t_c/20: L_z / (v_b dt) = 0.08 / (0.4 x 2e-10) = 1e9 steps per pass
    text = refusal("contact.contact_time=4e-9")
    assert "contact.contact_time = 4e-09 s" in text and "1e+09 steps" in text and "1e+08" in text


def test_a_blade_so_slow_that_a_pass_is_infinite_is_refused_not_overflowed():
    # before: int(round(inf)) raised OverflowError from Scene.steps_per_pass
    text = refusal("blade.speed=1e-306")  # L_z / (v_b dt) overflows to inf
    assert "steps of dt" in text and "blade.speed" in text


def test_a_settle_longer_than_the_step_limit_is_refused():
    text = refusal("preparation.blade_start_time=1e6")
    assert "preparation.blade_start_time = 1e+06 s" in text and "5e+09 steps" in text


def test_the_step_limit_admits_every_preset():
    for name in S.list_presets():
        scene = S.preset(name)
        assert scene.steps_per_pass <= R.MAX_STEPS


def test_a_trajectory_frame_more_often_than_every_step_is_refused():
    dt = tiny_scene().dt
    text = refusal(f"run.dump_every={dt / 1000:g}")
    assert "run.dump_every" in text and "shorter than one step" in text
    assert tiny_scene(f"run.dump_every={dt:g}").run.dump_every == pytest.approx(dt)  # every step: allowed


@pytest.mark.parametrize("seed", [2 ** 63, 2 ** 64, 2 ** 70])
def test_a_seed_beyond_64_bits_is_refused(seed):
    text = refusal(f"seed={seed}")
    assert "seed must be an integer from 0 to 2**63 - 1" in text


def test_the_largest_64_bit_seed_is_accepted():
    assert tiny_scene(f"seed={2 ** 63 - 1}").seed == 2 ** 63 - 1


@pytest.mark.parametrize("fraction", [0.0, 1.0])
def test_a_bed_of_one_species_is_refused_with_the_reason(fraction):
    text = refusal(f"bed.large_fraction={fraction}")
    assert "bed.large_fraction" in text and "Y_CM" in text and "undefined" in text


def test_a_fraction_that_rounds_one_species_away_is_refused():
    # c_L = 1e-4 of the tiny bed's solid volume is far less than one large sphere
    text = refusal("bed.large_fraction=1e-4")
    assert "gives 0 large" in text and "Y_CM is undefined" in text


def test_a_blade_that_moves_more_than_a_tenth_of_a_small_sphere_per_step_is_refused():
    # tiny at t_c = 0.5 ms (4 ms is too soft for 5 m/s), dt = t_c/5 = 0.1 ms; at 5 m/s the blade
    # moves 0.5 mm per step, a tenth of d_min = 3.6 mm is 0.36 mm
    text = refusal("numerics.tc_over_dt=5", "blade.speed=5", "domain.headroom=2.6", "contact.contact_time=0.5e-3")
    assert text.split(": ", 1)[1].startswith("numerics.tc_over_dt = 5 with blade.speed = 5 m/s")
    want = math.ceil(5 * 0.5e-3 / (0.1 * 0.9 * 4e-3))
    assert f"numerics.tc_over_dt >= {want}" in text
    tiny_scene(f"numerics.tc_over_dt={want}", "blade.speed=5", "domain.headroom=2.6",
               "contact.contact_time=0.5e-3")  # the advice works


@pytest.mark.parametrize("key,value", [("contact.friction", 11.0), ("bed.density", 2.5),
                                       ("bed.density", 2.5e6)])
def test_absurd_material_values_are_refused(key, value):
    assert key in refusal(f"{key}={value}")


def test_memory_beyond_the_machine_is_refused_with_the_estimate(monkeypatch):
    monkeypatch.delenv(R.ALLOW_LARGE_ENV, raising=False)
    scene = tiny_scene()
    need = R.memory_estimate(scene, S.estimate_counts(scene)).total
    monkeypatch.setattr(R, "available_memory", lambda: need - 1)
    text = refusal()
    assert "domain.width_over_dL" in text and f"{need / 2 ** 30:.3g} GiB" in text and R.ALLOW_LARGE_ENV in text
    monkeypatch.setattr(R, "available_memory", lambda: need)
    tiny_scene()
    monkeypatch.setattr(R, "available_memory", lambda: need - 1)
    monkeypatch.setenv(R.ALLOW_LARGE_ENV, "1")
    tiny_scene()


def test_a_huge_headroom_is_refused_naming_it(monkeypatch):
    monkeypatch.delenv(R.ALLOW_LARGE_ENV, raising=False)
    monkeypatch.setattr(R, "available_memory", lambda: 2 ** 30)
    # 1e5 m of headroom: 1.1e7 cells of 9 mm in y per column
    text = refusal("domain.headroom=1e5")
    assert text.split(": ", 1)[1].startswith("domain.headroom: the scene needs about")


def test_the_memory_estimate_follows_the_engine_fields():
    """The estimate's rows are at least those the tiny engine ends its first
    rebuild with (grown past the engine's first guess by the wall spheres
    under a large sphere) and within the growth margin of them, and its
    Taichi fields add up the dtypes of bladeseg.engine.fields."""
    from bladeseg.sim.settle import make_engine
    scene = tiny_scene()
    engine = make_engine(scene)
    est = R.memory_estimate(scene, S.estimate_counts(scene))
    assert est.particles == engine.n
    assert engine.rows.capacity <= est.capacity <= 1.25 * engine.rows.capacity
    # the rows' fields as allocated: i32 index, old tag, reverse slot; f64 pair force, torque, history, old history
    slot = 3 * 4 + 4 * 3 * 8
    assert est.rows == engine.n * (40 + est.capacity * slot)


def test_an_unavailable_backend_gives_one_line_naming_the_available_ones(tmp_path):
    from bladeseg.runtime import available_arches
    missing = [a for a in ("cuda", "metal") if a not in available_arches()]
    if not missing:
        pytest.skip("every backend is available here")
    arch = missing[0]
    env = dict(os.environ, BLADESEG_CACHE=str(tmp_path / "cache"))
    out = subprocess.run([sys.executable, "-m", "bladeseg", "run", "--preset", "tiny", "--arch", arch,
                          "--out", str(tmp_path / "run")], capture_output=True, text=True, env=env, timeout=300)
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(lines) == 1, out.stderr
    assert lines[0].startswith(f"bladeseg: error: numerics.arch = '{arch}'")
    assert "backends available here: cpu" in lines[0]
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("argv,names", [
    (["--set", f"seed={2 ** 64}"], "seed must be an integer"),
    (["--set", "bed.large_fraction=1"], "bed.large_fraction"),
    (["--set", "contact.contact_time=4e-9"], "contact.contact_time"),
])
def test_cli_refusals_are_one_line_naming_the_key(tmp_path, capsys, argv, names):
    from bladeseg.cli import main
    rc = main(["run", "--preset", "tiny", "--out", str(tmp_path / "run"), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("bladeseg: error: ") and names in err[0], err
    assert not (tmp_path / "run").exists()


def test_cli_refuses_an_empty_scene_file_naming_it(tmp_path, capsys):
    from bladeseg.cli import main
    scene = tmp_path / "empty.toml"
    scene.write_text("")
    rc = main(["run", str(scene), "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and str(scene) in err[0] and "holds no keys" in err[0], err
