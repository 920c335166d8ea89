"""Scene validation, keys, TOML, overrides and derived quantities."""
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from bladeseg import config as S
from bladeseg.config import Scene


# ---------------------------------------------------------------- validation

@pytest.mark.parametrize("override, field", [
    ("bed.d_large=-8e-3", "bed.d_large"),
    ("bed.d_small=0", "bed.d_small"),
    ("bed.d_small=0.01", "bed.d_small"),
    ("bed.large_fraction=1.5", "bed.large_fraction"),
    ("bed.large_fraction=-0.1", "bed.large_fraction"),
    ("bed.polydispersity=0.6", "bed.polydispersity"),
    ("bed.packing_fraction=0.9", "bed.packing_fraction"),
    ("bed.density=0", "bed.density"),
    ("contact.contact_time=0", "contact.contact_time"),
    ("contact.contact_time=-1e-3", "contact.contact_time"),
    ("contact.restitution=0", "contact.restitution"),
    ("contact.restitution=1.2", "contact.restitution"),
    ("contact.friction=-0.1", "contact.friction"),
    ("contact.kinematic_mass=heavy", "contact.kinematic_mass"),
    ("numerics.tc_over_dt=4", "numerics.tc_over_dt"),
    ("numerics.precision=f16", "numerics.precision"),
    ("numerics.threads=0", "numerics.threads"),
    ("blade.height_ratio=1", "blade.height_ratio"),
    ("blade.height_ratio=0.8", "blade.height_ratio"),
    ("blade.height_ratio=50", "blade.height_ratio"),
    ("blade.speed=0", "blade.speed"),
    ("domain.width_over_dL=2", "domain.width_over_dL"),
    ("wall.diameter=0", "wall.diameter"),
    ("preparation.start=soon", "preparation.start"),
    ("run.passes=-1", "run.passes"),
    ("seed=-3", "seed"),
    ("name=a/b", "name"),
    ("effects.gravity=1", "effects.gravity"),
    ("seed=1.5", "seed"),
    ("blade.speed=fast", "blade.speed"),
    ("bed.d_large=inf", "bed.d_large"),
])
def test_bad_inputs_name_the_field(override, field):
    with pytest.raises(ValueError, match=re.escape(field)):
        S.preset("h5.7-r2.5").with_overrides([override])


def test_dt_limit_is_t_c_over_5():
    S.preset("tiny").with_overrides(["numerics.tc_over_dt=5"])  # at the limit: fine
    with pytest.raises(ValueError, match="t_c/5"):
        S.preset("tiny").with_overrides(["numerics.tc_over_dt=4.9"])


def test_width_limit_is_two_cutoff_cells():
    scene = S.preset("tiny")
    assert scene.L_x == pytest.approx(2 * (1.1 * 8e-3 + scene.numerics.skin))  # tiny sits at the limit
    with pytest.raises(ValueError, match="domain.width_over_dL"):
        scene.with_overrides(["domain.width_over_dL=2.29"])
    with pytest.raises(ValueError, match="domain.width_over_dL"):
        scene.with_overrides(["numerics.skin=1e-3"])  # a larger skin widens the minimum


def test_all_errors_reported_at_once():
    with pytest.raises(ValueError) as err:
        S.preset("tiny").with_overrides(["contact.friction=-1", "contact.restitution=2"])
    assert "contact.friction" in str(err.value) and "contact.restitution" in str(err.value)


def test_short_domain_warns():
    with pytest.warns(UserWarning, match="domain.length_over_h"):
        S.preset("tiny").with_overrides(["domain.length_over_h=4"])


def test_unsettled_start_warns():
    with pytest.warns(UserWarning, match="preparation.blade_start_time"):
        S.preset("h5.7-r2.5").with_overrides(["preparation.blade_start_time=0.2"])


# ---------------------------------------------------------------- keys, TOML, overrides

