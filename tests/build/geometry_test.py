"""Beyond the periodic slab: the annulus's layout and channel coordinates,
and the inclined blade (numpy only; the engine's side is in
tests/engine/revolving_test.py, whole runs in tests/sim/geometry_run_test.py)."""
import math

import numpy as np
import pytest

from bladeseg import config as S
from bladeseg import kinds as K
from bladeseg.build import annulus as A
from bladeseg.build import bed_grid, blade_layout
from bladeseg.space import AnnulusChannel

from tests.build.builder_test import pairs_closer_than_contact


@pytest.fixture(scope="module")
def ring():
    return S.preset("annulus-tiny")


@pytest.fixture(scope="module")
def ring_built(ring):
    return S.build_particles(ring)


def test_channel_coordinates_invert_the_polar_map_and_scale_speeds_to_mid_channel():
    ch = AnnulusChannel(0.3, 0.2, 0.05, 0.09)
    rng = np.random.default_rng(1)
    r, y, theta = rng.uniform(0.05, 0.09, 50), rng.uniform(0, 0.02, 50), rng.uniform(0, 2 * np.pi, 50)
    p = ch.cartesian(r, y, theta)
    omega = 3.0
    v = np.stack([-omega * (p[:, 2] - ch.cz), np.zeros(50), omega * (p[:, 0] - ch.cx)], axis=1)
    out, vel = ch.to_channel(p, v)
    np.testing.assert_allclose(out[:, 0], r - 0.05, atol=1e-15)
    np.testing.assert_allclose(out[:, 1], y, atol=0)
    np.testing.assert_allclose(out[:, 2], ch.r_mid * theta, rtol=1e-12)
    # a rigid rotation is the mid-channel speed everywhere, with no radial part
    np.testing.assert_allclose(vel[:, 2], omega * ch.r_mid, rtol=1e-12)
    np.testing.assert_allclose(vel[:, 0], 0.0, atol=1e-14)
    assert ch.length == pytest.approx(2 * np.pi * 0.07, rel=1e-15)


def test_annulus_bed_fills_the_channel_with_the_slab_rule_for_counts(ring, ring_built):
    p, ch = ring_built, ring.channel
    a = ring.annulus
    area = math.pi / 4 * (a.outer_diameter ** 2 - a.inner_diameter ** 2)
    # L_x L_z is the annulus's area, so the slab's count rule gives the annulus's volume
    assert ring.L_x * ring.L_z == pytest.approx(area, rel=1e-12)
    c = S.estimate_counts(ring)
    assert (p.count("large"), p.count("small"), p.count("wall"), p.count("blade")) == \
        (c.large, c.small, c.wall, c.blade)
    r, _ = ch.polar(p.position)
    bed = ~p.is_kinematic
    assert np.all(r[bed] - p.radius[bed] > ch.r_inner) and np.all(r[bed] + p.radius[bed] < ch.r_outer)
    assert len(pairs_closer_than_contact(p, S.build_box(ring))[0]) == 0
    # the box is wide enough that no periodic image of the walls comes within reach
    box = S.build_box(ring)
    span = p.position[:, [0, 2]]
    assert np.all(span.min(0) > ring.cutoff) and np.all(span.max(0) < box.lx - ring.cutoff)


def test_annulus_walls_close_the_channel(ring, ring_built):
    p, ch = ring_built, ring.channel
    wall = p.kind == K.WALL
    r, _ = ch.polar(p.position[wall])
    y = p.position[wall, 1]
    d = ring.wall.diameter
    bottom = np.isclose(y, 0.5 * d)
    # the bottom reaches under both side walls; the side walls reach the box top
    assert r[bottom].min() < ch.r_inner - 0.5 * d and r[bottom].max() > ch.r_outer + 0.5 * d
    side = ~bottom
    assert set(np.round(r[side], 12)) == {round(ch.r_inner - 0.5 * d, 12), round(ch.r_outer + 0.5 * d, 12)}
    assert y[side].max() + 0.5 * d > ring.ly - d
    for rows in (A.bottom_rings(ring), A.side_walls(ring)):
        assert rows.hole_radius < 0.5 * ring.d_min


