"""The study's open questions as scene keys: size ratio and absolute sizes,
the large-particle fraction, friction and the blade speed each change what
they should and nothing else (counts from the slab's volume rule, the
contact table, the steps per pass and the headroom)."""
import math

import numpy as np
import pytest

from bladeseg import config as S
from bladeseg.build.engine_inputs import engine_inputs


@pytest.fixture(scope="module")
def tiny():
    return S.preset("tiny")


def volume_counts(scene):
    """(n_large, n_small) from phi L_x L_z h split by c_L, mean volumes with the spread."""
    v = scene.bed.packing_fraction * scene.L_x * scene.L_z * scene.h
    p = scene.polydispersity_effective
    mean = lambda d: math.pi / 6 * d ** 3 * (1 + p * p)  # noqa: E731
    c = scene.bed.large_fraction
    return (math.floor(c * v / mean(scene.bed.d_large) + 0.5), math.floor((1 - c) * v / mean(scene.bed.d_small) + 0.5))


@pytest.mark.parametrize("overrides", [
    {"bed.d_small": 3e-3},                                 # size ratio 2.7
    {"bed.d_large": 6e-3, "bed.d_small": 3.12e-3, "domain.width_over_dL": 3.0},  # the experiment's, 1.92
    {"bed.large_fraction": 0.3},
    {"bed.large_fraction": 0.7, "bed.polydispersity": 0.02},
])
def test_sizes_and_fraction_give_the_volume_rule_counts_and_a_clean_build(tiny, overrides):
    scene = tiny.with_overrides(overrides)
    assert (scene.n_large, scene.n_small) == volume_counts(scene)
    built = S.build_particles(scene)
    assert (built.count("large"), built.count("small")) == (scene.n_large, scene.n_small)
    d = 2 * built.radius[built.kind == 1]
    p = scene.polydispersity_effective
    assert d.min() >= (1 - p) * scene.bed.d_large and d.max() <= (1 + p) * scene.bed.d_large
    from tests.build.builder_test import pairs_closer_than_contact
    assert len(pairs_closer_than_contact(built, S.build_box(scene))[0]) == 0


def test_friction_reaches_every_kind_pair_of_the_contact_table(tiny):
    for mu in (0.0, 0.2, 0.9):
        model = engine_inputs(tiny.with_overrides({"contact.friction": mu})).contact
        np.testing.assert_array_equal(model.tables()[2], mu)


@pytest.mark.parametrize("speed", [0.05, 0.4, 1.0])
def test_blade_speed_sets_the_pass_and_the_domain_height(speed):
    base = S.preset("h5.7-r2.5")
    scene = base.with_overrides({"blade.speed": speed, "contact.contact_time": 1e-4})
    assert scene.steps_per_pass == round(scene.L_z / (speed * scene.dt))
    assert scene.headroom == max(0.02, (2 * speed) ** 2 / (2 * 9.8) + scene.bed.d_large)
    assert scene.inertial_scaling == pytest.approx(
        math.sqrt(9.8 * scene.h ** 5) / (speed * scene.h_b * scene.d_mean), rel=1e-12)


def test_a_fraction_that_leaves_a_species_out_is_refused(tiny):
    with pytest.raises(ValueError, match="bed.large_fraction"):
        tiny.with_overrides({"bed.large_fraction": 0.001})
