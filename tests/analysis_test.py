"""Measurements of section 3 on synthetic configurations with exact answers."""
import itertools
import json
import math
from fractions import Fraction

import numpy as np
import pytest

from bladeseg import analysis as A
from bladeseg import kinds as K

MM = 1e-3
Y_WALL = 0.013  # arbitrary wall-top height: every height is measured from it


def bed(heights_mm, radii_mm, kinds, x=0.01, z=0.02):
    """Particles on a vertical line; heights above the wall top in mm."""
    n = len(heights_mm)
    position = np.zeros((n, 3))
    position[:, 0] = x
    position[:, 1] = Y_WALL + np.asarray(heights_mm, dtype=float) * MM
    position[:, 2] = z
    return position, np.asarray(radii_mm, dtype=float) * MM, np.asarray(kinds, dtype=np.int32)


def layered_bed(n_small_layers, n_large_layers, small_below=True):
    """Layers 2 mm thick centred at 1, 3, 5, ... mm, each of the same solid
    volume: one large sphere (r = 2 mm, r^3 = 8) or eight small ones
    (r = 1 mm, 8 * 1 = 8)."""
    heights, radii, kinds = [], [], []
    order = ([K.SMALL] * n_small_layers + [K.LARGE] * n_large_layers)
    if not small_below:
        order = order[::-1]
    for layer, k in enumerate(order):
        y = 1 + 2 * layer
        if k == K.LARGE:
            heights.append(y)
            radii.append(2.0)
            kinds.append(K.LARGE)
        else:
            heights += [y] * 8
            radii += [1.0] * 8
            kinds += [K.SMALL] * 8
    return bed(heights, radii, kinds)


# ----------------------------------------------------------------------------- segregation index

def test_mixed_bed_has_zero_index():
    # Both species share one height distribution, so y_L = y_S = y_CM.
    rng = np.random.default_rng(1)
    h = rng.uniform(2, 40, size=50)
    p, r, k = bed(np.concatenate([h, h]), [4.0] * 50 + [2.0] * 50, [K.LARGE] * 50 + [K.SMALL] * 50)
    res = A.segregation_index(p, r, k, Y_WALL)
    assert abs(res.segregation_index) < 1e-12
    assert res.large_fraction == pytest.approx(64 / 72, rel=1e-14)  # 50*4^3 / (50*4^3 + 50*2^3)
    assert res.n_large == 50 and res.n_small == 50


def test_fully_segregated_equal_volumes_is_one():
    # Small layers at 1, 3 mm, large at 5, 7 mm (equal volume per layer):
    # y_S = 2, y_L = 6, c_L = 1/2, y_CM = 4, Y = (6/4 - 1)/(1 - 1/2) = 1.
    # Continuum limit: uniform bed on [0, H], small below H/2: y_L = 3H/4,
    # y_CM = H/2, Y = (3/2 - 1)/(1/2) = 1.
    res = A.segregation_index(*layered_bed(2, 2), Y_WALL)
    assert res.y_small == pytest.approx(2 * MM, rel=1e-13)
    assert res.y_large == pytest.approx(6 * MM, rel=1e-13)
    assert res.y_cm == pytest.approx(4 * MM, rel=1e-13)
    assert res.large_fraction == pytest.approx(0.5, rel=1e-14)
    assert res.segregation_index == pytest.approx(1.0, abs=1e-12)


def test_fully_segregated_unequal_volumes_is_one_and_inverse_is_minus_one():
    # m_s small layers under m_l large ones (layers at 1, 3, 5, ...):
    # y_S = m_s, y_L = 2 m_s + m_l, y_CM = m_s + m_l, c_L = m_l/(m_s + m_l):
    # Y = (m_s/(m_s+m_l)) / (m_s/(m_s+m_l)) = 1. Reversed (large below):
    # y_L = m_l, Y = (m_l/(m_s+m_l) - 1)/(1 - c_L) = -1.
    res = A.segregation_index(*layered_bed(3, 1), Y_WALL)
    assert res.large_fraction == pytest.approx(0.25, rel=1e-14)
    assert res.segregation_index == pytest.approx(1.0, abs=1e-12)
    inverse = A.segregation_index(*layered_bed(3, 1, small_below=False), Y_WALL)
    assert inverse.segregation_index == pytest.approx(-1.0, abs=1e-12)


