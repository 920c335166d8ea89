"""The free surface and the blade region: the surface profile along z, its
undisturbed level, the bump the blade raises (in the blade frame, its peak),
the streamwise span around the blade (:class:`BladeRegion`) that measurements
exclude or focus on (detected from the surface, a fixed window, or the run's
blade window), and the dominant wavelength of a periodic profile along z.

Conventions: :mod:`bladeseg.analysis.selection`. No Taichi here.
"""
from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass

import numpy as np

from bladeseg.analysis.selection import as_positions, bed_mask, relative_to_blade, wrap_periodic
from bladeseg.io.jsonsafe import clean_json

FIXED_BEHIND_FRACTION = 1.0 / 20.0
"""Fixed blade window: the part of L_z behind the blade it covers."""
FIXED_AHEAD_FRACTION = 1.0 / 10.0
"""Fixed blade window: the part of L_z ahead of the blade it covers (the bump
sits on and ahead of the blade)."""


def surface_profile(position, radius, kind, L_z, bin_width, y_wall_top, column_width=None, L_x=None):
    """Free-surface height [m above the wall top] along z.

    The domain is cut into ``round(L_z / bin_width)`` periodic z bins (so they
    tile L_z exactly) and, across the width, into x columns ``column_width``
    wide (default ``bin_width``). In each (z, x) column the surface is the top
    of its highest bed particle, ``max(y + r)``; the bin's height is the
    median over its columns. The median discards a particle bouncing above
    one column; the max follows the top layer without depending on how deep
    the bed is (a percentile over all particles of a bin would).

    With ``L_x`` given, columns tile [0, L_x) and an empty column counts as
    height 0 (bare wall); without it, only columns holding particles count.

    Returns ``(z_centres, height)``, both (n_bins,), z in [0, L_z).
    """
    position = as_positions(position)
    radius = np.asarray(radius, dtype=np.float64)
    if not (bin_width > 0 and L_z > 0):
        raise ValueError("L_z and bin_width must be positive")
    n_z = max(1, int(round(L_z / bin_width)))
    dz = L_z / n_z
    z_centres = (np.arange(n_z) + 0.5) * dz
    keep = bed_mask(kind)
    if not keep.any():
        return z_centres, np.zeros(n_z)
    p, r = position[keep], radius[keep]
    top = p[:, 1] + r - y_wall_top
    iz = np.minimum((wrap_periodic(p[:, 2], L_z) / dz).astype(np.int64), n_z - 1)
    column_width = bin_width if column_width is None else column_width
    if L_x is not None:
        n_x = max(1, int(round(L_x / column_width)))
        ix = np.minimum((wrap_periodic(p[:, 0], L_x) / (L_x / n_x)).astype(np.int64), n_x - 1)
        empty_value = 0.0
    else:
        raw = np.floor(p[:, 0] / column_width).astype(np.int64)
        _, ix = np.unique(raw, return_inverse=True)
        n_x = int(ix.max()) + 1
        empty_value = np.nan
    column_top = np.full(n_z * n_x, -np.inf)
    np.maximum.at(column_top, iz * n_x + ix, top)
    column_top = column_top.reshape(n_z, n_x)
    column_top[np.isneginf(column_top)] = empty_value
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-empty bins
        height = np.nanmedian(column_top, axis=1)
    return z_centres, np.where(np.isfinite(height), height, 0.0)


def undisturbed_level(height) -> float:
    """Undisturbed surface level [m]: the median of the surface profile. The
    bump and the trough behind the blade cover a minority of L_z, so the
    median ignores them."""
    return float(np.median(np.asarray(height, dtype=np.float64)))


@dataclass
class BladeRegion:
    """Streamwise span [z_min, z_max] (periodic, in [0, L_z)) around the blade
    that the measurements exclude or focus on. ``z_min > z_max`` means the
    span wraps across z = 0. ``method``: "surface" (detected from the free
    surface) or "fixed" (fixed window around the blade)."""
    z_min: float
    z_max: float
    L_z: float
    method: str
    blade_z: float | None = None
    undisturbed_level: float | None = None
    threshold: float | None = None
    note: str = ""

    @property
    def length(self) -> float:
        """Streamwise extent [m]."""
        return float((self.z_max - self.z_min) % self.L_z)

    def contains(self, z) -> np.ndarray:
        """Boolean: streamwise coordinate(s) ``z`` [m] fall inside the span."""
        z = wrap_periodic(z, self.L_z)
        if self.z_min <= self.z_max:
            return (z >= self.z_min) & (z <= self.z_max)
        return (z >= self.z_min) | (z <= self.z_max)

    def outside(self, position) -> np.ndarray:
        """Boolean (n,): particle centres outside the span (a ``mask`` for the
        segregation index and the concentration profile)."""
        return ~self.contains(as_positions(position)[:, 2])

    def to_dict(self) -> dict:
        d = clean_json(asdict(self))
        d["length"] = self.length
        return d


