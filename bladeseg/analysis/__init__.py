"""Measurements of section 3 of the spec, as pure functions on numpy arrays.

Conventions (shared with :mod:`bladeseg.particles`):

* ``position`` (n, 3) [m]: ``x`` spanwise (periodic), ``y`` vertical,
  ``z`` streamwise (periodic, length ``L_z``; the blade moves in ``+z``).
* ``radius`` (n,) [m]; ``kind`` (n,) int codes of :mod:`bladeseg.kinds`
  (SMALL=0, LARGE=1, WALL=2, BLADE=3).
* Heights are measured above the top of the wall spheres, ``y_wall_top`` [m].
* Only bed particles (small and large) are counted unless a docstring says
  otherwise. Particle density is uniform, so mass weights are volume weights
  (``r**3``).
* ``mask`` arguments are boolean (n,) arrays of particles to *keep*; they are
  combined with the bed selection. To exclude the blade region use
  ``region.outside(position)``.

No Taichi here: these functions run on snapshots, anywhere.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass, field
from typing import NamedTuple

import numpy as np
from scipy import optimize, special, stats

from bladeseg import kinds as K

FOUR_THIRDS_PI = 4.0 * math.pi / 3.0


# --------------------------------------------------------------------------- helpers

def _as_positions(position) -> np.ndarray:
    p = np.asarray(position, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"position must have shape (n, 3), got {p.shape}")
    return p


def bed_mask(kind, mask=None) -> np.ndarray:
    """Boolean (n,): bed particles (small or large), and'ed with ``mask``."""
    kind = np.asarray(kind)
    keep = (kind == K.SMALL) | (kind == K.LARGE)
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != keep.shape:
            raise ValueError(f"mask has shape {mask.shape}, expected {keep.shape}")
        keep &= mask
    return keep


def wrap_periodic(z, L_z) -> np.ndarray:
    """``z`` folded into [0, L_z)."""
    z = np.mod(np.asarray(z, dtype=np.float64), L_z)
    # np.mod can return L_z itself for tiny negative inputs.
    return np.where(z >= L_z, z - L_z, z)


def relative_to_blade(z, blade_z, L_z) -> np.ndarray:
    """Signed streamwise distance ``z - blade_z`` [m] by minimum image, in
    [-L_z/2, L_z/2): positive ahead of the blade (it moves in +z)."""
    d = np.asarray(z, dtype=np.float64) - blade_z
    return wrap_periodic(d + 0.5 * L_z, L_z) - 0.5 * L_z


def sphere_volume(radius) -> np.ndarray:
    return FOUR_THIRDS_PI * np.asarray(radius, dtype=np.float64) ** 3


def _sphere_volume_below(plane_y, centre_y, radius):
    """Volume [m^3] of each sphere lying below the horizontal plane ``plane_y``
    (spherical cap of height u: pi u^2 (3r - u) / 3)."""
    u = np.clip(plane_y - (centre_y - radius), 0.0, 2.0 * radius)
    return math.pi * u * u * (3.0 * radius - u) / 3.0


def _slab_volumes(centre_y, radius, lowest_edge, bin_height, n_bins):
    """Solid volume [m^3] of the spheres in each of ``n_bins`` slabs
    [lowest_edge + k*bin_height, lowest_edge + (k+1)*bin_height), each sphere
    split exactly across the slabs it crosses (spherical caps). Volume below
    the lowest edge is counted in the first slab and above the top edge in the
    last one, so the total is conserved exactly."""
    centre_y = np.asarray(centre_y, dtype=np.float64)
    radius = np.asarray(radius, dtype=np.float64)
    out = np.zeros(n_bins)
    if centre_y.size == 0:
        return out
    first = np.clip(np.floor((centre_y - radius - lowest_edge) / bin_height), 0, n_bins - 1).astype(np.int64)
    last = np.clip(np.floor((centre_y + radius - lowest_edge) / bin_height), 0, n_bins - 1).astype(np.int64)
    full = sphere_volume(radius)
    # Loop over the (few) slabs a sphere can span rather than building an
    # (n, n_bins) array: memory stays O(n) for fine slabs.
    for k in range(int((last - first).max()) + 1):
        b = first + k
        inside = b <= last
        lo = lowest_edge + b * bin_height
        below_lo = np.where(b == 0, 0.0, _sphere_volume_below(lo, centre_y, radius))
        below_hi = np.where(b == n_bins - 1, full, _sphere_volume_below(lo + bin_height, centre_y, radius))
        out += np.bincount(b[inside], weights=(below_hi - below_lo)[inside], minlength=n_bins)
    return out


def _height_edges(bottom, top, bin_height, start_at_zero):
    """Uniform slab edges [m above the wall top] covering [bottom, top]."""
    if not (bin_height > 0):
        raise ValueError(f"bin_height must be positive, got {bin_height!r}")
    k_lo = 0 if start_at_zero else min(0, int(math.floor(bottom / bin_height)))
    k_hi = max(k_lo + 1, int(math.ceil(top / bin_height - 1e-9)))
    return bin_height * np.arange(k_lo, k_hi + 1, dtype=np.float64)