def test_three_particles_by_hand():
    # Large r = 2 at y = 3 (weight 8); small r = 1 at y = 1 and 2 (weights 1).
    # y_L = 3, y_S = 1.5, c_L = 8/10, y_CM = 0.8*3 + 0.2*1.5 = 2.7,
    # Y = (3/2.7 - 1)/0.2 = (1/9)/(1/5) = 5/9.
    res = A.segregation_index(*bed([3, 1, 2], [2, 1, 1], [K.LARGE, K.SMALL, K.SMALL]), Y_WALL)
    assert res.y_large == pytest.approx(3 * MM, rel=1e-12)
    assert res.y_small == pytest.approx(1.5 * MM, rel=1e-12)
    assert res.large_fraction == pytest.approx(0.8, rel=1e-14)
    assert res.y_cm == pytest.approx(2.7 * MM, rel=1e-12)
    assert res.segregation_index == pytest.approx(5 / 9, rel=1e-12)


def test_polydisperse_four_particles_by_hand():
    # Weights r^3. Large: r^3 = 8 at y = 6, r^3 = 1 at y = 3 -> y_L = 51/9 = 17/3.
    # Small: r^3 = 1 at y = 1, r^3 = 1/8 at y = 2 -> y_S = 1.25/1.125 = 10/9.
    # c_L = 9/10.125 = 8/9; y_CM = (48 + 3 + 1 + 0.25)/10.125 = 418/81;
    # Y = ((17/3)/(418/81) - 1)/(1/9) = 9 * 41/418 = 369/418.
    c_L = Fraction(9) / (Fraction(9) + Fraction(9, 8))
    y_L, y_S = Fraction(17, 3), Fraction(10, 9)
    y_cm = c_L * y_L + (1 - c_L) * y_S
    assert c_L == Fraction(8, 9) and y_cm == Fraction(418, 81)
    assert (y_L / y_cm - 1) / (1 - c_L) == Fraction(369, 418)
    res = A.segregation_index(*bed([6, 3, 1, 2], [2, 1, 1, 0.5], [K.LARGE, K.LARGE, K.SMALL, K.SMALL]), Y_WALL)
    assert res.y_large == pytest.approx(17 / 3 * MM, rel=1e-12)
    assert res.y_small == pytest.approx(10 / 9 * MM, rel=1e-12)
    assert res.large_fraction == pytest.approx(8 / 9, rel=1e-14)
    assert res.y_cm == pytest.approx(418 / 81 * MM, rel=1e-12)
    assert res.segregation_index == pytest.approx(369 / 418, rel=1e-12)


def test_mask_excludes_region_and_kinematic_kinds_ignored():
    p, r, k = bed([3, 1, 2], [2, 1, 1], [K.LARGE, K.SMALL, K.SMALL])
    # A large particle far up, inside an excluded region, plus wall and blade
    # spheres that never count.
    extra_p = np.array([[0.01, Y_WALL + 0.05, 0.30], [0.01, Y_WALL - 0.001, 0.02], [0.01, Y_WALL + 0.01, 0.02]])
    p2 = np.vstack([p, extra_p])
    r2 = np.concatenate([r, [4 * MM, 1.1 * MM, 1.1 * MM]])
    k2 = np.concatenate([k, [K.LARGE, K.WALL, K.BLADE]]).astype(np.int32)
    region = A.fixed_blade_region(0.30, 0.45, behind=0.02, ahead=0.04)
    masked = A.segregation_index(p2, r2, k2, Y_WALL, mask=region.outside(p2))
    assert masked.segregation_index == pytest.approx(5 / 9, rel=1e-12)
    assert masked.n_large == 1
    unmasked = A.segregation_index(p2, r2, k2, Y_WALL)
    assert unmasked.n_large == 2 and unmasked.segregation_index != pytest.approx(5 / 9, rel=1e-3)


def test_missing_species_raise():
    p, r, k = bed([3, 4], [2, 2], [K.LARGE, K.LARGE])
    with pytest.raises(ValueError, match="no small"):
        A.segregation_index(p, r, k, Y_WALL)
    p, r, k = bed([3, 1], [2, 1], [K.LARGE, K.SMALL])
    with pytest.raises(ValueError, match="no large"):
        A.segregation_index(p, r, k, Y_WALL, mask=np.array([False, True]))
    with pytest.raises(ValueError, match="no large and no small"):
        A.segregation_index(p, r, np.array([K.WALL, K.BLADE]), Y_WALL)


def test_segregation_result_to_dict_is_json():
    res = A.segregation_index(*bed([3, 1, 2], [2, 1, 1], [K.LARGE, K.SMALL, K.SMALL]), Y_WALL)
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    assert d["segregation_index"] == pytest.approx(5 / 9) and d["y_cm"] == pytest.approx(2.7e-3)