@pytest.mark.parametrize("key, nearest", [
    ("blade.heigth_ratio", "blade.height_ratio"),
    ("blade.sped", "blade.speed"),
    ("height_ratio", "blade.height_ratio"),
    ("contact.restitutoin", "contact.restitution"),
    ("sede", "seed"),
])
def test_unknown_key_suggests_the_nearest(key, nearest):
    with pytest.raises(ValueError, match=re.escape(f"did you mean '{nearest}'")):
        S.preset("tiny").with_overrides([f"{key}=1"])


def test_unknown_keys_in_dicts_and_files(tmp_path):
    with pytest.raises(ValueError, match=re.escape("'blade.speed'")):
        Scene.from_dict({"blade": {"sped": 0.2}})
    with pytest.raises(ValueError, match=re.escape("'blade")):
        Scene.from_dict({"blades": {"speed": 0.2}})
    path = tmp_path / "bad.toml"
    path.write_text("[contact]\nfriction = 0.3\nrestitution_ = 0.5\n")
    with pytest.raises(ValueError, match=re.escape("'contact.restitution'")):
        Scene.from_toml(path)


@pytest.mark.parametrize("name", S.list_presets())
def test_toml_round_trip_of_presets(name, tmp_path):
    scene = S.preset(name)
    path = scene.to_toml(tmp_path / f"{name}.toml")
    assert Scene.from_toml(path) == scene
    assert Scene.from_dict(scene.to_dict()) == scene


def test_toml_round_trip_of_unusual_values(tmp_path):
    scene = S.preset("tiny").with_overrides(
        ["numerics.threads=3", "run.frames_every=0.0123456789012345", 'name="odd_Name-1.5"',
         "bed.density=2456.000000000001", "contact.normal_clamp=true", "contact.kinematic_mass=sphere"])
    again = Scene.from_toml(scene.to_toml(tmp_path / "s.toml"))
    assert again == scene and again.run.frames_every == 0.0123456789012345 and again.numerics.threads == 3
    text = (tmp_path / "s.toml").read_text()
    assert "[numerics]" in text and "threads = 3" in text
    unset = Scene.from_toml(S.preset("tiny").to_toml(tmp_path / "t.toml"))
    assert unset.numerics.threads is None and unset.run.frames_every is None


