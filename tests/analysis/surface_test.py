"""Free surface and blade region on synthetic surfaces with exact answers."""
import math

import numpy as np
import pytest

from bladeseg import analysis as A
from bladeseg import kinds as K

MM = 1e-3
Y_WALL = 0.013  # arbitrary wall-top height: every height is measured from it (as in conftest's lattice)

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


def test_surface_profile_of_a_lattice_with_a_step_and_a_stray_particle(cubic_lattice):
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


def test_fixed_window_is_the_standard_fractions_of_L_z():
    # 1/20 of L_z behind the blade, 1/10 ahead: the window runs and frames exclude
    region = A.fixed_window(0.01, L_Z, note="why")
    assert region.method == "fixed" and region.note == "why"
    assert region.z_min == pytest.approx(L_Z - (L_Z / 20 - 0.01), abs=1e-15)
    assert region.z_max == pytest.approx(0.01 + L_Z / 10, abs=1e-15)
    assert region.length == pytest.approx(0.15 * L_Z, rel=1e-12)
    z, h = gaussian_surface(0.2, 0.0, amplitude=0.0, seed=7)
    fallback = A.detect_blade_region(z, h, 0.2, L_Z)  # flat surface: the same window
    standard = A.fixed_window(0.2, L_Z)
    assert (fallback.z_min, fallback.z_max) == (standard.z_min, standard.z_max)


# ---------------------------------------------------------------- blade frame, bump, wavelength

