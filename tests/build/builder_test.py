"""The initial-state builder: species counts, the wall lattice, the blade,
the insertion grid, the box and meta, determinism and the settle cache key."""
import math
import re

import numpy as np
import pytest
from scipy.spatial import cKDTree

from bladeseg import kinds as K
from bladeseg import config as S


@pytest.fixture(scope="module")
def tiny():
    return S.preset("tiny")


@pytest.fixture(scope="module")
def tiny_built(tiny):
    return S.build_particles(tiny)


@pytest.fixture(scope="module")
def demo_built():
    return S.build_particles(S.preset("demo"))


def mean_cube(d, p):
    """E[D^3] for D uniform in [(1-p) d, (1+p) d], integrated directly."""
    a, b = (1 - p) * d, (1 + p) * d
    return (b ** 4 - a ** 4) / (4 * (b - a)) if p > 0 else d ** 3


# ---------------------------------------------------------------- counts

@pytest.mark.parametrize("overrides", [[], ["bed.large_fraction=0.3"], ["bed.large_fraction=0.8"],
                                       ["effects.polydispersity=false"], ["bed.polydispersity=0.05"]])
def test_species_counts_follow_large_fraction_and_mean_volumes(tiny, overrides):
    scene = tiny.with_overrides(overrides)
    p = scene.bed.polydispersity if scene.effects.polydispersity else 0.0
    solid = scene.bed.packing_fraction * scene.L_x * scene.L_z * scene.h
    v_large = math.pi / 6 * mean_cube(scene.bed.d_large, p)
    v_small = math.pi / 6 * mean_cube(scene.bed.d_small, p)
    want_large = scene.bed.large_fraction * solid / v_large
    want_small = (1 - scene.bed.large_fraction) * solid / v_small
    built = S.build_particles(scene)
    n_large, n_small = built.count("large"), built.count("small")
    assert abs(n_large - want_large) <= 0.5 and abs(n_small - want_small) <= 0.5
    assert (n_large, n_small) == (built.meta["n_large"], built.meta["n_small"])
    # diameters within their polydisperse ranges, and exactly nominal without polydispersity
    d = 2 * built.radius
    for kind, nominal in (("large", scene.bed.d_large), ("small", scene.bed.d_small)):
        dk = d[built.kind == K.code(kind)]
        assert dk.min() >= (1 - p) * nominal * (1 - 1e-12) and dk.max() <= (1 + p) * nominal * (1 + 1e-12)
        if p == 0:
            assert np.all(dk == nominal)
        else:  # the draw fills its range, not a fraction of it
            assert dk.max() - dk.min() > p * nominal


def test_estimate_counts_match_the_built_particles(tiny_built, demo_built):
    for scene, built in ((S.preset("tiny"), tiny_built), (S.preset("demo"), demo_built)):
        c = S.estimate_counts(scene)
        assert (c.large, c.small, c.wall, c.blade) == (
            built.count("large"), built.count("small"), built.count("wall"), built.count("blade"))
        assert c.total == len(built)
        assert S.estimate_cost(scene) == c.total * scene.steps_per_pass


# ---------------------------------------------------------------- geometry