def _finite_or_none(v):
    if v is None:
        return None
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if np.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _finite_or_none(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite_or_none(x) for x in v]
    return v


# --------------------------------------------------------------------------- segregation index

@dataclass
class SegregationResult:
    """Segregation state of a region of the bed. Heights in metres above the
    wall top.

    ``segregation_index`` is the study's Y_CM (0 mixed, 1 fully segregated);
    ``y_cm`` is the bed's centre-of-mass *height*, a different thing."""
    segregation_index: float
    y_large: float
    y_small: float
    y_cm: float
    large_fraction: float
    n_large: int
    n_small: int

    def to_dict(self) -> dict:
        return _finite_or_none(asdict(self))


def segregation_index(position, radius, kind, y_wall_top, mask=None) -> SegregationResult:
    """Segregation index ``Y_CM = (y_L / y_CM - 1) / (1 - c_L)``.

    ``y_L``, ``y_S``: volume-weighted (= mass-weighted at equal density) mean
    centre heights [m] of the large and small particles above ``y_wall_top``;
    ``c_L``: volume of large / total bed volume in the region;
    ``y_CM = c_L y_L + (1 - c_L) y_S`` (the centre of mass of the region).

    For a bed of uniform solid fraction filling [0, H] with the small species
    below the large one, ``y_L = H (1 - c_L/2)`` and ``y_CM = H/2``, so
    ``Y_CM = 1`` for every ``c_L``; for identical height distributions
    ``y_L = y_CM`` and ``Y_CM = 0``.

    Raises ValueError if the region holds no large or no small particle.
    """
    position = _as_positions(position)
    radius = np.asarray(radius, dtype=np.float64)
    kind = np.asarray(kind)
    keep = bed_mask(kind, mask)
    large = keep & (kind == K.LARGE)
    small = keep & (kind == K.SMALL)
    n_large, n_small = int(large.sum()), int(small.sum())
    if n_large == 0 or n_small == 0:
        missing = [name for name, n in (("large", n_large), ("small", n_small)) if n == 0]
        raise ValueError(
            f"segregation index needs both species in the region; no {' and no '.join(missing)} "
            f"particles selected ({n_large} large, {n_small} small)")
    height = position[:, 1] - y_wall_top
    w = radius ** 3  # the 4pi/3 cancels in every ratio
    w_large, w_small = w[large].sum(), w[small].sum()
    y_large = float(np.dot(w[large], height[large]) / w_large)
    y_small = float(np.dot(w[small], height[small]) / w_small)
    c_large = float(w_large / (w_large + w_small))
    y_cm = c_large * y_large + (1.0 - c_large) * y_small
    if y_cm <= 0.0:
        raise ValueError(f"centre of mass at {y_cm} m is not above the wall top; check y_wall_top")
    index = (y_large / y_cm - 1.0) / (1.0 - c_large)
    return SegregationResult(float(index), y_large, y_small, float(y_cm), c_large, n_large, n_small)


# --------------------------------------------------------------------------- free surface and blade region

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
    position = _as_positions(position)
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
        return ~self.contains(_as_positions(position)[:, 2])

    def to_dict(self) -> dict:
        d = _finite_or_none(asdict(self))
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
    (defaults L_z/20 and L_z/10, i.e. about 0.5 h and 1 h for L_z ~ 9.5 h);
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
    fallback_behind = L_z / 20 if fallback_behind is None else fallback_behind
    fallback_ahead = L_z / 10 if fallback_ahead is None else fallback_ahead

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


# --------------------------------------------------------------------------- vertical profiles

def concentration_profile(position, radius, kind, y_wall_top, bin_height=4e-3, mask=None):
    """Volume concentration of large particles in horizontal slabs across the
    full width.

    Slabs ``bin_height`` [m] high start at the wall top. Each sphere's volume
    is split exactly across the slabs it crosses (spherical caps), rather than
    given whole to the slab of its centre, so an 8 mm sphere in 4 mm slabs
    does not alias into a sawtooth. The few tenths of a millimetre by which
    bed spheres dip between wall spheres are counted in the first slab.

    Returns ``(y_centres [m above wall top], c_large, solid_volume [m^3])``;
    ``c_large`` is NaN in slabs with no solid.
    """
    position = _as_positions(position)
    radius = np.asarray(radius, dtype=np.float64)
    kind = np.asarray(kind)
    keep = bed_mask(kind, mask)
    if not keep.any():
        raise ValueError("no bed particles selected for the concentration profile")
    y = position[:, 1] - y_wall_top
    edges = _height_edges(0.0, float((y + radius)[keep].max()), bin_height, start_at_zero=True)
    n_bins = len(edges) - 1
    large, small = keep & (kind == K.LARGE), keep & (kind == K.SMALL)
    v_large = _slab_volumes(y[large], radius[large], edges[0], bin_height, n_bins)
    v_small = _slab_volumes(y[small], radius[small], edges[0], bin_height, n_bins)
    solid = v_large + v_small
    with np.errstate(invalid="ignore", divide="ignore"):
        c_large = np.where(solid > 0, v_large / np.where(solid > 0, solid, 1.0), np.nan)
    return 0.5 * (edges[:-1] + edges[1:]), c_large, solid