# ----------------------------------------------------------------------------- surface and blade region

L_Z = 0.45
BIN = 4 * MM


def gaussian_surface(blade_z, centre_ahead, amplitude=10 * MM, width=20 * MM, level=40 * MM, noise=0.5 * MM, seed=0):
    z = (np.arange(round(L_Z / BIN)) + 0.5) * (L_Z / round(L_Z / BIN))
    d = A.relative_to_blade(z, blade_z + centre_ahead, L_Z)
    rng = np.random.default_rng(seed)
    return z, level + amplitude * np.exp(-0.5 * (d / width) ** 2) + noise * rng.standard_normal(z.size)


def test_detects_gaussian_bump():
    blade_z, ahead, width = 0.20, 15 * MM, 20 * MM
    z, h = gaussian_surface(blade_z, ahead)
    region = A.detect_blade_region(z, h, blade_z, L_Z)
    assert region.method == "surface"
    assert region.z_min < region.z_max
    centre = blade_z + ahead
    # The core rises above the 3 mm threshold for |d| < w sqrt(2 ln(10/3)) = 1.55 w;
    # grown to the level crossing it stays within the tails (< 3.5 w).
    core = width * math.sqrt(2 * math.log(10 / 3))
    assert region.contains(np.array([centre - core, centre + core, blade_z])).all()
    assert centre - 3.5 * width < region.z_min < centre - core
    assert centre + core < region.z_max < centre + 3.5 * width
    assert not region.contains(np.array([0.05, 0.40])).any()
    assert region.undisturbed_level == pytest.approx(40 * MM, abs=1 * MM)


def test_detects_bump_wrapping_across_the_periodic_boundary():
    blade_z = L_Z - 10 * MM  # bump centred 5 mm past z = 0
    z, h = gaussian_surface(blade_z, 15 * MM, seed=3)
    region = A.detect_blade_region(z, h, blade_z, L_Z)
    assert region.method == "surface"
    assert region.z_min > region.z_max  # wraps
    assert region.contains(np.array([0.0, 5 * MM, 30 * MM, blade_z, L_Z - 20 * MM, L_Z + 5 * MM, -5 * MM])).all()
    assert not region.contains(np.array([L_Z / 2, 0.1, 0.35])).any()
    assert 0.05 * L_Z < region.length < 0.35 * L_Z
    p = np.array([[0, 0.05, 0.002], [0, 0.05, 0.2]])
    assert region.outside(p).tolist() == [False, True]


def test_region_extends_back_to_the_blade():
    blade_z = 0.1
    z, h = gaussian_surface(blade_z, 60 * MM, width=10 * MM, seed=5)
    region = A.detect_blade_region(z, h, blade_z, L_Z)
    assert region.method == "surface"
    assert region.z_min == pytest.approx(blade_z, abs=1e-12)
    assert region.contains(blade_z + 60 * MM)


def test_flat_surface_falls_back_to_fixed_window():
    z, h = gaussian_surface(0.2, 0.0, amplitude=0.0, seed=7)
    region = A.detect_blade_region(z, h, 0.2, L_Z, fallback_behind=0.02, fallback_ahead=0.05)
    assert region.method == "fixed" and "no bump" in region.note
    assert region.z_min == pytest.approx(0.18) and region.z_max == pytest.approx(0.25)
    d = region.to_dict()
    assert d["method"] == "fixed" and d["length"] == pytest.approx(0.07)
    # A bump far from the blade is not the blade's.
    z, h = gaussian_surface(0.4, 0.0, seed=7)
    assert A.detect_blade_region(z, h, 0.1, L_Z).method == "fixed"


def test_fixed_region_wraps():
    region = A.fixed_blade_region(0.01, L_Z, behind=0.03, ahead=0.02)
    assert region.z_min == pytest.approx(L_Z - 0.02) and region.z_max == pytest.approx(0.03)
    assert region.contains(np.array([L_Z - 0.01, 0.0, 0.029])).all()
    assert not region.contains(np.array([0.031, L_Z - 0.021])).any()
    assert region.length == pytest.approx(0.05)
    with pytest.raises(ValueError):
        A.fixed_blade_region(0.0, L_Z, behind=0.3, ahead=0.2)