def test_blade_frame_profile_is_the_lab_profile_shifted_by_the_blade():
    """A profile on a 20-bin grid, the blade on a bin centre: reading it at the
    blade-frame grid returns the same values rolled by the blade's bin, exactly."""
    L_z, n = 0.2, 20
    z = (np.arange(n) + 0.5) * L_z / n
    height = np.arange(n, dtype=float)
    z_rel = A.blade_frame_grid(L_z, L_z / n)
    blade_z = z[7] - 0.5 * L_z / n  # a bin edge: the blade-frame centres fall on lab centres
    got = A.blade_frame_profile(z, height, blade_z, L_z, z_rel)
    np.testing.assert_allclose(got, np.roll(height, -(7 - n // 2)), atol=1e-12)


def test_bump_peak_finds_the_highest_point_near_the_blade():
    L_z = 0.2
    z_rel = A.blade_frame_grid(L_z, 0.01)
    height = 0.04 + 0.006 * np.exp(-((z_rel - 0.025) / 0.01) ** 2)
    height[z_rel < -0.09] = 0.08  # far behind the blade: not the bump
    bump, where = A.bump_peak(z_rel, height, 0.04, L_z)
    assert where == pytest.approx(0.025) and bump == pytest.approx(0.006, rel=1e-12)


def test_dominant_wavelength_of_a_sinusoidal_layer():
    """thickness = t0 + a sin(2 pi k z / L_z + phase): the FFT gives L_z/k and a
    exactly (to rounding) for any phase, a wavelength that does not divide the
    grid too; a flat layer has no peak."""
    L_z, n = 0.228, 57
    z = (np.arange(n) + 0.5) * L_z / n
    for k, phase in ((1, 0.0), (3, 1.1), (7, -2.0)):
        lam, amp = A.dominant_wavelength(0.012 + 0.004 * np.sin(2 * np.pi * k * z / L_z + phase), L_z)
        assert lam == pytest.approx(L_z / k, rel=1e-12) and amp == pytest.approx(0.004, rel=1e-9)
    lam, amp = A.dominant_wavelength(np.full(n, 0.008), L_z)
    assert math.isnan(lam) and amp == 0.0


def test_outside_length_of_a_span_against_the_blade_window():
    L_z = 0.2
    window = A.blade_window(0.195, L_z, 0.01, 0.02)  # [0.185, 0.015], wraps
    assert window.method == "window" and window.length == pytest.approx(0.03)
    inside = A.fixed_blade_region(0.195, L_z, 0.005, 0.01)
    assert A.outside_length(inside, window) == pytest.approx(0.0, abs=1e-15)
    longer = A.fixed_blade_region(0.195, L_z, 0.02, 0.05)  # 0.01 behind and 0.03 ahead uncovered
    assert A.outside_length(longer, window) == pytest.approx(0.04, abs=1e-12)


def test_dominant_wavelength_on_the_full_grid_is_the_fft():
    """Without a mask the per-mode least-squares amplitudes are the FFT's
    (orthogonal modes on a uniform periodic grid): 2 |c_k| / n, and |c_k| / n
    at the Nyquist mode, for an odd and an even grid."""
    L_z = 0.228
    rng = np.random.default_rng(3)
    for n in (57, 56):
        v = rng.normal(0.01, 0.002, n)
        c = np.abs(np.fft.rfft(v - v.mean()))[1:]
        amp = 2.0 * c / n
        if n % 2 == 0:
            amp[-1] = c[-1] / n
        k = int(np.argmax(amp)) + 1
        lam, got = A.dominant_wavelength(v, L_z)
        assert lam == pytest.approx(L_z / k, rel=1e-12) and got == pytest.approx(amp[k - 1], rel=1e-9)


def test_dominant_wavelength_leaves_out_the_blade_window():
    """A layer undulating at L_z/3 (amplitude 1 mm) plus the blade's footprint,
    a 12 mm step over 8 of 57 columns: on the full grid the footprint's
    k = 1 mode dominates; with those columns left out the fit recovers L_z/3
    and 1 mm exactly (the kept samples are exactly that sinusoid)."""
    L_z, n = 0.228, 57
    z = (np.arange(n) + 0.5) * L_z / n
    layer = 0.008 + 0.001 * np.sin(2 * np.pi * 3 * z / L_z + 0.4)
    window = (z > 0.10) & (z < 0.10 + 8 * L_z / n)
    assert window.sum() == 8
    profile = np.where(window, layer + 0.012, layer)
    lam, _ = A.dominant_wavelength(profile, L_z)
    assert lam == pytest.approx(L_z)
    lam, amp = A.dominant_wavelength(profile, L_z, ~window)
    assert lam == pytest.approx(L_z / 3, rel=1e-12) and amp == pytest.approx(0.001, rel=1e-9)
    lam, amp = A.dominant_wavelength(np.where(window, 0.02, 0.008), L_z, ~window)
    assert math.isnan(lam) and amp == 0.0  # flat outside the window: no peak
    with pytest.raises(ValueError, match="keep"):
        A.dominant_wavelength(profile, L_z, np.ones(n - 1, dtype=bool))


def test_blade_bump_ignores_a_higher_bin_far_from_the_blade():
    """The bump is the highest bin from L_z/8 behind to L_z/4 ahead of the
    blade (here a 6 mm Gaussian 12 mm ahead, across z = 0); a 20 mm spike
    L_z/2 away is not it; no blade, no bump."""
    L_z, n = 0.2, 50
    z = (np.arange(n) + 0.5) * L_z / n
    blade_z = 0.194
    ahead = 0.012  # the peak sits on bin centre 0.006 (0.194 + 0.012 - 0.2)
    height = 0.04 + 0.006 * np.exp(-(A.relative_to_blade(z, blade_z + ahead, L_z) / 0.01) ** 2)
    height[np.argmin(np.abs(A.relative_to_blade(z, blade_z + 0.5 * L_z, L_z)))] = 0.06
    bump, where = A.blade_bump(z, height, blade_z, L_z)
    assert bump == pytest.approx(0.006, rel=1e-12) and where == pytest.approx(ahead, abs=1e-12)
    assert A.undisturbed_level(height) == pytest.approx(0.04, abs=1e-9)
    assert all(math.isnan(x) for x in A.blade_bump(z, height, math.nan, L_z))