def test_annulus_blade_spans_the_channel_and_stands_clear_of_the_bed(ring, ring_built):
    p, ch = ring_built, ring.channel
    r, theta = ch.polar(p.position[p.kind == K.BLADE])
    d = ring.blade.diameter
    assert r.min() - 0.5 * d >= ch.r_inner - 1e-12 and r.max() + 0.5 * d <= ch.r_outer + 1e-12
    assert r.max() - r.min() > ring.L_x - 2 * d
    np.testing.assert_allclose(theta, theta[0], atol=1e-12)  # vertical and radial
    # no bed sphere touches it
    blade, bed = p.kind == K.BLADE, ~p.is_kinematic
    gap = np.linalg.norm(p.position[blade][:, None] - p.position[bed][None], axis=2) \
        - p.radius[blade][:, None] - p.radius[bed][None]
    assert gap.min() > 0


@pytest.mark.parametrize("overrides, needle", [
    ({"annulus.outer_diameter": 0.04}, "annulus.outer_diameter"),
    ({"annulus.outer_diameter": 0.06}, "channel"),
    ({"effects.sleep": True}, "effects.sleep does not combine"),
    ({"wall.diameter": 12e-3, "annulus.outer_diameter": 0.12}, "wall.diameter"),
])
def test_annulus_refusals_name_the_key(ring, overrides, needle):
    with pytest.raises(ValueError, match=needle):
        ring.with_overrides(overrides)


def test_zero_inclination_builds_the_vertical_blade_bit_for_bit():
    tiny = S.preset("tiny")
    explicit = tiny.with_overrides({"blade.inclination": 0.0})
    a, b = S.build_particles(tiny), S.build_particles(explicit)
    np.testing.assert_array_equal(a.position, b.position)
    assert a.meta["settle_cache_key"] == b.meta["settle_cache_key"]
    assert S.build_particles(tiny.with_overrides({"blade.inclination": 1.0})).meta["settle_cache_key"] \
        != a.meta["settle_cache_key"]


@pytest.mark.parametrize("angle", [-30.0, 30.0, 55.0])
def test_inclined_blade_leans_at_its_angle_with_its_height_kept(angle):
    scene = S.preset("tiny").with_overrides({"blade.inclination": angle})
    layout = blade_layout(scene)
    pos = layout.positions().reshape(layout.ny, layout.nx, 3)[:, 0]
    # rows touch along the blade, one diameter apart, at the angle from vertical
    step = np.diff(pos[:, [1, 2]], axis=0)
    np.testing.assert_allclose(np.hypot(step[:, 0], step[:, 1]), layout.diameter, rtol=1e-12)
    np.testing.assert_allclose(np.degrees(np.arctan2(-step[:, 1], -step[:, 0])), angle, atol=1e-9)
    assert pos[0, 1] + 0.5 * layout.diameter == pytest.approx(scene.blade_top, abs=1e-15)
    assert pos[-1, 1] - 0.5 * layout.diameter <= scene.wall_top  # no way under it
    built = S.build_particles(scene)
    assert len(pairs_closer_than_contact(built, S.build_box(scene))[0]) == 0
    assert built.count("blade") == layout.count
    # the blade window covers the whole footprint
    from bladeseg.sim.measure import run_window
    top_z = pos[0, 2] % scene.L_z
    window = run_window(scene, top_z)
    inside = ~window.outside(np.c_[np.zeros(layout.ny), pos[:, 1], pos[:, 2] % scene.L_z])
    assert inside.all()


def test_inclinations_past_the_limit_or_the_box_are_refused():
    tiny = S.preset("tiny")
    with pytest.raises(ValueError, match="blade.inclination must be within"):
        tiny.with_overrides({"blade.inclination": 75.0})
    with pytest.raises(ValueError, match="blade.inclination = 60 deg leans the blade"):
        tiny.with_overrides({"blade.inclination": 60.0, "record.region_behind": 2.0, "record.region_ahead": 2.5})


def test_insertion_grid_clears_the_inclined_blade_through_the_periodic_boundary():
    for angle in (-40.0, 40.0):
        scene = S.preset("tiny").with_overrides({"blade.inclination": angle})
        grid, layout = bed_grid(scene), blade_layout(scene)
        behind, ahead = layout.footprint()
        gap = 0.02 * scene.d_max
        assert grid.z0 == pytest.approx(scene.blade_z0 + 0.5 * layout.diameter + gap + ahead, abs=1e-15)
        assert grid.z0 + grid.span_z == pytest.approx(
            scene.L_z + scene.blade_z0 - 0.5 * layout.diameter - gap + behind, abs=1e-14)


