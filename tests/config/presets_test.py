"""The presets: the study's twelve cases, the small scenes, names and descriptions."""
import re
import warnings

import pytest

from bladeseg import config as S


def test_study_reference_case_size():
    scene = S.preset("h5.7-r2.5")
    c = S.estimate_counts(scene)
    # The LAMMPS peer builds 9459 bed particles at phi = 0.60, so ~9.8k at 0.62.
    assert 9459 * 0.62 / 0.60 * 0.99 < c.bed < 9459 * 0.62 / 0.60 * 1.01
    assert 4700 <= c.wall <= 4950
    assert 14000 <= c.total <= 15200
    # spec section 4: "about 430 000 steps" per pass at dt = t_c/50
    assert scene.dt == pytest.approx(1e-5, rel=1e-12)
    assert scene.steps_per_pass == 433200


def test_the_twelve_study_cases():
    study = [n for n in S.list_presets() if n.startswith("h")]
    assert study == ["h5.7-r2.5", "h5.7-r5", "h5.7-r8", "h5.7-r10",
                     "h11-r2.5", "h11-r4", "h11-r5", "h11-r10",
                     "h16.3-r2.5", "h16.3-r4", "h16.3-r5", "h16.3-r10"]
    for name in study:
        scene = S.preset(name)
        depth, ratio = (float(x) for x in re.fullmatch(r"h([\d.]+)-r([\d.]+)", name).groups())
        assert scene.h == pytest.approx(depth * 8e-3) and scene.h_b == pytest.approx(scene.h / ratio)
        assert scene.L_z / scene.h == pytest.approx(6.5 if depth == 16.3 else 9.5)
        assert scene.L_x == pytest.approx(6 * 8e-3)
        assert scene.contact.contact_time == 0.5e-3 and scene.numerics.tc_over_dt == 50
        assert scene.blade.speed == 0.1 and scene.preparation.blade_start_time == 3.0
        assert 14000 <= S.estimate_counts(scene).total <= 72000


def test_small_presets_are_small():
    assert S.estimate_counts(S.preset("tiny")).total < 700
    assert S.estimate_cost(S.preset("demo")) < S.estimate_cost(S.preset("h5.7-r2.5")) / 100


def test_unknown_preset_suggests_a_name():
    with pytest.raises(ValueError, match=re.escape("'h5.7-r2.5'")):
        S.preset("h5.7-r2,5")


def test_presets_validate_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in S.list_presets():
            S.preset(name).validate()
            assert S.preset_description(name)