def test_partial_toml_takes_defaults(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text('name = "mine"\n[blade]\nheight_ratio = 5\n[numerics]\nprecision = "f32"\n')
    scene = Scene.from_toml(path)
    assert scene == Scene(name="mine", blade=S.BladeSpec(height_ratio=5.0),
                          numerics=S.NumericsSpec(precision="f32"))
    assert isinstance(scene.blade.height_ratio, float)


def test_overrides():
    base = S.preset("h5.7-r2.5")
    scene = base.with_overrides(["blade.height_ratio=5", "seed=3", "numerics.precision=f32",
                                 "run.frames_every=0.05", "blade.speed=1", 'name="b"'])
    assert scene.blade.height_ratio == 5.0 and scene.h_b == pytest.approx(base.h / 5)
    assert scene.seed == 3 and scene.numerics.precision == "f32" and scene.run.frames_every == 0.05
    assert scene.blade.speed == 1.0 and isinstance(scene.blade.speed, float) and scene.name == "b"
    assert base.blade.height_ratio == 2.5 and base.seed == 0  # the original is untouched
    assert scene.with_overrides(["run.frames_every=none"]).run.frames_every is None
    assert base.with_overrides({"blade.height_ratio": 4}).blade.height_ratio == 4.0
    with pytest.raises(ValueError, match="key=value"):
        base.with_overrides(["blade.height_ratio"])
    with pytest.raises(ValueError, match="section"):
        base.with_overrides(["blade=3"])
    with pytest.raises(ValueError, match="contact.friction"):
        base.with_overrides(["contact.friction=none"])


# ---------------------------------------------------------------- derived

def test_derived_quantities():
    scene = S.preset("h11-r4")
    assert scene.h == pytest.approx(11 * 8e-3) and scene.h_b == pytest.approx(0.022)
    assert scene.L_z == pytest.approx(9.5 * 0.088) and scene.pass_time == pytest.approx(8.36)
    assert scene.d_mean == pytest.approx(6e-3) and scene.wall_top == 2.2e-3
    c = scene.contact
    assert c.kn_per_meff == pytest.approx((math.pi / 0.5e-3) ** 2 + (math.log(0.8) / 0.5e-3) ** 2)
    assert c.kt_per_meff == pytest.approx(2 / 7 * c.kn_per_meff)
    assert scene.inertial_scaling == pytest.approx(
        math.sqrt(9.8 * 0.088 ** 5) / (0.1 * 0.022 * 6e-3))
    assert scene.rest_kinetic_energy_joules == pytest.approx(1e-4 * scene.mean_particle_mass * 9.8 * 6e-3)


def test_arch_choices_mirror_the_runtime():
    from bladeseg import backends, runtime
    assert set(S.ARCHES) == set(runtime.ARCHES) and set(S.PRECISIONS) == set(runtime.PRECISIONS)
    assert S.ARCHES is backends.ARCHES and S.PRECISIONS is backends.PRECISIONS  # one home


def test_steps_per_pass_is_the_runs_rounding():
    # One definition: the run advances L_z / (v_b dt) rounded to nearest; a
    # ceiling gave 8637 for this scene.
    scene = S.preset("demo").with_overrides(["blade.speed=0.33"])
    assert scene.steps_per_pass == 8636
    for name in ("tiny", "demo", "h5.7-r2.5", "h16.3-r10"):
        sc = S.preset(name)
        assert sc.steps_per_pass == max(1, int(round(sc.L_z / (sc.blade.speed * sc.dt))))


def test_module_does_not_import_taichi():
    code = ("import sys, bladeseg.config, bladeseg.build, bladeseg.build.engine_inputs, bladeseg.contact; "
            "assert 'taichi' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=str(Path(__file__).parents[2]))


# ---------------------------------------------------------------- the [record] table

def test_record_arrays_round_trip_through_toml_and_json(tmp_path):
    """Array parameters are written as TOML arrays, read back as tuples, and
    come out of to_dict as lists (so a checkpoint's JSON scene compares equal)."""
    import json
    scene = S.preset("tiny").with_overrides(["record.velocity_field_passes=[5, 6]",
                                             "record.trajectory_bands=[[0.1, 0.2], [0.7, 0.75]]"])
    assert scene.record.trajectory_bands == ((0.1, 0.2), (0.7, 0.75))
    path = scene.to_toml(tmp_path / "s.toml")
    assert "velocity_field_passes = [5, 6]" in path.read_text()
    assert Scene.from_toml(path) == scene
    d = scene.to_dict()
    assert d["record"]["trajectory_bands"] == [[0.1, 0.2], [0.7, 0.75]]
    assert json.loads(json.dumps(d)) == d


@pytest.mark.parametrize("overrides, message", [
    (["record.region_behind=2.5", "record.region_ahead=2.5"],
     "record.region_behind + record.region_ahead = 5 h must be shorter than L_z = 5 h"),
    (["record.region_ahead=2.6"], "record.region_behind and record.region_ahead must be at most L_z/2 = 2.5 h"),
    (["record.trajectory_window=[1, 3]"], "record.trajectory_window ends 3 h ahead of the blade, beyond L_z/2"),
    (["record.trajectory_bands=[[0.2]]"], "record.trajectory_bands[0] must be an array of 2 values"),
    (["record.layer_passes=[1.5]"], "record.layer_passes[0] must be an integer"),
])
def test_record_table_refuses_what_does_not_fit_naming_the_key(overrides, message):
    """Limits: the window and the tracer window are minimum-image distances from the blade (tiny: L_z = 5 h)."""
    with pytest.raises(ValueError, match=re.escape(message)):
        S.preset("tiny").with_overrides(overrides)