def solid_fraction_profile(position, radius, kind, y_wall_top, L_x, L_z, bin_height=1e-3, exclude=None):
    """Horizontally averaged solid fraction of the bed against height.

    Sphere volumes are split exactly across slabs ``bin_height`` [m] high
    (spherical caps) and divided by the slab volume ``area * bin_height``,
    ``area = L_x * (L_z - exclude.length)``; with ``exclude`` (a
    :class:`BladeRegion`) particles whose centre lies in it are left out.
    Slabs start at the lowest bed particle's bottom (possibly a little below
    the wall top), so the profile is not distorted there.

    Returns ``(y_centres [m above wall top], solid_fraction)``.
    """
    position = _as_positions(position)
    radius = np.asarray(radius, dtype=np.float64)
    keep = bed_mask(kind, None if exclude is None else exclude.outside(position))
    if not keep.any():
        raise ValueError("no bed particles selected for the solid-fraction profile")
    area = L_x * (L_z - (0.0 if exclude is None else exclude.length))
    y = position[keep, 1] - y_wall_top
    r = radius[keep]
    edges = _height_edges(float((y - r).min()), float((y + r).max()), bin_height, start_at_zero=False)
    n_bins = len(edges) - 1
    volume = _slab_volumes(y, r, edges[0], bin_height, n_bins)
    return 0.5 * (edges[:-1] + edges[1:]), volume / (area * bin_height)


def bulk_solid_fraction(y_centres, solid_fraction, bulk_band=(0.2, 0.6)) -> float:
    """Bulk solid fraction: the median of the profile over heights
    ``bulk_band`` (fractions of the bed depth) — the lower-middle part of the
    bed, clear of the layering at the wall and of the loose surface.

    The depth used to place the band is ``2 * (solid-weighted mean height)``,
    exact for a bed of uniform fraction starting at the wall top."""
    y = np.asarray(y_centres, dtype=np.float64)
    f = np.asarray(solid_fraction, dtype=np.float64)
    if f.sum() <= 0:
        raise ValueError("empty solid-fraction profile")
    depth_estimate = 2.0 * float(np.dot(y, f) / f.sum())
    lo, hi = bulk_band
    in_band = (y >= lo * depth_estimate) & (y <= hi * depth_estimate)
    if not in_band.any():
        raise ValueError(f"no slab within the bulk band {bulk_band} of the estimated depth {depth_estimate:.4g} m")
    return float(np.median(f[in_band]))


def settled_depth(y_centres, solid_fraction, bulk_band=(0.2, 0.6)) -> float:
    """Settled bed depth [m above the wall top]: the height at which the
    solid fraction falls to half its bulk value (:func:`bulk_solid_fraction`).

    Taken at the *highest* slab still at or above half the bulk value and
    linearly interpolated towards the slab above it (a slab of zero fraction
    one bin higher if it is the top slab), so dips near the wall or between
    layers do not end the bed early and a lone particle above it does not
    extend it."""
    y = np.asarray(y_centres, dtype=np.float64)
    f = np.asarray(solid_fraction, dtype=np.float64)
    half = 0.5 * bulk_solid_fraction(y, f, bulk_band)
    above = np.nonzero(f >= half)[0]
    i = int(above[-1])
    if i + 1 < len(y):
        y_next, f_next = y[i + 1], f[i + 1]
    else:
        y_next, f_next = y[i] + (y[1] - y[0] if len(y) > 1 else 0.0), 0.0
    return float(y[i] + (f[i] - half) / (f[i] - f_next) * (y_next - y[i]))


@dataclass
class SettledBed:
    """Depth [m above the wall top] and bulk packing fraction of a bed, with
    the profile they come from."""
    depth: float
    packing_fraction: float
    y_centres: np.ndarray = field(repr=False)
    solid_fraction: np.ndarray = field(repr=False)

    def to_dict(self) -> dict:
        return {"depth": self.depth, "packing_fraction": self.packing_fraction}


def measure_settled_bed(position, radius, kind, y_wall_top, L_x, L_z, bin_height=1e-3, exclude=None,
                        bulk_band=(0.2, 0.6)) -> SettledBed:
    """:func:`solid_fraction_profile` then :func:`settled_depth` and
    :func:`bulk_solid_fraction` on it."""
    y, f = solid_fraction_profile(position, radius, kind, y_wall_top, L_x, L_z, bin_height, exclude)
    return SettledBed(settled_depth(y, f, bulk_band), bulk_solid_fraction(y, f, bulk_band), y, f)