def cubic_lattice(r, nx, nz, n_layers, a=None, y0=Y_WALL, kind=K.SMALL):
    a = 2 * r if a is None else a
    ix, iz, iy = np.meshgrid(np.arange(nx), np.arange(nz), np.arange(n_layers), indexing="ij")
    p = np.stack([(ix.ravel() + 0.5) * a, y0 + r + iy.ravel() * 2 * r, (iz.ravel() + 0.5) * a], axis=1)
    return p, np.full(len(p), r), np.full(len(p), kind, dtype=np.int32)


def test_surface_profile_of_a_lattice_with_a_step_and_a_stray_particle():
    r = 2 * MM
    L_x, L_z = 24 * MM, 48 * MM
    p, rad, k = cubic_lattice(r, 6, 12, 3)  # top 12 mm above the wall
    step = (p[:, 2] > 16 * MM) & (p[:, 2] < 24 * MM) & (p[:, 1] > Y_WALL + 9 * MM)
    extra = p[step] + np.array([0, 4 * MM, 0])  # one more layer in z bins 4, 5 -> 16 mm
    stray = np.array([[2 * MM, Y_WALL + 30 * MM, 38 * MM]])  # lone particle above one column of bin 9
    wrapped = np.array([[6 * MM, Y_WALL + 10 * MM, L_z + 2 * MM]])  # z beyond L_z: bin 0, below the top
    p = np.vstack([p, extra, stray, wrapped])
    rad = np.concatenate([rad, np.full(len(extra) + 2, r)])
    k = np.concatenate([k, np.full(len(extra) + 2, K.LARGE)]).astype(np.int32)
    for lx in (None, L_x):
        z, h = A.surface_profile(p, rad, k, L_z, 4 * MM, Y_WALL, L_x=lx)
        np.testing.assert_allclose(z, (np.arange(12) + 0.5) * 4 * MM)
        expected = np.full(12, 12 * MM)
        expected[[4, 5]] = 16 * MM
        np.testing.assert_allclose(h, expected, rtol=1e-12)


def test_bump_profile_relative_to_blade_and_level():
    z = (np.arange(10) + 0.5) * 0.01
    h = np.full(10, 0.04)
    h[0] = 0.05
    zr, bump, level = A.bump_profile(z, h, blade_z=0.095, L_z=0.1)
    assert level == pytest.approx(0.04)
    np.testing.assert_allclose(zr, np.arange(-5, 5) * 0.01, atol=1e-12)  # z - 0.095, wrapped
    assert bump[np.argmin(np.abs(zr - 0.01))] == pytest.approx(0.01)  # z = 0.005 is 10 mm ahead
    assert np.count_nonzero(bump) == 1


# ----------------------------------------------------------------------------- vertical profiles

def test_concentration_profile_of_layered_bed_is_a_step():
    # Small spheres (r = 2) fill slabs [0,4) and [4,8); a large one (r = 4)
    # centred at 12 fills [8,12) and [12,16) half each.
    p, r, k = bed([2, 6, 12], [2, 2, 4], [K.SMALL, K.SMALL, K.LARGE])
    y, c, v = A.concentration_profile(p, r, k, Y_WALL, bin_height=4 * MM)
    np.testing.assert_allclose(y, [2 * MM, 6 * MM, 10 * MM, 14 * MM], rtol=1e-12)
    np.testing.assert_array_equal(c, [0.0, 0.0, 1.0, 1.0])
    vs, vl = 4 / 3 * math.pi * (2 * MM) ** 3, 4 / 3 * math.pi * (4 * MM) ** 3
    np.testing.assert_allclose(v, [vs, vs, vl / 2, vl / 2], rtol=1e-12)


def test_concentration_profile_splits_spheres_by_caps():
    # Large r = 4 centred at 9 mm spans [5, 13]. Cap volumes pi u^2 (3r - u)/3
    # (mm^3): [4,8): u = 3 -> 27 pi; [8,12): (245 - 81) pi/3 = 164 pi/3;
    # [12,16): (256 - 245) pi/3 = 11 pi/3; small r = 2 at 2 mm fills [0,4).
    p, r, k = bed([9, 2], [4, 2], [K.LARGE, K.SMALL])
    y, c, v = A.concentration_profile(p, r, k, Y_WALL, bin_height=4 * MM)
    mm3 = MM ** 3
    np.testing.assert_allclose(v, np.array([32 / 3, 27, 164 / 3, 11 / 3]) * math.pi * mm3, rtol=1e-12)
    np.testing.assert_allclose(c, [0, 1, 1, 1])
    # A small sphere inside [4,8) makes that slab 27 / (27 + 32/3) large.
    p, r, k = bed([9, 2, 6], [4, 2, 2], [K.LARGE, K.SMALL, K.SMALL])
    _, c, _ = A.concentration_profile(p, r, k, Y_WALL, bin_height=4 * MM)
    assert c[1] == pytest.approx(27 / (27 + 32 / 3), rel=1e-12)
    # The mask drops the large sphere.
    _, c, v = A.concentration_profile(p, r, k, Y_WALL, bin_height=4 * MM, mask=np.array([False, True, True]))
    np.testing.assert_array_equal(c, [0, 0])


