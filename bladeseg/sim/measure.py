"""What a run measures at each record (N = 0 and every pass end).

The blade region is excluded from ``Y_CM`` and the concentration profile. It
is detected from the free surface (:func:`bladeseg.analysis.surface_profile`
in bins ``d_S`` wide and columns ``d_S`` wide across the full width, then
:func:`bladeseg.analysis.detect_blade_region` with a threshold of half the
mean diameter); when the surface shows no clear bump (always at N = 0) it
falls back to the fixed window (:func:`bladeseg.analysis.fixed_window`:
``L_z/20`` behind, ``L_z/10`` ahead of the blade). ``region_method``
(``surface`` or ``fixed``), the window and the detector's note are recorded
with every row. Without a blade nothing is excluded (``region_method = none``).
"""
from __future__ import annotations

import math

import numpy as np

from bladeseg import analysis as A
from bladeseg import kinds as K
from bladeseg.io.metrics import check_row
from bladeseg.io.profiles import ProfileSeries
from bladeseg.sim.writer import PassRecord
from bladeseg.space import wrap_periodic

__all__ = ["CONCENTRATION_BIN", "DEPTH_TOLERANCE", "blade_z_of", "blade_region", "measure_record",
           "settled_bed_report", "profile_series"]

CONCENTRATION_BIN = 4e-3
"""Height of the c_L(y) slabs [m] (the study's 4 mm)."""
DEPTH_TOLERANCE = 0.05
"""Relative difference between measured and target depth above which a run warns."""


def blade_z_of(particles, L_z) -> float:
    """Streamwise centre of the blade [m] in ``[0, L_z)`` (NaN without a blade)."""
    blade = particles.kind == K.BLADE
    if not blade.any():
        return math.nan
    return float(wrap_periodic(particles.position[blade, 2], L_z)[0])


def blade_region(scene, particles, blade_z):
    """``(region or None, z_centres, surface_height)`` of the current state."""
    sc = scene
    z_c, height = A.surface_profile(particles.position, particles.radius, particles.kind, sc.L_z,
                                    sc.bed.d_small, sc.wall_top, L_x=sc.L_x)
    if not sc.has_blade:
        return None, z_c, height
    region = A.detect_blade_region(z_c, height, blade_z, sc.L_z, particle_diameter=sc.d_mean,
                                   fallback_behind=A.FIXED_BEHIND_FRACTION * sc.L_z,
                                   fallback_ahead=A.FIXED_AHEAD_FRACTION * sc.L_z)
    return region, z_c, height


def profile_bins(scene) -> int:
    """Number of c_L(y) slabs: from the wall top to the box top, plus one."""
    return int(math.ceil((scene.ly - scene.wall_top) / CONCENTRATION_BIN)) + 1


def profile_series(scene) -> ProfileSeries:
    """An empty :class:`ProfileSeries` on this scene's bins."""
    n_z = max(1, int(round(scene.L_z / scene.bed.d_small)))
    return ProfileSeries(profile_bins(scene), CONCENTRATION_BIN, n_z, scene.L_z)


def settled_bed_report(scene, engine) -> dict:
    """Measured depth and packing fraction of the settled bed, outside the
    fixed blade window: ``measured_depth``, ``target_depth``,
    ``depth_relative_error``, ``packing_fraction``."""
    sc = scene
    p = engine.particles()
    blade_z = blade_z_of(p, sc.L_z)
    exclude = A.fixed_window(blade_z, sc.L_z) if sc.has_blade else None
    bed = A.measure_settled_bed(p.position, p.radius, p.kind, sc.wall_top, sc.L_x, sc.L_z, exclude=exclude)
    return {"measured_depth": bed.depth, "target_depth": sc.h, "depth_relative_error": bed.depth / sc.h - 1.0,
            "packing_fraction": bed.packing_fraction}


def measure_record(scene, engine, pass_number: int, blade_start_step: int, wall_seconds: float,
                   steps: int) -> PassRecord:
    """Measure the engine's state as the record of ``pass_number``."""
    sc, e = scene, engine
    p = e.particles()
    blade_z = blade_z_of(p, sc.L_z)
    region, z_c, height = blade_region(sc, p, blade_z)
    mask = region.outside(p.position) if region is not None else None
    seg = A.segregation_index(p.position, p.radius, p.kind, sc.wall_top, mask)
    y_c, c_l, solid = A.concentration_profile(p.position, p.radius, p.kind, sc.wall_top, CONCENTRATION_BIN, mask)
    level = A.undisturbed_level(height)
    overlap = e.max_overlap()
    rate = e.n * steps / wall_seconds if wall_seconds > 0 and steps > 0 else math.nan
    row = check_row({
        "pass": pass_number, "step": e.step_count, "time": e.time,
        "blade_time": (e.step_count - blade_start_step) * e.dt, "blade_z": blade_z,
        "segregation_index": seg.segregation_index, "y_large": seg.y_large, "y_small": seg.y_small,
        "y_cm": seg.y_cm, "large_fraction": seg.large_fraction, "n_large": seg.n_large, "n_small": seg.n_small,
        "region_method": region.method if region else "none",
        "region_z_min": region.z_min if region else math.nan,
        "region_z_max": region.z_max if region else math.nan,
        "region_length": region.length if region else 0.0,
        "surface_level": level, "bump_height": float(np.max(height) - level),
        "kinetic_energy": e.kinetic_energy(), "max_overlap": overlap,
        "max_overlap_over_d_small": overlap / sc.bed.d_small,
        "wall_seconds": float(wall_seconds), "particle_steps_per_second": rate,
        "region_note": region.note if region else "",
    })
    n_y = profile_bins(sc)
    c_pad = np.full(n_y, np.nan)
    s_pad = np.zeros(n_y)
    k = min(n_y, len(c_l))
    c_pad[:k], s_pad[:k] = c_l[:k], solid[:k]
    profile = {"pass": pass_number, "c_large": c_pad, "solid_volume": s_pad, "surface_height": height,
               "z_centres": z_c, "blade_z": blade_z, "region_z_min": row["region_z_min"],
               "region_z_max": row["region_z_max"]}
    return PassRecord(pass_number, p, row, profile)