def fixed_blade_region(blade_z, L_z, behind, ahead, note="") -> BladeRegion:
    """Fixed window [blade_z - behind, blade_z + ahead] [m], periodic.

    The fallback when the surface shows no clear bump (at N = 0, or for
    blades too low to lift the surface by the detection threshold)."""
    if behind < 0 or ahead < 0 or behind + ahead >= L_z:
        raise ValueError(f"fixed window behind={behind}, ahead={ahead} must be >= 0 and shorter than L_z={L_z}")
    return BladeRegion(float(wrap_periodic(blade_z - behind, L_z)), float(wrap_periodic(blade_z + ahead, L_z)),
                       float(L_z), "fixed", blade_z=float(blade_z), note=note)


def fixed_window(blade_z, L_z, note="") -> BladeRegion:
    """The standard fixed window around the blade: :data:`FIXED_BEHIND_FRACTION`
    of ``L_z`` behind it and :data:`FIXED_AHEAD_FRACTION` ahead (about 0.5 h
    and 1 h for L_z ~ 9.5 h), as :func:`fixed_blade_region`."""
    return fixed_blade_region(blade_z, L_z, FIXED_BEHIND_FRACTION * L_z, FIXED_AHEAD_FRACTION * L_z, note=note)


def _runs_periodic(flags):
    """Runs of True in a periodic boolean array, as (start, length) index pairs."""
    n = len(flags)
    if flags.all():
        return [(0, n)]
    if not flags.any():
        return []
    start_at = int(np.argmin(flags))  # a False: no run crosses it
    rolled = np.roll(flags, -start_at)
    runs, i = [], 0
    while i < n:
        if rolled[i]:
            j = i
            while j < n and rolled[j]:
                j += 1
            runs.append(((i + start_at) % n, j - i))
            i = j
        else:
            i += 1
    return runs