def test_concentration_profile_conserves_volume_dipping_below_wall():
    p, r, k = bed([1.6, 5], [2, 2], [K.SMALL, K.LARGE])  # first sphere 0.4 mm below the wall top
    _, c, v = A.concentration_profile(p, r, k, Y_WALL, bin_height=4 * MM)
    assert v.sum() == pytest.approx(2 * 4 / 3 * math.pi * (2 * MM) ** 3, rel=1e-12)
    assert np.isfinite(c).all()


@pytest.mark.parametrize("bin_height", [4 * MM, 2 * MM])
def test_simple_cubic_lattice_fraction_depth_and_packing(bin_height):
    # 3 x 4 columns, 5 layers of r = 2 mm spheres: top 20 mm above the wall.
    # With slabs aligned to half-layers each slab holds pi/6 of its volume.
    r, nx, nz, layers = 2 * MM, 3, 4, 5
    p, rad, k = cubic_lattice(r, nx, nz, layers)
    L_x, L_z = nx * 2 * r, nz * 2 * r
    y, f = A.solid_fraction_profile(p, rad, k, Y_WALL, L_x, L_z, bin_height=bin_height)
    np.testing.assert_allclose(f, math.pi / 6, rtol=1e-12)
    total = f.sum() * L_x * L_z * bin_height
    assert total == pytest.approx(len(p) * 4 / 3 * math.pi * r ** 3, rel=1e-12)
    assert A.settled_depth(y, f) == pytest.approx(20 * MM, abs=1e-12)
    assert A.packing_fraction(p, rad, k, Y_WALL, L_x, L_z, bin_height=bin_height) == pytest.approx(math.pi / 6)


def test_lattice_profile_fine_bins_and_exclusion():
    r, nx, nz, layers = 2 * MM, 3, 4, 5
    p, rad, k = cubic_lattice(r, nx, nz, layers)
    L_x, L_z = nx * 2 * r, nz * 2 * r
    y, f = A.solid_fraction_profile(p, rad, k, Y_WALL, L_x, L_z, bin_height=1 * MM)
    assert f.sum() * L_x * L_z * MM == pytest.approx(len(p) * 4 / 3 * math.pi * r ** 3, rel=1e-12)
    # Half the bulk is reached 0.21 r below the lattice top (within half a slab).
    assert abs(A.settled_depth(y, f) - 20 * MM) < 0.5 * MM
    # A heap of extra particles inside an excluded region [0, 4 mm] changes nothing.
    heap = np.column_stack([np.full(20, 3 * MM), Y_WALL + np.linspace(22, 60, 20) * MM, np.full(20, 2 * MM)])
    p2 = np.vstack([p, heap])
    rad2 = np.concatenate([rad, np.full(20, r)])
    k2 = np.concatenate([k, np.full(20, K.LARGE)]).astype(np.int32)
    region = A.BladeRegion(0.0, 4 * MM, L_z, "fixed")
    bed_ = A.measure_settled_bed(p2, rad2, k2, Y_WALL, L_x, L_z, bin_height=4 * MM, exclude=region)
    assert bed_.packing_fraction == pytest.approx(math.pi / 6, rel=1e-12)
    assert bed_.depth == pytest.approx(20 * MM, abs=1e-12)
    # Without the exclusion the heap is counted, but one thin column stays
    # below half the bulk fraction and barely moves the depth.
    assert 20.1 * MM < A.measure_settled_bed(p2, rad2, k2, Y_WALL, L_x, L_z, bin_height=4 * MM).depth < 21 * MM