def pairs_closer_than_contact(particles, box):
    """Pairs (i, j) that overlap or touch, bed-involving only, with the
    minimum image in x and z. y is not periodic: a boxsize far above the
    domain makes it effectively open."""
    pos = particles.position.copy()
    assert np.all((pos[:, 0] >= 0) & (pos[:, 0] < box.lx) & (pos[:, 2] >= 0) & (pos[:, 2] < box.lz))
    assert np.all((pos[:, 1] - particles.radius >= 0) & (pos[:, 1] + particles.radius <= box.ly))
    tree = cKDTree(pos, boxsize=[box.lx, 10 * box.ly, box.lz])
    pairs = tree.query_pairs(2 * particles.radius.max(), output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    dist = np.linalg.norm(box.minimum_image(pos[i] - pos[j]), axis=1)
    either_bed = ~(particles.is_kinematic[i] & particles.is_kinematic[j])
    bad = either_bed & (dist <= particles.radius[i] + particles.radius[j])
    return pairs[bad], len(pairs)


@pytest.mark.parametrize("which", ["tiny", "demo"])
def test_no_overlaps(which, tiny_built, demo_built):
    scene = S.preset(which)
    built = tiny_built if which == "tiny" else demo_built
    bad, n_pairs = pairs_closer_than_contact(built, S.build_box(scene))
    assert n_pairs > 0  # the check looked at something
    assert len(bad) == 0, f"{len(bad)} overlapping pairs, first {bad[:3].tolist()}"
    bed = ~built.is_kinematic
    assert np.all(built.position[bed, 1] - built.radius[bed] > scene.wall_top)


def test_overlap_check_detects_an_overlap(tiny_built, tiny):
    broken = tiny_built.subset(np.ones(len(tiny_built), bool))
    bed = np.flatnonzero(~broken.is_kinematic)
    broken.position[bed[1]] = broken.position[bed[0]] + [0, 0.9 * (broken.radius[bed[0]] + broken.radius[bed[1]]), 0]
    assert len(pairs_closer_than_contact(broken, S.build_box(tiny))[0]) >= 1


def test_no_overlaps_without_blade_and_in_the_study_scene():
    for scene in (S.preset("tiny").with_overrides(["blade.enabled=false"]), S.preset("h5.7-r2.5")):
        built = S.build_particles(scene)
        assert len(pairs_closer_than_contact(built, S.build_box(scene))[0]) == 0


@pytest.mark.parametrize("lattice", ["triangular", "square"])
@pytest.mark.parametrize("which", ["tiny", "demo", "h5.7-r2.5"])
def test_wall_lattice_repeats_exactly(which, lattice):
    scene = S.preset(which).with_overrides([f"wall.lattice={lattice}"])
    wall = S.wall_lattice(scene)
    assert wall.nx * wall.ax == pytest.approx(scene.L_x, rel=1e-12, abs=0)
    assert wall.nz * wall.az == pytest.approx(scene.L_z, rel=1e-12, abs=0)
    if lattice == "triangular":
        assert wall.nz % 2 == 0
    pos = wall.positions()
    assert np.all(pos[:, 1] == scene.wall_top / 2) and np.max(pos[:, 1] + wall.diameter / 2) == scene.wall_top
    # Every sphere, seams included, sees its nearest neighbours at the lattice
    # spacing and has the same number of them: no seam at the periodic boundaries.
    tree = cKDTree(pos, boxsize=[scene.L_x, 1.0, scene.L_z])
    dist, _ = tree.query(pos, k=7)
    nn = wall.nearest_neighbour_distance
    assert nn >= wall.diameter * (1 - 1e-12)  # wall spheres do not overlap
    np.testing.assert_allclose(dist[:, 1], nn, rtol=1e-9)
    n_nearest = np.sum(np.abs(dist[:, 1:] - nn) < 1e-9 * nn, axis=1)
    assert np.all(n_nearest == n_nearest[0])


def test_wall_holes_hold_the_smallest_particles():
    assert S.wall_lattice(S.preset("h5.7-r2.5")).hole_radius < 0.9 * 4e-3 / 2
    with pytest.raises(ValueError, match="wall.diameter"):
        S.preset("tiny").with_overrides(["wall.diameter=6.2e-3", "wall.lattice=square"])


@pytest.mark.parametrize("which", ["tiny", "demo", "h5.7-r8", "h16.3-r2.5"])
def test_blade_geometry(which):
    scene = S.preset(which)
    built = S.build_particles(scene)
    blade = built.kind == K.BLADE
    top = np.max(built.position[blade, 1] + built.radius[blade])
    assert top == pytest.approx(scene.wall_top + scene.h_b, rel=1e-12, abs=0)
    assert built.meta["blade_z0"] == scene.blade_z0 > 0
    assert np.all(built.position[blade, 2] == built.meta["blade_z0"])
    # spans the width exactly, and leaves no gap under its lowest row
    layout = S.blade_layout(scene)
    assert layout.nx * layout.sx == pytest.approx(scene.L_x, rel=1e-12, abs=0)
    assert np.min(built.position[blade, 1] - built.radius[blade]) <= scene.wall_top
    assert np.unique(built.position[blade, 0]).size == layout.nx


def test_blade_disabled_builds_no_blade(tiny):
    for override in ("blade.enabled=false", "effects.blade=false"):
        scene = tiny.with_overrides([override])
        assert S.build_particles(scene).count("blade") == 0 == S.estimate_counts(scene).blade


def test_box_and_meta(tiny, tiny_built):
    box = S.build_box(tiny)
    assert (box.lx, box.lz) == (tiny.L_x, tiny.L_z)
    highest = np.max(tiny_built.position[:, 1] + tiny_built.radius)
    assert highest < box.ly <= highest + tiny.domain.headroom + tiny.d_max * 1.1
    for key in ("n_large", "n_small", "n_wall", "n_blade", "h", "h_b", "wall_top", "blade_z0", "L_x", "L_z"):
        assert key in tiny_built.meta
    assert tiny_built.meta["wall_top"] == tiny.wall_top == tiny.wall.diameter
    assert tiny_built.meta["ly"] == box.ly


def test_initial_grid_is_mixed_layer_by_layer(demo_built):
    # Each cell holds one large sphere or a 2x2x2 block of small ones; every full
    # layer holds its share of large cells (to rounding).
    scene = S.preset("demo")
    grid = S.bed_grid(scene)
    assert grid.small_block == 2
    assert grid.n_large_cells == scene.n_large
    assert grid.n_small_cells == -(-scene.n_small // 8)
    bed = ~demo_built.is_kinematic
    layer = np.floor((demo_built.position[bed, 1] - grid.y0) / grid.sy).astype(int)
    assert layer.min() == 0 and layer.max() == grid.layers - 1
    large = demo_built.kind[bed] == K.LARGE
    share = grid.n_large_cells / grid.n_cells
    for j in range(grid.layers - 1):  # full layers
        in_layer = layer == j
        n_large_cells = large[in_layer].sum()
        n_small = (~large[in_layer]).sum()
        assert abs(n_large_cells - share * grid.per_layer) <= 1.0
        # all other cells hold full small blocks (only the last small cell may be partial)
        assert 8 * (grid.per_layer - n_large_cells) - 7 <= n_small <= 8 * (grid.per_layer - n_large_cells)


@pytest.mark.parametrize("which", ["tiny", "demo", "h5.7-r2.5"])
def test_initial_grid_is_compact_and_unsegregated(which):
    from bladeseg import analysis as A
    scene = S.preset(which)
    built = S.build_particles(scene)
    grid = S.bed_grid(scene)
    # Small spheres share cells, so the grid is at most about 2.5 bed depths tall
    # (one sphere per cell made it about 9 h for h = 5.7 d_L).
    assert grid.top - scene.wall_top < 2.6 * scene.h
    y = A.segregation_index(built.position, built.radius, built.kind, scene.wall_top)
    assert abs(y.segregation_index) < 0.03


def test_small_spheres_too_big_for_octants_fall_back_to_one_per_cell():
    scene = S.preset("tiny").with_overrides(["bed.d_small=6e-3"])
    grid = S.bed_grid(scene)
    assert grid.small_block == 1 and grid.n_small_cells == scene.n_small
    built = S.build_particles(scene)
    assert built.count("small") == scene.n_small and built.count("large") == scene.n_large
    assert len(pairs_closer_than_contact(built, S.build_box(scene))[0]) == 0


def test_partial_small_block_keeps_counts_exact():
    for overrides in ([], ["bed.large_fraction=0.3"], ["seed=3", "bed.large_fraction=0.7"]):
        scene = S.preset("tiny").with_overrides(overrides)
        built = S.build_particles(scene)
        assert (built.count("large"), built.count("small")) == (scene.n_large, scene.n_small)
        assert len(pairs_closer_than_contact(built, S.build_box(scene))[0]) == 0


def test_build_is_deterministic_from_seed(tiny, tiny_built):
    again = S.build_particles(tiny)
    np.testing.assert_array_equal(again.position, tiny_built.position)
    np.testing.assert_array_equal(again.radius, tiny_built.radius)
    np.testing.assert_array_equal(again.kind, tiny_built.kind)
    other = S.build_particles(tiny.with_overrides(["seed=1"]))
    assert not np.array_equal(other.position, tiny_built.position)
    assert not np.array_equal(other.kind, tiny_built.kind)


def test_settle_cache_key():
    base = S.preset("h5.7-r2.5")
    key = S.settle_cache_key(base)
    assert re.fullmatch(r"[0-9a-f]{64}", key)
    assert S.settle_cache_key(S.preset("h5.7-r2.5")) == key
    # a blade speed changes nothing while the unset headroom stays at its 2 cm (up to 0.24 m/s here;
    # a faster blade's taller box: tests/build/geometry_test.py)
    for same in (["run.passes=99"], ["blade.speed=0.2"], ["run.frames_every=0.1"], ["name=other"],
                 ["numerics.threads=2"], ["run.checkpoint_every_minutes=1"], ["numerics.arch=cuda"],
                 ["preparation.rest_kinetic_energy=1e-3"]):  # not used when start = "time"
        assert S.settle_cache_key(base.with_overrides(same)) == key, same
    for different in (["blade.height_ratio=5"], ["seed=1"], ["bed.d_large=7e-3"], ["contact.contact_time=1e-3"],
                      ["numerics.tc_over_dt=25"], ["numerics.precision=f32"], ["effects.friction=false"],
                      ["preparation.blade_start_time=2.5"], ["domain.length_over_h=9"], ["blade.enabled=false"]):
        assert S.settle_cache_key(base.with_overrides(different)) != key, different
    # without a blade its height cannot matter
    off = base.with_overrides(["blade.enabled=false"])
    assert S.settle_cache_key(off) == S.settle_cache_key(off.with_overrides(["blade.height_ratio=5"]))