def packing_fraction(position, radius, kind, y_wall_top, L_x, L_z, bin_height=1e-3, exclude=None,
                     bulk_band=(0.2, 0.6)) -> float:
    """Bulk solid (packing) fraction of the bed, see :func:`bulk_solid_fraction`."""
    y, f = solid_fraction_profile(position, radius, kind, y_wall_top, L_x, L_z, bin_height, exclude)
    return bulk_solid_fraction(y, f, bulk_band)


def streamwise_layer_thickness(position, radius, kind, y_wall_top, L_z, z_bin=8e-3, bin_height=4e-3,
                               blade_z=None, threshold=0.5, min_fill=0.5):
    """Thickness [m] of the large-rich top layer along z.

    Per streamwise bin (``z_bin`` wide, tiling L_z; relative to the blade in
    [-L_z/2, L_z/2) if ``blade_z`` is given), a concentration profile is
    built as in :func:`concentration_profile`. Slabs holding at least
    ``min_fill`` times the column's median nonzero solid volume count as
    filled (this skips the sparse top slab); from the top filled slab down,
    the contiguous slabs with ``c_L > threshold`` form the layer, and its
    thickness is their number times ``bin_height`` (resolution: one slab).
    Zero where the top slab is not large-rich.

    Returns ``(z_centres, thickness)``.
    """
    position = _as_positions(position)
    radius = np.asarray(radius, dtype=np.float64)
    kind = np.asarray(kind)
    keep = bed_mask(kind)
    n_z = max(1, int(round(L_z / z_bin)))
    dz = L_z / n_z
    if blade_z is None:
        z_key, z_centres = wrap_periodic(position[:, 2], L_z), (np.arange(n_z) + 0.5) * dz
    else:
        z_key = relative_to_blade(position[:, 2], blade_z, L_z) + 0.5 * L_z
        z_centres = (np.arange(n_z) + 0.5) * dz - 0.5 * L_z
    iz = np.minimum((z_key / dz).astype(np.int64), n_z - 1)
    y = position[:, 1] - y_wall_top
    if not keep.any():
        return z_centres, np.zeros(n_z)
    edges = _height_edges(0.0, float((y + radius)[keep].max()), bin_height, start_at_zero=True)
    n_bins = len(edges) - 1
    thickness = np.zeros(n_z)
    for j in range(n_z):
        col = keep & (iz == j)
        large, small = col & (kind == K.LARGE), col & (kind == K.SMALL)
        v_l = _slab_volumes(y[large], radius[large], 0.0, bin_height, n_bins)
        v_s = _slab_volumes(y[small], radius[small], 0.0, bin_height, n_bins)
        solid = v_l + v_s
        if not (solid > 0).any():
            continue
        filled = np.nonzero(solid >= min_fill * np.median(solid[solid > 0]))[0]
        count = 0
        for b in range(int(filled[-1]), -1, -1):
            if solid[b] > 0 and v_l[b] / solid[b] > threshold:
                count += 1
            else:
                break
        thickness[j] = count * bin_height
    return z_centres, thickness


# --------------------------------------------------------------------------- exponential fit

RUNS_TEST_ALPHA = 0.01        # residual signs clustered beyond chance
CHI2_ALPHA = 1e-3             # residuals too large for the given sigma
AICC_MARGIN_TWO_TIMESCALE = 4.0
AICC_MARGIN_LINEAR = 2.0
MAX_RELATIVE_ERROR = 0.5
MIN_POINTS = 4                # points with N > 0


def exponential_model(N, y0, y_max, tau):
    """The study's eq. 2: ``(y_max - y0)(1 - exp(-N/tau)) + y0``."""
    return (y_max - y0) * -np.expm1(-np.asarray(N, dtype=np.float64) / tau) + y0


def runs_test(residuals) -> tuple[int, int, int, float]:
    """Wald-Wolfowitz runs test on residual signs (zeros dropped).

    Returns ``(n_runs, n_positive, n_negative, p)`` with ``p`` the exact
    probability, for random signs, of as few runs as observed (one-sided:
    too few runs means systematic residuals). p = 1 when one sign is absent.
    """
    s = np.sign(np.asarray(residuals, dtype=np.float64))
    s = s[s != 0]
    n1, n2 = int((s > 0).sum()), int((s < 0).sum())
    if n1 == 0 or n2 == 0:
        return (1 if s.size else 0), n1, n2, 1.0
    runs = 1 + int(np.count_nonzero(s[1:] != s[:-1]))
    total = special.comb(n1 + n2, n1, exact=True)

    def c(a, b):
        return special.comb(a, b, exact=True) if 0 <= b <= a else 0

    ways = 0
    for r in range(2, runs + 1):
        k = r // 2
        if r % 2 == 0:
            ways += 2 * c(n1 - 1, k - 1) * c(n2 - 1, k - 1)
        else:
            ways += c(n1 - 1, k) * c(n2 - 1, k - 1) + c(n1 - 1, k - 1) * c(n2 - 1, k)
    return runs, n1, n2, float(ways / total)