def detect_blade_region(z_centres, height, blade_z, L_z, particle_diameter=6e-3, threshold_diameters=0.5,
                        level=None, search_behind=None, search_ahead=None, margin=0.0,
                        fallback_behind=None, fallback_ahead=None, max_length_fraction=0.5) -> BladeRegion:
    """Streamwise span of the bump the blade raises, from a surface profile.

    ``z_centres``, ``height``: a uniform periodic profile as returned by
    :func:`surface_profile`. Steps:

    1. undisturbed level = median height (or ``level``);
    2. bins rising more than ``threshold = threshold_diameters *
       particle_diameter`` [m] above it form candidate runs; the run nearest
       the blade within ``search_behind`` / ``search_ahead`` [m] of it
       (defaults L_z/8 and L_z/4) is the bump core;
    3. the core grows on both sides to the nearest crossing of the
       undisturbed level (linearly interpolated between bin centres);
    4. the span is extended to contain the blade, then by ``margin`` [m].

    With no candidate run, or if the span would exceed
    ``max_length_fraction * L_z``, it falls back to
    :func:`fixed_blade_region` with ``fallback_behind`` / ``fallback_ahead``
    (defaults :data:`FIXED_BEHIND_FRACTION` and :data:`FIXED_AHEAD_FRACTION`
    of L_z, i.e. about 0.5 h and 1 h for L_z ~ 9.5 h);
    ``method`` and ``note`` say which was used and why.
    """
    z_centres = np.asarray(z_centres, dtype=np.float64)
    height = np.asarray(height, dtype=np.float64)
    if z_centres.shape != height.shape or z_centres.ndim != 1 or len(z_centres) < 3:
        raise ValueError("z_centres and height must be 1-D arrays of the same length (>= 3)")
    order = np.argsort(wrap_periodic(z_centres, L_z))
    z, hgt = wrap_periodic(z_centres, L_z)[order], height[order]
    n = len(z)
    dz = L_z / n
    if not np.allclose(np.diff(z), dz, rtol=1e-6, atol=1e-12 * L_z):
        raise ValueError("z_centres must be a uniform grid tiling L_z (as from surface_profile)")
    level = undisturbed_level(hgt) if level is None else float(level)
    threshold = threshold_diameters * particle_diameter
    search_behind = L_z / 8 if search_behind is None else search_behind
    search_ahead = L_z / 4 if search_ahead is None else search_ahead
    fallback_behind = FIXED_BEHIND_FRACTION * L_z if fallback_behind is None else fallback_behind
    fallback_ahead = FIXED_AHEAD_FRACTION * L_z if fallback_ahead is None else fallback_ahead

    def fallback(why):
        region = fixed_blade_region(blade_z, L_z, fallback_behind, fallback_ahead, note=why)
        region.undisturbed_level, region.threshold = level, threshold
        return region

    best = None
    for start, length in _runs_periodic(hgt - level > threshold):
        # Distance from the blade to the run, ahead (+) or behind (-).
        first_z, last_z = z[start], z[(start + length - 1) % n]
        ahead = relative_to_blade(first_z, blade_z, L_z)
        behind = relative_to_blade(blade_z, last_z, L_z)
        span = (last_z - first_z) % L_z
        if ahead <= 0 and -ahead <= span:
            distance = 0.0
        elif 0 < ahead <= search_ahead:
            distance = ahead
        elif 0 < behind <= search_behind:
            distance = behind
        else:
            continue
        if best is None or distance < best[0]:
            best = (distance, start, length)
    if best is None:
        return fallback(f"no bump higher than {threshold:.3g} m above the undisturbed level "
                        f"{level:.4g} m near the blade")
    _, start, length = best

    # Grow to the level crossings; interpolate between the last bin above and
    # the first one at or below the level.
    lo = start
    for _ in range(n):
        if hgt[(lo - 1) % n] <= level:
            break
        lo -= 1
    hi = start + length - 1
    for _ in range(n):
        if hgt[(hi + 1) % n] <= level:
            break
        hi += 1
    if hi - lo + 1 >= n:
        return fallback("surface above the undisturbed level everywhere")

    def crossing(inside, outside):
        h_in, h_out = hgt[inside % n] - level, hgt[outside % n] - level
        return (h_in / (h_in - h_out)) * dz if h_in > h_out else 0.0

    # Index i of the sorted uniform grid sits at z[0] + i*dz, unwrapped for
    # i outside [0, n).
    z_lo = z[0] + lo * dz - crossing(lo, lo - 1)
    z_hi = z[0] + hi * dz + crossing(hi, hi + 1)
    # Contain the blade (the bump sits on and ahead of it), unwrapping the
    # blade next to the span.
    b = z_lo + relative_to_blade(blade_z, z_lo, L_z)
    z_lo, z_hi = min(z_lo, b), max(z_hi, b)
    z_lo, z_hi = z_lo - margin, z_hi + margin
    if z_hi - z_lo > max_length_fraction * L_z:
        return fallback(f"detected span {z_hi - z_lo:.3g} m exceeds {max_length_fraction} L_z")
    return BladeRegion(float(wrap_periodic(z_lo, L_z)), float(wrap_periodic(z_hi, L_z)), float(L_z), "surface",
                       blade_z=float(blade_z), undisturbed_level=level, threshold=threshold)


def bump_profile(z_centres, height, blade_z, L_z, level=None):
    """Surface height above the undisturbed level [m] against the streamwise
    distance from the blade [m] (in [-L_z/2, L_z/2), sorted).

    ``z_centres``, ``height`` from :func:`surface_profile`; ``level`` defaults
    to :func:`undisturbed_level`. Returns ``(z_relative, bump, level)``."""
    height = np.asarray(height, dtype=np.float64)
    level = undisturbed_level(height) if level is None else float(level)
    z_rel = relative_to_blade(z_centres, blade_z, L_z)
    order = np.argsort(z_rel)
    return z_rel[order], height[order] - level, level


def blade_window(blade_z, L_z, behind, ahead, note="") -> BladeRegion:
    """The run's blade region: ``[blade_z - behind, blade_z + ahead]`` [m],
    periodic, the same extent at every record (``method = "window"``)."""
    region = fixed_blade_region(blade_z, L_z, behind, ahead, note=note)
    region.method = "window"
    return region


def outside_length(span: BladeRegion, window: BladeRegion) -> float:
    """Streamwise length [m] of ``span`` that ``window`` does not cover (both
    periodic, on the same L_z): 0 when the window contains the span."""
    L_z = span.L_z
    start = span.z_min
    a = 0.0
    b = span.length
    # the window, in the span's coordinates (s = (z - span.z_min) mod L_z)
    w0 = (window.z_min - start) % L_z
    w1 = w0 + window.length
    covered = 0.0
    for shift in (-L_z, 0.0, L_z):
        lo, hi = max(a, w0 + shift), min(b, w1 + shift)
        covered += max(0.0, hi - lo)
    return float(max(0.0, b - covered))


