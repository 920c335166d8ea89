"""Scene description, validation, TOML, presets and the initial-state builder."""
import math
import re
import subprocess
import sys
import warnings

import numpy as np
import pytest
from scipy.spatial import cKDTree

from bladeseg import kinds as K
from bladeseg import config as S
from bladeseg.config import Scene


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


# ---------------------------------------------------------------- cache key, derived

def test_settle_cache_key():
    base = S.preset("h5.7-r2.5")
    key = S.settle_cache_key(base)
    assert re.fullmatch(r"[0-9a-f]{64}", key)
    assert S.settle_cache_key(S.preset("h5.7-r2.5")) == key
    for same in (["run.passes=99"], ["blade.speed=0.3"], ["run.frames_every=0.1"], ["name=other"],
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
    from bladeseg import runtime
    assert set(S.ARCHES) == set(runtime.ARCHES) and set(S.PRECISIONS) == set(runtime.PRECISIONS)


def test_module_does_not_import_taichi():
    code = "import sys, bladeseg.scene; assert 'taichi' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=str(__import__("pathlib").Path(__file__).parents[1]))