def _aicc(weighted_rss, n, k):
    if n - k - 1 <= 0:
        return math.inf
    return n * math.log(weighted_rss / n) + 2 * k + 2 * k * (k + 1) / (n - k - 1)


@dataclass
class FitResult:
    """Fit of a per-pass series to ``Y(N) = (Y_max - Y_0)(1 - exp(-N/tau)) + Y_0``.

    ``y0`` is held at the measured N = 0 value; ``y_max_err``, ``tau_err`` are
    standard errors from the covariance (scaled by the residual variance
    unless ``sigma`` was given). ``r_squared``, ``rmse`` over the N > 0 points;
    ``reduced_chi2`` only with ``sigma``. ``runs_p`` is the runs-test p-value
    of the residual signs; ``aicc`` compares the exponential with a linear
    ramp and a two-timescale model. ``exponential_ok`` is False, with the
    reasons in ``verdict``, when the model does not describe the data."""
    y0: float
    y_max: float
    tau: float
    y_max_err: float
    tau_err: float
    r_squared: float
    rmse: float
    reduced_chi2: float | None
    n_points: int
    n_max: float
    runs: int
    runs_p: float
    aicc: dict
    exponential_ok: bool
    verdict: str
    reasons: list = field(default_factory=list)

    def predict(self, N) -> np.ndarray:
        return exponential_model(N, self.y0, self.y_max, self.tau)

    def to_dict(self) -> dict:
        return _finite_or_none(asdict(self))


def _best_curve_fit(f, x, y, starts, bounds, sigma):
    best = None
    for p0 in starts:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                p, cov = optimize.curve_fit(f, x, y, p0=p0, bounds=bounds, sigma=sigma,
                                            absolute_sigma=sigma is not None, maxfev=20000)
        except (RuntimeError, ValueError):
            continue
        w = 1.0 if sigma is None else sigma
        rss = float(np.sum(((y - f(x, *p)) / w) ** 2))
        if best is None or rss < best[2]:
            best = (p, cov, rss)
    return best