def blade_frame_profile(z_centres, height, blade_z, L_z, z_rel):
    """A periodic profile along lab z (``z_centres``, ``height``) read at the
    distances ``z_rel`` [m] from the blade, by periodic linear interpolation
    (exact at the profile's own points): the profile in the blade frame."""
    z = wrap_periodic(np.asarray(z_centres, dtype=np.float64), L_z)
    order = np.argsort(z)
    at = wrap_periodic(blade_z + np.asarray(z_rel, dtype=np.float64), L_z)
    return np.interp(at, z[order], np.asarray(height, dtype=np.float64)[order], period=L_z)


def blade_frame_grid(L_z, bin_width) -> np.ndarray:
    """Cell centres [m] of ``round(L_z/bin_width)`` cells tiling
    ``[-L_z/2, L_z/2)``: the blade-frame grid of the surface and velocity field."""
    n = max(1, int(round(L_z / bin_width)))
    return -0.5 * L_z + (np.arange(n) + 0.5) * (L_z / n)


def bump_peak(z_rel, height, level, L_z, behind=None, ahead=None):
    """The bump: ``(bump_height, bump_z_rel)``, the highest point of a
    blade-frame profile within ``behind`` / ``ahead`` [m] of the blade
    (defaults L_z/8 and L_z/4, the search span of :func:`detect_blade_region`)
    minus ``level`` [m], and its distance from the blade [m]."""
    z_rel = np.asarray(z_rel, dtype=np.float64)
    height = np.asarray(height, dtype=np.float64)
    behind = L_z / 8 if behind is None else behind
    ahead = L_z / 4 if ahead is None else ahead
    near = (z_rel >= -behind) & (z_rel <= ahead)
    if not near.any():
        return float("nan"), float("nan")
    i = np.flatnonzero(near)[int(np.argmax(height[near]))]
    return float(height[i] - level), float(z_rel[i])


def blade_bump(z_centres, height, blade_z, L_z, level=None):
    """The bump of a lab-frame surface profile (``z_centres``, ``height`` from
    :func:`surface_profile`): :func:`bump_peak` over its own bins, placed
    relative to the blade (``level`` defaults to :func:`undisturbed_level`).
    The one definition of the bump height, in ``metrics.csv`` and
    ``flow/bump.csv`` alike. ``(nan, nan)`` without a blade (``blade_z`` NaN)."""
    height = np.asarray(height, dtype=np.float64)
    level = undisturbed_level(height) if level is None else float(level)
    if not np.isfinite(blade_z):
        return float("nan"), float("nan")
    return bump_peak(relative_to_blade(np.asarray(z_centres, dtype=np.float64), blade_z, L_z), height, level, L_z)


def dominant_wavelength(values, L_z, keep=None):
    """Dominant wavelength [m] and amplitude of a periodic profile sampled on a
    uniform grid tiling ``L_z``, from the samples where ``keep`` (boolean,
    default all) is True: for each wavenumber ``k = 1 .. n//2`` of the periodic
    grid, the least-squares fit ``c + a cos(2 pi k z / L_z) + b sin(...)`` to
    the kept samples gives the mode's amplitude ``hypot(a, b)``; the largest
    gives ``L_z / k`` and that amplitude. On the full grid the modes are
    orthogonal and this is the FFT's ``2 |c_k| / n`` (``|c_k| / n`` at the
    Nyquist mode); with a gap (e.g. the blade window left out) the fit uses the
    same admissible wavelengths of the periodic box without the gap's values.
    ``(nan, 0.0)`` when the kept profile is constant (no peak) or has fewer
    than 3 points."""
    v = np.asarray(values, dtype=np.float64)
    n = len(v)
    keep = np.ones(n, dtype=bool) if keep is None else np.asarray(keep, dtype=bool)
    if keep.shape != v.shape:
        raise ValueError(f"keep has shape {keep.shape}, values {v.shape}")
    v_kept = v[keep]
    if len(v_kept) < 3 or not np.all(np.isfinite(v_kept)) or np.ptp(v_kept) == 0:
        return float("nan"), 0.0
    phase = 2.0 * np.pi * np.flatnonzero(keep) / n
    best_k, best_amp = 0, -1.0
    for k in range(1, n // 2 + 1):
        columns = [np.ones(len(phase)), np.cos(k * phase)]
        if 2 * k != n:  # the Nyquist mode's sine vanishes on the grid
            columns.append(np.sin(k * phase))
        coef = np.linalg.lstsq(np.column_stack(columns), v_kept, rcond=None)[0]
        a, b = coef[1], (coef[2] if len(coef) > 2 else 0.0)
        amp = float(np.hypot(a, b))
        if amp > best_amp * (1.0 + 1e-12):
            best_k, best_amp = k, amp
    return float(L_z / best_k), best_amp