def test_streamwise_layer_thickness():
    # z columns 8 mm wide, width 8 mm: small layers (2 x 2 spheres, r = 2)
    # at 2 and 6 mm everywhere; on top either one large sphere (r = 4, at
    # 12 mm: slabs [8,16) large, thickness 8 mm) or two more small layers.
    r_s, r_l, L_x, L_z = 2 * MM, 4 * MM, 8 * MM, 64 * MM
    parts = []
    for j in range(8):
        z0 = j * 8 * MM
        for ix, iz, y in itertools.product((2, 6), (2, 6), (2, 6)):
            parts.append((ix * MM, Y_WALL + y * MM, z0 + iz * MM, r_s, K.SMALL))
        if j in (2, 3, 4):
            parts.append((4 * MM, Y_WALL + 12 * MM, z0 + 4 * MM, r_l, K.LARGE))
        else:
            for ix, iz, y in itertools.product((2, 6), (2, 6), (10, 14)):
                parts.append((ix * MM, Y_WALL + y * MM, z0 + iz * MM, r_s, K.SMALL))
    a = np.array(parts)
    p, rad, k = a[:, :3], a[:, 3], a[:, 4].astype(np.int32)
    z, t = A.streamwise_layer_thickness(p, rad, k, Y_WALL, L_z, z_bin=8 * MM, bin_height=4 * MM)
    np.testing.assert_allclose(z, (np.arange(8) + 0.5) * 8 * MM)
    np.testing.assert_allclose(t, [0, 0, 8 * MM, 8 * MM, 8 * MM, 0, 0, 0], atol=1e-15)
    # Relative to a blade at z = 32 mm the layer spans [-16, 8) mm.
    zr, tr = A.streamwise_layer_thickness(p, rad, k, Y_WALL, L_z, z_bin=8 * MM, bin_height=4 * MM, blade_z=32 * MM)
    np.testing.assert_allclose(zr, (np.arange(8) + 0.5) * 8 * MM - 32 * MM, atol=1e-15)
    assert set(np.round(zr[tr > 0] / MM, 6)) == {-12.0, -4.0, 4.0}


# ----------------------------------------------------------------------------- fit

def noisy_exponential(N, y0, y_max, tau, noise, seed):
    rng = np.random.default_rng(seed)
    return A.exponential_model(N, y0, y_max, tau) + noise * rng.standard_normal(len(N))


def test_fit_recovers_tau_and_ymax_within_errors():
    N = np.arange(41)
    for seed in range(3):
        Y = noisy_exponential(N, 0.1, 0.7, 6.0, 0.01, seed)
        fit = A.fit_exponential(N, Y)
        assert fit.y0 == Y[0]
        assert abs(fit.tau - 6.0) < 3 * fit.tau_err, fit.verdict
        assert abs(fit.y_max - 0.7) < 3 * fit.y_max_err, fit.verdict
        assert fit.tau_err < 0.1 * fit.tau
        assert fit.exponential_ok, fit.verdict
        assert fit.verdict.startswith("exponential model describes")
        assert fit.r_squared > 0.99 and fit.rmse < 0.02
        assert fit.reduced_chi2 is None


def test_fit_with_sigma_reports_reduced_chi2():
    N = np.arange(41)
    Y = noisy_exponential(N, 0.1, 0.7, 6.0, 0.01, 11)
    fit = A.fit_exponential(N, Y, sigma=0.01)
    assert 0.5 < fit.reduced_chi2 < 1.6
    assert fit.exponential_ok, fit.verdict
    # Far too small a sigma is caught.
    bad = A.fit_exponential(N, Y, sigma=0.001)
    assert not bad.exponential_ok and "sigma" in bad.verdict


def test_fit_exact_data_and_collapse():
    N = np.arange(0, 30)
    Y = A.exponential_model(N, 0.05, 0.8, 4.0)
    fit = A.fit_exponential(N, Y)
    assert fit.tau == pytest.approx(4.0, rel=1e-6) and fit.y_max == pytest.approx(0.8, rel=1e-6)
    x, s = A.collapse(N, Y, fit)
    np.testing.assert_allclose(s, 1 - np.exp(-x), atol=1e-6)
    np.testing.assert_allclose(x, N / 4.0, rtol=1e-6)
    np.testing.assert_allclose(fit.predict(N), Y, atol=1e-9)


def test_fit_flags_linear_ramp():
    N = np.arange(31)
    rng = np.random.default_rng(2)
    Y = 0.1 + 0.01 * N + 0.003 * rng.standard_normal(N.size)
    fit = A.fit_exponential(N, Y)
    assert not fit.exponential_ok
    assert "NOT" in fit.verdict
    assert any("too short" in r or "linear" in r or "not resolved" in r for r in fit.reasons)