def fit_exponential(N, Y, sigma=None, y0=None) -> FitResult:
    """Fit the study's exponential model to a per-pass series.

    ``N``: pass numbers (repeats allowed, e.g. several seeds); ``Y``: values
    (NaNs dropped); ``sigma``: optional standard deviations of ``Y``. ``Y_0``
    is the mean of the values at N = 0, or ``y0`` if given (then N = 0 is not
    needed). ``Y_max`` and ``tau > 0`` are fitted with bounded
    ``scipy.optimize.curve_fit`` from several starting ``tau``.

    The verdict is negative when: fewer than 4 points with N > 0; tau is
    beyond the last pass (the plateau is extrapolated); the relative error of
    tau or of ``Y_max - Y_0`` exceeds 50 %; the residual signs cluster (runs
    test p < 0.01); residuals exceed ``sigma`` (chi^2 p < 1e-3); a
    two-timescale model is preferred by AICc by more than 4, or a linear ramp
    by more than 2.
    """
    N = np.asarray(N, dtype=np.float64).ravel()
    Y = np.asarray(Y, dtype=np.float64).ravel()
    if N.shape != Y.shape:
        raise ValueError("N and Y must have the same length")
    sig = None if sigma is None else np.broadcast_to(np.asarray(sigma, dtype=np.float64), N.shape)
    ok = np.isfinite(N) & np.isfinite(Y) & (True if sig is None else np.isfinite(sig) & (sig > 0))
    N, Y = N[ok], Y[ok]
    sig = None if sig is None else sig[ok]
    if y0 is None:
        at_zero = N == 0
        if not at_zero.any():
            raise ValueError("no value at N = 0 to hold Y_0 fixed; pass y0")
        y0 = float(Y[at_zero].mean())
    y0 = float(y0)
    pos = N > 0
    x, y = N[pos], Y[pos]
    s = None if sig is None else sig[pos]
    n = int(x.size)
    n_max = float(x.max()) if n else 0.0
    reasons = []
    if n < 2:
        return FitResult(y0, math.nan, math.nan, math.inf, math.inf, math.nan, math.nan, None, n, n_max, 0, 1.0,
                         {}, False, f"exponential model not fitted: only {n} point(s) with N > 0",
                         ["too few points"])

    def model(xx, y_max, tau):
        return exponential_model(xx, y0, y_max, tau)

    tail = y[x >= np.quantile(x, 0.8)].mean()
    tau_hi = 1e3 * max(n_max, 1.0)
    starts = [(tail, f * n_max) for f in (0.05, 0.2, 0.5, 1.0, 3.0)]
    fit = _best_curve_fit(model, x, y, starts, ([-np.inf, 1e-9], [np.inf, tau_hi]), s)
    if fit is None:
        raise RuntimeError("exponential fit failed from every starting point")
    (y_max, tau), cov, chi2_exp = fit
    errs = np.sqrt(np.diag(cov)) if np.all(np.isfinite(cov)) else np.array([math.inf, math.inf])
    y_max_err, tau_err = (float(e) if np.isfinite(e) else math.inf for e in errs)
    resid = y - model(x, y_max, tau)
    ss_res = float(np.sum(resid ** 2))
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    r_squared = 1.0 - ss_res / ss_tot if ss_tot > 0 else (1.0 if ss_res == 0 else 0.0)
    rmse = math.sqrt(ss_res / n)
    dof = n - 2
    reduced_chi2 = None if s is None or dof <= 0 else chi2_exp / dof
    runs, _, _, runs_p = runs_test(resid)

    # Alternatives, compared by AICc on the same (weighted) residuals. The
    # floor keeps log(0) out when several models fit noise-free data exactly.
    w = 1.0 if s is None else s
    floor = n * (1e-9 * max(float(np.max(np.abs(y - y0))), 1e-300) / (1.0 if s is None else float(np.min(s)))) ** 2
    slope = float(np.sum(x * (y - y0) / w ** 2) / np.sum(x ** 2 / w ** 2))
    chi2_lin = float(np.sum(((y - y0 - slope * x) / w) ** 2))
    chi2_two = math.inf
    if n >= 6:
        def two(xx, a1, t1, a2, t2):
            return y0 + a1 * -np.expm1(-xx / t1) + a2 * -np.expm1(-xx / t2)
        amp = y_max - y0
        t_lo = max(min(tau, n_max) / 4, 1e-3)
        starts2 = [(0.5 * amp, t_lo, 0.5 * amp, 4 * tau), (0.7 * amp, 0.5, 0.3 * amp, n_max),
                   (0.5 * amp, 1.0, 0.5 * amp, 3.0 * n_max)]
        bounds2 = ([-np.inf, 1e-9, -np.inf, 1e-9], [np.inf, tau_hi, np.inf, tau_hi])
        fit2 = _best_curve_fit(two, x, y, starts2, bounds2, s)
        if fit2 is not None:
            chi2_two = fit2[2]
    aicc = {"exponential": _aicc(max(chi2_exp, floor), n, 2),
            "linear": _aicc(max(chi2_lin, floor), n, 1),
            "two_timescale": _aicc(max(chi2_two, floor), n, 4) if np.isfinite(chi2_two) else math.inf}

    if n < MIN_POINTS:
        reasons.append(f"only {n} passes with N > 0 (need {MIN_POINTS})")
    if tau > n_max:
        reasons.append(f"tau = {tau:.3g} exceeds the last pass N = {n_max:g}: the series is too short, "
                       f"Y_max is an extrapolation")
    if not (tau_err < MAX_RELATIVE_ERROR * tau):
        reasons.append(f"tau not resolved (relative error {tau_err / tau:.2g})")
    amp = abs(y_max - y0)
    if not (y_max_err < MAX_RELATIVE_ERROR * amp):
        reasons.append(f"Y_max not resolved (error {y_max_err:.2g} against a rise of {amp:.2g})")
    if runs_p < RUNS_TEST_ALPHA:
        reasons.append(f"systematic residuals: {runs} runs of residual signs in {n} points (p = {runs_p:.2g})")
    if reduced_chi2 is not None and stats.chi2.sf(chi2_exp, dof) < CHI2_ALPHA:
        reasons.append(f"residuals exceed the given sigma (reduced chi^2 = {reduced_chi2:.3g})")
    if aicc["exponential"] - aicc["two_timescale"] > AICC_MARGIN_TWO_TIMESCALE:
        reasons.append(f"a two-timescale model fits better (AICc lower by "
                       f"{aicc['exponential'] - aicc['two_timescale']:.3g})")
    if aicc["exponential"] - aicc["linear"] > AICC_MARGIN_LINEAR:
        reasons.append(f"a linear ramp fits as well with one parameter fewer (AICc lower by "
                       f"{aicc['exponential'] - aicc['linear']:.3g})")
    exponential_ok = not reasons
    summary = (f"tau = {tau:.3g} +/- {tau_err:.2g} passes, Y_max = {y_max:.3g} +/- {y_max_err:.2g}, "
               f"Y_0 = {y0:.3g}, R^2 = {r_squared:.4f}, {n} passes up to N = {n_max:g}")
    if exponential_ok:
        verdict = f"exponential model describes the series: {summary}"
    else:
        verdict = (f"exponential model does NOT describe the series well ({'; '.join(reasons)}); "
                   f"fitted values for reference only: {summary}")
    return FitResult(y0, float(y_max), float(tau), y_max_err, tau_err, float(r_squared), float(rmse),
                     None if reduced_chi2 is None else float(reduced_chi2), n, n_max, runs, runs_p, aicc,
                     exponential_ok, verdict, reasons)