def test_radial_concentration_splits_volumes_across_the_channel_and_signs_the_index():
    from bladeseg.analysis import radial_concentration
    # a large sphere near the outer wall, two small ones near the inner wall
    pos = np.array([[0.015, 0.01, 0.0], [0.003, 0.01, 0.1], [0.005, 0.02, 0.2]])
    radius = np.array([4e-3, 2e-3, 2e-3])
    kind = np.array([K.LARGE, K.SMALL, K.SMALL])
    x, c, solid, index = radial_concentration(pos, radius, kind, 0.02, 2e-3)
    assert solid.sum() == pytest.approx(4 / 3 * np.pi * np.sum(radius ** 3), rel=1e-12)
    assert index == pytest.approx((0.015 - 0.004) / 0.02, rel=1e-12)
    assert np.nanmax(c[x < 0.008]) == 0.0 and c[np.argmin(abs(x - 0.015))] == 1.0


def test_an_unset_headroom_follows_the_blade_speed():
    base = S.preset("h5.7-r2.5")
    assert base.domain.headroom is None and base.headroom == 0.02  # slow blade: the fixed 2 cm
    fast = base.with_overrides({"blade.speed": 1.0, "contact.contact_time": 1e-4})
    # a sphere thrown at twice the blade's speed rises (2 v_b)^2 / 2g, plus a large diameter
    assert fast.headroom == pytest.approx((2 * 1.0) ** 2 / (2 * 9.8) + fast.bed.d_large, rel=1e-12)
    assert fast.ly - base.ly == pytest.approx(fast.headroom - 0.02, abs=1e-12)
    assert base.with_overrides({"domain.headroom": 0.005}).headroom == 0.005  # set: as given
    assert base.with_overrides({"effects.gravity": False}).headroom == 0.02


@pytest.mark.parametrize("overrides, needle", [
    ({"effects.wall": False}, "without its walls"),
    # the bottom's real ring spacing (not the nominal sqrt(3)/2 d) opens a hole for 3 mm spheres
    ({"wall.diameter": 6e-3, "annulus.outer_diameter": 0.087, "bed.d_small": 3e-3}, "bottom has holes"),
])
def test_more_annulus_refusals(ring, overrides, needle):
    with pytest.raises(ValueError, match=needle):
        ring.with_overrides(overrides)


def test_sleep_with_an_inclined_blade_is_refused():
    with pytest.raises(ValueError, match="effects.sleep does not combine with blade.inclination"):
        S.preset("tiny").with_overrides({"blade.inclination": -30.0, "effects.sleep": True})


def test_the_settled_bed_key_follows_the_box_height_an_unset_headroom_gives():
    base = S.preset("h5.7-r2.5")
    keys = {S.settle_cache_key(base.with_overrides({"blade.speed": v, "contact.contact_time": 1e-4}))
            for v in (0.1, 0.4, 1.0)}
    slow = {S.settle_cache_key(base.with_overrides({"blade.speed": v, "contact.contact_time": 1e-4}))
            for v in (0.05, 0.1)}
    assert len(keys) == 3 and len(slow) == 1  # a slow blade's box is the fixed 2 cm one: the bed is shared


def test_annulus_window_covers_an_inclined_blade_along_the_mid_channel_arc():
    from bladeseg.sim.measure import observed, run_window
    # margins of a micrometre: the window is the footprint itself
    scene = S.preset("annulus-tiny").with_overrides({"blade.inclination": 30.0, "record.region_behind": 1e-4,
                                                      "record.region_ahead": 1e-4})
    p = observed(scene, S.build_particles(scene))
    blade = p.position[p.kind == K.BLADE]
    window = run_window(scene, blade[0, 2])
    assert not window.outside(blade).any()


def test_the_side_view_of_the_annulus_hides_its_side_walls_and_keeps_every_particle(ring, ring_built):
    from bladeseg.viz.run_view import side_view
    seen = side_view(ring, ring_built)
    assert len(seen) == len(ring_built)
    x = seen.position[:, 0]
    wall = seen.kind == K.WALL
    hidden = seen.radius == 0
    # exactly the side walls (outside the channel, above the bottom) vanish; the bed and the blade stay
    np.testing.assert_array_equal(hidden, wall & ((x < 0) | (x > ring.L_x)))
    assert not hidden[~wall].any() and hidden[wall & (seen.position[:, 1] > ring.wall_top)].all()
    tiny = S.preset("tiny")
    built = S.build_particles(tiny)
    assert side_view(tiny, built) is built  # the slab: as it is