def test_fit_flags_two_timescale_series():
    N = np.arange(81)
    rng = np.random.default_rng(4)
    Y = 0.1 + 0.3 * -np.expm1(-N / 1.5) + 0.4 * -np.expm1(-N / 40) + 0.005 * rng.standard_normal(N.size)
    fit = A.fit_exponential(N, Y)
    assert not fit.exponential_ok
    assert fit.aicc["two_timescale"] < fit.aicc["exponential"] - 4
    # Both tests see it: residual signs come in long runs, and AICc prefers two timescales.
    assert any("systematic" in r for r in fit.reasons) and fit.runs_p < 1e-6
    assert any("two-timescale" in r for r in fit.reasons)


def test_fit_flags_too_short_series():
    N = np.arange(7)
    Y = noisy_exponential(N, 0.1, 0.7, 20.0, 0.005, 8)
    fit = A.fit_exponential(N, Y)
    assert not fit.exponential_ok
    assert any("too short" in r for r in fit.reasons)
    few = A.fit_exponential([0, 1, 2], [0.1, 0.3, 0.4])
    assert not few.exponential_ok
    with pytest.raises(ValueError, match="N = 0"):
        A.fit_exponential([1, 2, 3], [0.1, 0.2, 0.3])
    assert A.fit_exponential([1, 2, 3, 4, 5], [0.3, 0.45, 0.52, 0.56, 0.58], y0=0.1).y0 == 0.1


def test_fit_to_dict_is_strict_json():
    fit = A.fit_exponential(np.arange(31), 0.1 + 0.01 * np.arange(31))
    d = json.loads(json.dumps(fit.to_dict(), allow_nan=False))
    assert set(d) >= {"y0", "y_max", "tau", "y_max_err", "tau_err", "r_squared", "rmse", "reduced_chi2",
                      "exponential_ok", "verdict"}
    assert d["exponential_ok"] is False


def test_runs_test_matches_enumeration():
    signs = [1, 1, -1, 1, -1, -1, 1]
    runs, n1, n2, p = A.runs_test(signs)
    assert (runs, n1, n2) == (5, 4, 3)
    count = 0
    arrangements = set(itertools.permutations(signs))
    for a in arrangements:
        r = 1 + sum(x != y for x, y in zip(a[1:], a[:-1]))
        count += r <= runs
    assert p == pytest.approx(count / len(arrangements), rel=1e-12)
    assert A.runs_test([1, 1, 1])[3] == 1.0


def test_inertial_scaling_by_hand():
    # sqrt(9.8 * 0.1^5) = 9.899495e-3; / (0.1 * 0.01 * 6e-3) = 1649.916
    assert A.inertial_scaling(0.1, 0.01, 0.1) == pytest.approx(math.sqrt(9.8e-5) / 6e-6, rel=1e-14)
    assert A.inertial_scaling(0.1, 0.01, 0.1) == pytest.approx(1649.916, rel=1e-6)


# ----------------------------------------------------------------------------- velocity field, speed, trajectories

def test_velocity_field_returns_uniform_velocity_exactly():
    L_z, y_max = 0.2, 0.04
    field = A.BladeFrameVelocityField(L_z, y_max, cell=4 * MM, window=0.1, y_wall_top=Y_WALL)
    rng = np.random.default_rng(0)
    v0 = np.array([0.5, -0.25, 0.125])  # dyadic: sums and means are exact
    n_inside = 0
    for step in range(25):
        t = 0.02 * step
        p = np.column_stack([rng.uniform(0, 0.05, 300), Y_WALL + rng.uniform(-0.005, 0.05, 300),
                             rng.uniform(-0.1, 0.3, 300)])
        k = np.where(np.arange(300) < 280, K.SMALL, K.WALL).astype(np.int32)
        h = p[:, 1] - Y_WALL
        n_inside += int(np.count_nonzero((k != K.WALL) & (h >= 0) & (h < y_max)))
        field.add(p, np.tile(v0, (300, 1)), k, blade_z=(0.1 * t) % L_z, t=t)
    z_edges, y_edges, v, counts, windows = field.result()
    assert v.shape == (50, 10, 3) and counts.shape == (50, 10)
    np.testing.assert_allclose(z_edges, np.linspace(-0.1, 0.1, 51), atol=1e-15)
    np.testing.assert_allclose(y_edges, np.linspace(0, 0.04, 11), atol=1e-15)
    seen = counts > 0
    assert seen.all()
    assert np.array_equal(v[seen], np.tile(v0, (seen.sum(), 1)))
    assert counts.sum() == n_inside
    assert windows.max() == 5  # 25 samples 0.02 s apart in 0.1 s windows