def collapse(N, Y, fit: FitResult):
    """Rescaled series for the collapse plot: ``(N / tau, (Y - Y_0)/(Y_max - Y_0))``."""
    N = np.asarray(N, dtype=np.float64)
    Y = np.asarray(Y, dtype=np.float64)
    return N / fit.tau, (Y - fit.y0) / (fit.y_max - fit.y0)


def inertial_scaling(h, h_b, v_b, d_mean=6e-3, g=9.8):
    """Inverse inertial number ``sqrt(g h^5) / (v_b h_b d_mean)`` (dimensionless;
    h, h_b, d_mean [m], v_b [m/s], g [m/s^2]) against which tau is plotted."""
    h = np.asarray(h, dtype=np.float64)
    return np.sqrt(g * h ** 5) / (np.asarray(v_b, dtype=np.float64) * np.asarray(h_b, dtype=np.float64) * d_mean)


# --------------------------------------------------------------------------- blade-frame velocity field

class BladeFrameField(NamedTuple):
    """Mean velocity field around the blade. ``velocity`` (nz, ny, 3) [m/s],
    lab frame, NaN where no window saw a particle; ``counts`` (nz, ny):
    particle samples per cell; ``windows`` (nz, ny): windows contributing."""
    z_edges: np.ndarray
    y_edges: np.ndarray
    velocity: np.ndarray
    counts: np.ndarray
    windows: np.ndarray


class BladeFrameVelocityField:
    """Accumulates the mean bed-particle velocity in the blade frame.

    Cells are ``cell`` [m] (default d_S = 4 mm) in z relative to the blade
    (wrapped to [-L_z/2, L_z/2), ``round(L_z/cell)`` cells tiling L_z) and in
    height above the wall top (0 to ``y_max``), spanning the full width.
    Samples are grouped in time windows ``window`` [s] long (from the first
    sample's time); within a window each cell's velocity is the mean over its
    particle samples (number-weighted), every sample binned relative to the
    blade position at that sample, which shifts the window to the moving
    blade. :meth:`result` averages the windows' cell means with equal
    weight (the open, possibly partial, last window included).
    Velocities stay in the lab frame.
    """

    def __init__(self, L_z, y_max, cell=4e-3, window=0.1, y_wall_top=0.0):
        if not (L_z > 0 and y_max > 0 and cell > 0 and window > 0):
            raise ValueError("L_z, y_max, cell and window must be positive")
        self.L_z, self.window, self.y_wall_top = float(L_z), float(window), float(y_wall_top)
        self.n_z = max(1, int(round(L_z / cell)))
        self.dz = self.L_z / self.n_z
        self.n_y = max(1, int(math.ceil(y_max / cell - 1e-9)))
        self.dy = float(cell)
        self.z_edges = -0.5 * self.L_z + self.dz * np.arange(self.n_z + 1)
        self.y_edges = self.dy * np.arange(self.n_y + 1)
        n_cells = self.n_z * self.n_y
        self._mean_sum = np.zeros((n_cells, 3))
        self._n_windows = np.zeros(n_cells, dtype=np.int64)
        self._counts = np.zeros(n_cells, dtype=np.int64)
        self._win_sum = np.zeros((n_cells, 3))
        self._win_count = np.zeros(n_cells, dtype=np.int64)
        self._t0 = None
        self._window_index = None

    def _close_window(self):
        seen = self._win_count > 0
        self._mean_sum[seen] += self._win_sum[seen] / self._win_count[seen, None]
        self._n_windows[seen] += 1
        self._win_sum[:] = 0.0
        self._win_count[:] = 0

    def add(self, position, velocity, kind, blade_z, t):
        """Add one snapshot: ``position`` (n,3) [m], ``velocity`` (n,3) [m/s],
        ``kind`` (n,), blade position ``blade_z`` [m] and time ``t`` [s]
        (non-decreasing)."""
        position = _as_positions(position)
        velocity = np.asarray(velocity, dtype=np.float64)
        if self._t0 is None:
            self._t0 = float(t)
        w = int(math.floor((t - self._t0) / self.window + 1e-9))
        if self._window_index is not None and w < self._window_index:
            raise ValueError(f"time went backwards: t = {t} falls before the current window")
        if self._window_index is not None and w != self._window_index:
            self._close_window()
        self._window_index = w
        keep = bed_mask(kind)
        z_rel = relative_to_blade(position[keep, 2], blade_z, self.L_z) + 0.5 * self.L_z
        iz = np.minimum((z_rel / self.dz).astype(np.int64), self.n_z - 1)
        height = position[keep, 1] - self.y_wall_top
        iy = np.floor(height / self.dy).astype(np.int64)
        inside = (iy >= 0) & (iy < self.n_y)
        cell = iz[inside] * self.n_y + iy[inside]
        v = velocity[keep][inside]
        n_cells = self.n_z * self.n_y
        for c in range(3):
            self._win_sum[:, c] += np.bincount(cell, weights=v[:, c], minlength=n_cells)
        added = np.bincount(cell, minlength=n_cells)
        self._win_count += added
        self._counts += added

    def result(self) -> BladeFrameField:
        """``(z_edges, y_edges, velocity (nz, ny, 3), counts (nz, ny), windows (nz, ny))``."""
        mean_sum, n_windows = self._mean_sum.copy(), self._n_windows.copy()
        seen = self._win_count > 0
        mean_sum[seen] += self._win_sum[seen] / self._win_count[seen, None]
        n_windows[seen] += 1
        with np.errstate(invalid="ignore", divide="ignore"):
            velocity = np.where(n_windows[:, None] > 0, mean_sum / np.maximum(n_windows, 1)[:, None], np.nan)
        shape = (self.n_z, self.n_y)
        return BladeFrameField(self.z_edges.copy(), self.y_edges.copy(), velocity.reshape(*shape, 3),
                               self._counts.reshape(shape).copy(), n_windows.reshape(shape))


