"""Scene description for the subsurface-blade segregation study.

A :class:`Scene` is a frozen, plain-data description of one simulation: the bed,
the domain, the bottom wall, the blade, the contact model, numerics, which
physical effects are on, how the bed is prepared and how long the run is. Every
length is in metres, every time in seconds, masses in kg, energies in J.
Quantities that follow from the parameters (``h``, ``h_b``, ``L_x``, ``L_z``,
``dt``, ``steps_per_pass``, particle counts, ...) are properties of
:class:`Scene` and are computed there only, so the engine, the analysis and
the command line agree on them.

Coordinates (see the spec, section 1): ``x`` spanwise (periodic, ``L_x``),
``y`` vertical (gravity along ``-y``, bounded), ``z`` streamwise (periodic,
``L_z``); the blade moves in ``+z``. The bottom wall is one layer of frozen
spheres with centres at ``y = d_w/2``, so its top is at ``y = wall_top = d_w``;
all heights in bladeseg are measured from ``wall_top``.

Scenes come from presets (:func:`preset`), from TOML files
(:meth:`Scene.from_toml`) and from command-line overrides
(:meth:`Scene.with_overrides`). The builder (:mod:`bladeseg.build`, whose
names are re-exported here) turns a scene into the initial particles
(:func:`build_particles`, deterministic from ``scene.seed``) and its box
(:func:`build_box`); :func:`bladeseg.build.engine_inputs.engine_inputs` turns
it into what the engine takes (contact model, effects, gravity, ...).

Modules: :mod:`~bladeseg.config.params` (declared parameters and their
checks), :mod:`~bladeseg.config.sections` (the parameter groups),
:mod:`~bladeseg.config.scene` (Scene and its derived quantities),
:mod:`~bladeseg.config.checks` (validation),
:mod:`~bladeseg.config.tomlio` (dicts, TOML, overrides),
:mod:`~bladeseg.config.presets` (named scenes).

This package needs numpy only; it never imports Taichi.
"""
from __future__ import annotations

from bladeseg.backends import ARCHES, PRECISIONS
from bladeseg.build import (
    BUILDER_VERSION, BedGrid, BladeLayout, ParticleCounts, WallLattice, bed_grid, blade_layout, build_box,
    build_particles, estimate_cost, estimate_counts, settle_cache_key, wall_lattice)
from bladeseg.config.checks import MIN_LENGTH_OVER_H
from bladeseg.config.presets import PRESETS, STUDY_CASES, demo, list_presets, preset, preset_description, tiny
from bladeseg.config.scene import Scene
from bladeseg.config.sections import (
    GRAVITY, KINEMATIC_MASSES, MAX_PACKING_FRACTION, MIN_STEPS_PER_CONTACT, SECTIONS, START_MODES,
    TANGENTIAL_RATIO, WALL_LATTICES, BedSpec, BladeSpec, ContactSpec, DomainSpec, EffectsSpec,
    NumericsSpec, PreparationSpec, RecordSpec, RunSpec, SleepSpec, WallSpec, damping_rate, stiffness_per_mass)
from bladeseg.config.tomlio import TOP_LEVEL_KEYS, VALID_KEYS

__all__ = [
    "BedSpec", "DomainSpec", "WallSpec", "BladeSpec", "ContactSpec",
    "NumericsSpec", "EffectsSpec", "PreparationSpec", "RecordSpec", "RunSpec", "SleepSpec", "Scene",
    "ParticleCounts", "WallLattice", "BladeLayout", "BedGrid",
    "wall_lattice", "blade_layout", "bed_grid", "estimate_counts", "estimate_cost",
    "build_particles", "build_box", "settle_cache_key",
    "PRESETS", "preset", "list_presets", "preset_description",
    "ARCHES", "PRECISIONS", "SECTIONS", "TOP_LEVEL_KEYS", "VALID_KEYS", "TANGENTIAL_RATIO",
    "damping_rate", "stiffness_per_mass", "BUILDER_VERSION", "MIN_LENGTH_OVER_H", "STUDY_CASES",
    "demo", "tiny", "GRAVITY", "KINEMATIC_MASSES", "MAX_PACKING_FRACTION", "MIN_STEPS_PER_CONTACT",
    "START_MODES", "WALL_LATTICES",
]