def test_velocity_field_bins_in_blade_frame_and_averages_windows_equally():
    L_z = 0.2
    field = A.BladeFrameVelocityField(L_z, 0.02, cell=4 * MM, window=0.1)
    k = np.array([K.LARGE], dtype=np.int32)
    # One particle kept 6 mm ahead of the moving blade, 2 mm up; it crosses z = L_z.
    samples = [(0.00, 1.0), (0.11, 0.0), (0.15, 0.0)]  # (t, v_z): window 0 once, window 1 twice
    for t, vz in samples:
        blade_z = (0.19 + 0.1 * t) % L_z
        p = np.array([[0.0, 2 * MM, (blade_z + 6 * MM) % L_z]])
        field.add(p, np.array([[0.0, 0.0, vz]]), k, blade_z, t)
    z_edges, y_edges, v, counts, windows = field.result()
    iz = int(np.searchsorted(z_edges, 6 * MM, side="right") - 1)
    assert counts[iz, 0] == 3 and windows[iz, 0] == 2
    assert v[iz, 0, 2] == 0.5  # (1 + 0)/2 windows, not 1/3 samples
    assert np.isnan(v[counts == 0]).all()
    with pytest.raises(ValueError, match="backwards"):
        field.add(p, np.zeros((1, 3)), k, 0.0, 0.0)


def test_mean_speed_window_wraps():
    L_z, h, v_b = 0.4, 0.04, 0.1
    blade_z = 0.39
    # Window 3.1 h = 0.124 m: |z - blade| <= 0.062.
    p = np.array([[0, 0.01, 0.38], [0, 0.03, 0.02], [0, 0.01, 0.2], [0, 0.0, 0.39]])
    v = np.array([[0.03, 0, 0.04], [0, 0.02, 0], [1, 1, 1], [9, 9, 9]])
    k = np.array([K.SMALL, K.LARGE, K.SMALL, K.BLADE], dtype=np.int32)
    assert A.mean_speed(p, v, k, blade_z, L_z, h, v_b) == pytest.approx((0.05 + 0.02) / 2 / v_b, rel=1e-12)
    acc = A.MeanSpeedAccumulator(L_z, h, v_b)
    acc.add(p, v, k, blade_z)
    acc.add(p, 2 * v, k, blade_z)
    assert acc.n_samples == 2 and acc.value() == pytest.approx(1.5 * 0.035 / v_b, rel=1e-12)


def test_tracer_selection_and_unwrapped_trajectories():
    L_z, h, h_b = 0.3, 0.05, 0.01
    p = np.array([[0, Y_WALL + 0.044, 0.295],   # y0/h = 0.88, 5 mm behind z = 0 -> 15 mm ahead of blade at 0.28
                  [0, Y_WALL + 0.044, 0.010],   # 30 mm ahead
                  [0, Y_WALL + 0.044, 0.270],   # behind the blade
                  [0, Y_WALL + 0.030, 0.295]])  # wrong band
    k = np.array([K.LARGE, K.LARGE, K.LARGE, K.LARGE], dtype=np.int32)
    idx = A.select_tracers(p, k, Y_WALL, h, band=(0.877, 0.885), z_window=(0.0, 0.04), blade_z=0.28, L_z=L_z,
                           species="large")
    assert idx.tolist() == [0, 1]
    assert A.select_tracers(p, k, Y_WALL, h, (0.877, 0.885), (0.0, 0.04), 0.28, L_z, "small").size == 0
    with pytest.raises(ValueError):
        A.select_tracers(p, k, Y_WALL, h, (0, 1), (0, 1), 0.28, L_z, "wall")
    # Particle 0 crosses z = L_z going +z, then comes back.
    z0 = [0.298, 0.299, 0.0005, 0.0015, 0.299]
    y0 = [0.05, 0.051, 0.052, 0.051, 0.05]
    traj = np.zeros((5, 4, 3))
    traj[:, :, 2] = 0.1
    traj[:, :, 1] = 0.03
    traj[:, 0, 2], traj[:, 0, 1] = z0, y0
    dz, dy = A.trajectory_displacements(traj, [0, 2], L_z, h_b)
    np.testing.assert_allclose(dz[:, 0], np.array([0, 1, 2.5, 3.5, 1]) * MM / h_b, atol=1e-9)
    np.testing.assert_allclose(dy[:, 0], np.array([0, 1, 2, 1, 0]) * MM / h_b, atol=1e-9)
    np.testing.assert_array_equal(dz[:, 1], 0.0)