# --------------------------------------------------------------------------- mean speed

def mean_speed(position, velocity, kind, blade_z, L_z, h, v_b, window_depths=3.1) -> float:
    """Mean ``|v| / v_b`` of the bed particles whose centre lies within a
    streamwise window ``window_depths * h`` [m] long centred on the blade
    (periodic), at all depths (number-weighted). NaN if the window is empty."""
    position = _as_positions(position)
    velocity = np.asarray(velocity, dtype=np.float64)
    keep = bed_mask(kind) & (np.abs(relative_to_blade(position[:, 2], blade_z, L_z)) <= 0.5 * window_depths * h)
    if not keep.any():
        return math.nan
    return float(np.mean(np.linalg.norm(velocity[keep], axis=1)) / v_b)


class MeanSpeedAccumulator:
    """Time average of :func:`mean_speed` over snapshots (e.g. one pass); each
    snapshot weighs the same."""

    def __init__(self, L_z, h, v_b, window_depths=3.1):
        self.L_z, self.h, self.v_b, self.window_depths = L_z, h, v_b, window_depths
        self._values = []

    def add(self, position, velocity, kind, blade_z):
        value = mean_speed(position, velocity, kind, blade_z, self.L_z, self.h, self.v_b, self.window_depths)
        if np.isfinite(value):
            self._values.append(value)

    @property
    def n_samples(self) -> int:
        return len(self._values)

    def value(self) -> float:
        return float(np.mean(self._values)) if self._values else math.nan


# --------------------------------------------------------------------------- trajectories

def select_tracers(position, kind, y_wall_top, h, band, z_window, blade_z, L_z, species) -> np.ndarray:
    """Indices of ``species`` ("small", "large" or its code) particles with
    ``band[0] <= (y - y_wall_top)/h <= band[1]`` and streamwise distance
    from the blade (periodic, positive ahead) in ``[z_window[0], z_window[1]]``
    [m]."""
    position = _as_positions(position)
    code = K.code(species)
    if code not in (K.SMALL, K.LARGE):
        raise ValueError(f"tracers are bed particles; got species {species!r}")
    y_rel = (position[:, 1] - y_wall_top) / h
    z_rel = relative_to_blade(position[:, 2], blade_z, L_z)
    chosen = ((np.asarray(kind) == code) & (y_rel >= band[0]) & (y_rel <= band[1])
              & (z_rel >= z_window[0]) & (z_rel <= z_window[1]))
    return np.nonzero(chosen)[0]


def trajectory_displacements(positions_over_time, idx, L_z, h_b):
    """Displacements from the first frame, normalised by the blade height.

    ``positions_over_time`` (T, n, 3) [m]; ``idx`` particle indices. z is
    unwrapped across the periodic boundary by taking each frame-to-frame
    move as the minimum image (valid while particles move less than L_z/2
    between frames). Returns ``((z - z0)/h_b, (y - y0)/h_b)``, each (T, len(idx)).
    """
    p = np.asarray(positions_over_time, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3:
        raise ValueError(f"positions_over_time must have shape (T, n, 3), got {p.shape}")
    p = p[:, np.asarray(idx, dtype=np.int64), :]
    step = np.diff(p[:, :, 2], axis=0)
    step -= L_z * np.round(step / L_z)
    dz = np.concatenate([np.zeros((1, p.shape[1])), np.cumsum(step, axis=0)])
    dy = p[:, :, 1] - p[0, :, 1]
    return dz / h_b, dy / h_b
