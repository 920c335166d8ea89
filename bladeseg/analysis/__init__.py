"""Measurements of section 3 of the spec, as pure functions on numpy arrays
(no Taichi: they run on snapshots, anywhere), one module per concept:

* :mod:`~bladeseg.analysis.selection`: the conventions, bed selection, distance to the blade;
* :mod:`~bladeseg.analysis.bed`: segregation index, concentration and solid-fraction
  profiles, settled depth, packing fraction, the large-rich top layer;
* :mod:`~bladeseg.analysis.surface`: free-surface profile, undisturbed level, bump,
  the blade region (detected or the fixed window);
* :mod:`~bladeseg.analysis.fit`: the exponential model, its fit and verdict, collapse,
  inertial scaling;
* :mod:`~bladeseg.analysis.flow`: blade-frame velocity field, mean speed, tracers,
  trajectories.

Every name is also available here, as ``bladeseg.analysis.<name>``.
"""
from bladeseg.analysis.selection import as_positions, bed_mask, relative_to_blade, wrap_periodic
from bladeseg.analysis.bed import (
    FOUR_THIRDS_PI, SegregationResult, SettledBed, bulk_solid_fraction, concentration_profile, radial_concentration,
    measure_settled_bed, packing_fraction, segregation_index, settled_depth, solid_fraction_profile,
    sphere_volume, streamwise_layer_thickness)
from bladeseg.analysis.surface import (
    FIXED_AHEAD_FRACTION, FIXED_BEHIND_FRACTION, BladeRegion, blade_frame_grid, blade_frame_profile, blade_window,
    blade_bump, bump_peak, bump_profile, detect_blade_region, dominant_wavelength, fixed_blade_region, fixed_window,
    outside_length, surface_profile, undisturbed_level)
from bladeseg.analysis.fit import (
    AICC_MARGIN_LINEAR, AICC_MARGIN_TWO_TIMESCALE, CHI2_ALPHA, MAX_RELATIVE_ERROR, MIN_POINTS,
    RUNS_TEST_ALPHA, FitResult, collapse, exponential_model, fit_exponential, inertial_scaling, runs_test)
from bladeseg.analysis.flow import (
    BladeFrameField, BladeFrameVelocityField, MeanSpeedAccumulator, band_tracers, mean_speed, select_tracers,
    trajectory_displacements, unwrap_periodic)

__all__ = [
    "as_positions", "bed_mask", "relative_to_blade", "wrap_periodic",
    "FOUR_THIRDS_PI", "SegregationResult", "SettledBed", "bulk_solid_fraction", "concentration_profile",
    "radial_concentration",
    "measure_settled_bed", "packing_fraction", "segregation_index", "settled_depth", "solid_fraction_profile",
    "sphere_volume", "streamwise_layer_thickness",
    "FIXED_AHEAD_FRACTION", "FIXED_BEHIND_FRACTION", "BladeRegion", "blade_frame_grid", "blade_frame_profile",
    "blade_window", "blade_bump", "bump_peak", "bump_profile", "detect_blade_region", "dominant_wavelength",
    "fixed_blade_region", "fixed_window", "outside_length", "surface_profile", "undisturbed_level",
    "AICC_MARGIN_LINEAR", "AICC_MARGIN_TWO_TIMESCALE", "CHI2_ALPHA", "MAX_RELATIVE_ERROR", "MIN_POINTS",
    "RUNS_TEST_ALPHA", "FitResult", "collapse", "exponential_model", "fit_exponential", "inertial_scaling",
    "runs_test",
    "BladeFrameField", "BladeFrameVelocityField", "MeanSpeedAccumulator", "band_tracers", "mean_speed",
    "select_tracers", "trajectory_displacements", "unwrap_periodic",
]
