"""Scene description and builder for the subsurface-blade segregation study.

A :class:`Scene` is a frozen, plain-data description of one simulation: the bed,
the domain, the bottom wall, the blade, the contact model, numerics, which
physical effects are on, how the bed is prepared and how long the run is. Every
length is in metres, every time in seconds, masses in kg, energies in J.
Quantities that follow from the parameters (``h``, ``h_b``, ``L_x``, ``L_z``,
``dt``, particle counts, ...) are properties of :class:`Scene` and are computed
there only, so the engine, the analysis and the command line agree on them.

Coordinates (see the spec, section 1): ``x`` spanwise (periodic, ``L_x``),
``y`` vertical (gravity along ``-y``, bounded), ``z`` streamwise (periodic,
``L_z``); the blade moves in ``+z``. The bottom wall is one layer of frozen
spheres with centres at ``y = d_w/2``, so its top is at ``y = wall_top = d_w``;
all heights in bladeseg are measured from ``wall_top``.

Scenes come from presets (:func:`preset`), from TOML files
(:meth:`Scene.from_toml`) and from command-line overrides
(:meth:`Scene.with_overrides`). :func:`build_particles` turns a scene into the
initial :class:`~bladeseg.particles.ParticleArrays` (deterministic from
``scene.seed``) and :func:`build_box` gives its :class:`~bladeseg.particles.Box`.

This module needs numpy only; it never imports Taichi.
"""
from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import numbers
import re
import sys
import typing
import warnings
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Callable, Iterable, Mapping, Optional, Union

import numpy as np

from bladeseg import kinds as K
from bladeseg.particles import Box, ParticleArrays

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python < 3.11 only
    import tomli as tomllib

__all__ = [
    "GRAVITY", "BedSpec", "DomainSpec", "WallSpec", "BladeSpec", "ContactSpec",
    "NumericsSpec", "EffectsSpec", "PreparationSpec", "RunSpec", "Scene",
    "ParticleCounts", "WallLattice", "BladeLayout", "BedGrid",
    "wall_lattice", "blade_layout", "bed_grid", "estimate_counts", "estimate_cost",
    "build_particles", "build_box", "settle_cache_key",
    "PRESETS", "preset", "list_presets", "preset_description",
]

GRAVITY = 9.8
"""Gravitational acceleration [m/s^2], the study's value (along ``-y``)."""

# Choices. ARCHES mirrors bladeseg.runtime.ARCHES (not imported: that module
# imports Taichi, and this one must stay cheap to import).
PRECISIONS = ("f64", "f32")
ARCHES = ("cpu", "cuda", "vulkan", "metal", "gpu")
START_MODES = ("time", "rest")
KINEMATIC_MASSES = ("infinite", "sphere")
WALL_LATTICES = ("triangular", "square")

# Clearance between neighbouring insertion-grid cells, as a fraction of the
# largest bed diameter. Small, so that two grid cells still fit across the
# narrowest legal width (2 x (d_max + skin)) whenever skin >= this gap.
GRID_GAP_FRACTION = 0.02
# Each bed particle is jittered inside its cell by at most this fraction of its
# free space, so it never touches the cell faces (and so no neighbour).
GRID_JITTER_FRACTION = 0.9
# Bumped whenever the placement algorithm changes, so cached settled beds
# built by an older builder are not reused.
BUILDER_VERSION = 2
# Below this L_z/h the disturbed zone ahead of the blade may reach the one
# behind it through the periodic boundary (the study uses 9.5 h and 6.5 h).
MIN_LENGTH_OVER_H = 5.0
# The densest packing of equal spheres, pi/(3 sqrt 2).
MAX_PACKING_FRACTION = math.pi / (3.0 * math.sqrt(2.0))
# The spec's relative floating-point slack for "exactly at the limit" inputs.
_REL_TOL = 1e-9


def _param(default, unit: str, doc: str):
    """A dataclass field carrying its unit and a one-line description (written
    as comments into TOML files)."""
    return field(default=default, metadata={"unit": unit, "doc": doc})


# --------------------------------------------------------------------------
# Parameter groups (one TOML table each)
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class BedSpec:
    """The granular bed: two species of glass-like spheres."""
    depth_over_dL: float = _param(5.7, "-", "target bed depth h in units of d_large")
    d_large: float = _param(8e-3, "m", "nominal diameter of the large species")
    d_small: float = _param(4e-3, "m", "nominal diameter of the small species")
    large_fraction: float = _param(0.5, "-", "c_L, volume fraction of large particles in the bed")
    polydispersity: float = _param(0.1, "-", "p: diameters uniform in [(1-p) d, (1+p) d]")
    density: float = _param(2500.0, "kg/m^3", "particle material density (glass)")
    packing_fraction: float = _param(0.62, "-", "phi, turns h into a solid volume phi*L_x*L_z*h")


@dataclass(frozen=True)
class DomainSpec:
    """Periodic box size; the box height follows from the initial grid."""
    width_over_dL: float = _param(6.0, "-", "spanwise period L_x in units of d_large")
    length_over_h: float = _param(9.5, "-", "streamwise period L_z in units of h")
    headroom: float = _param(0.02, "m", "free height above the top of the initial grid")


@dataclass(frozen=True)
class WallSpec:
    """The rough bottom: one layer of frozen spheres."""
    diameter: float = _param(2.2e-3, "m", "wall sphere diameter d_w")
    lattice: str = _param("triangular", "-", "wall lattice: triangular or square")


@dataclass(frozen=True)
class BladeSpec:
    """The kinematic blade: a one-sphere-thick vertical wall spanning the width."""
    height_ratio: float = _param(2.5, "-", "h/h_b, bed depth over blade height")
    speed: float = _param(0.1, "m/s", "blade speed v_b along +z")
    diameter: float = _param(2.2e-3, "m", "blade sphere diameter")
    enabled: bool = _param(True, "-", "build the blade (effects.blade must be on too)")


@dataclass(frozen=True)
class ContactSpec:
    """Linear spring-dashpot contact with Coulomb-capped tangential history.

    Stiffness and damping follow from a contact time and a restitution, so every
    pair has the same ``t_c`` and ``epsilon`` (spec, section 2)."""
    contact_time: float = _param(0.5e-3, "s", "t_c, duration of a binary collision")
    restitution: float = _param(0.8, "-", "epsilon, normal coefficient of restitution")
    friction: float = _param(0.4, "-", "mu, Coulomb friction coefficient (all contacts)")
    normal_clamp: bool = _param(False, "-", "clamp the normal force at zero (not the study's model)")
    kinematic_mass: str = _param("infinite", "-", "m_eff of wall/blade spheres: infinite or sphere")

    @property
    def gamma_n(self) -> float:
        """Normal damping rate ``-ln(epsilon)/t_c`` [1/s]."""
        return -math.log(self.restitution) / self.contact_time

    @property
    def gamma_t(self) -> float:
        """Tangential damping rate ``2/7 gamma_n`` [1/s]."""
        return 2.0 / 7.0 * self.gamma_n

    @property
    def kn_per_meff(self) -> float:
        """``k_n / m_eff = (pi/t_c)^2 + gamma_n^2`` [1/s^2]; multiply by a pair's m_eff."""
        return (math.pi / self.contact_time) ** 2 + self.gamma_n ** 2

    @property
    def kt_per_meff(self) -> float:
        """``k_t / m_eff = 2/7 k_n / m_eff`` [1/s^2]."""
        return 2.0 / 7.0 * self.kn_per_meff


@dataclass(frozen=True)
class NumericsSpec:
    """How the equations are integrated, and where."""
    tc_over_dt: float = _param(50.0, "-", "time steps per contact time, dt = t_c/tc_over_dt (>= 5)")
    precision: str = _param("f64", "-", "f64, or f32 (positions stay f64)")
    arch: str = _param("cpu", "-", "Taichi backend: cpu, cuda, vulkan, metal or gpu")
    threads: Optional[int] = _param(None, "-", "CPU threads (unset: Taichi's default)")
    skin: float = _param(0.4e-3, "m", "Verlet skin added to the contact cutoff (default 0.1 d_small)")


@dataclass(frozen=True)
class EffectsSpec:
    """Which physics is simulated; an effect that is off costs nothing at run time."""
    gravity: bool = _param(True, "-", "gravity g = 9.8 m/s^2 along -y")
    friction: bool = _param(True, "-", "tangential force with contact history")
    rotation: bool = _param(True, "-", "integrate angular velocities (torques)")
    wall: bool = _param(True, "-", "build the bottom wall of frozen spheres")
    blade: bool = _param(True, "-", "build and move the blade (blade.enabled too)")
    polydispersity: bool = _param(True, "-", "draw diameters in [(1-p) d, (1+p) d]; off: exactly d")


@dataclass(frozen=True)
class PreparationSpec:
    """How the bed settles before the blade starts (spec, section 1, Preparation).

    ``start = "time"``: the blade starts at ``blade_start_time`` (3 s, the study).
    ``start = "rest"`` (faster, documented option): the blade starts as soon as
    the bed is at rest: once ``t >= Scene.rest_check_after`` (twice the free-fall
    time of the initial grid, so the motionless grid at ``t = 0`` does not count)
    and the mean kinetic energy (translational + rotational) per bed particle is
    below ``rest_kinetic_energy`` in units of ``m_mean g d_mean`` (the energy to
    lift a mean particle by one mean diameter; ``Scene.rest_kinetic_energy_joules``
    gives it in J). It starts at ``max_settle_time`` at the latest.
    """
    start: str = _param("time", "-", "time: start at blade_start_time; rest: kinetic-energy criterion")
    blade_start_time: float = _param(3.0, "s", "when the blade starts (start = time)")
    rest_kinetic_energy: float = _param(1e-4, "-", "rest threshold, mean KE per bed particle / (m_mean g d_mean)")
    max_settle_time: float = _param(5.0, "s", "latest blade start (start = rest)")


@dataclass(frozen=True)
class RunSpec:
    """How long the blade runs and what is written on the way."""
    passes: int = _param(10, "-", "number of blade passes to run")
    checkpoint_every_passes: int = _param(1, "-", "checkpoint after every this many passes (0: never)")
    checkpoint_every_minutes: float = _param(10.0, "min", "and every this many wall-clock minutes (0: never)")
    frames_every: Optional[float] = _param(None, "s", "simulated time between frames (unset: no frames)")
    snapshot_every_passes: int = _param(1, "-", "write snapshots every this many passes (0: only N = 0 and the last)")


SECTIONS: dict[str, type] = {
    "bed": BedSpec, "domain": DomainSpec, "wall": WallSpec, "blade": BladeSpec,
    "contact": ContactSpec, "numerics": NumericsSpec, "effects": EffectsSpec,
    "preparation": PreparationSpec, "run": RunSpec,
}
TOP_LEVEL_KEYS = ("name", "seed")
VALID_KEYS: tuple[str, ...] = TOP_LEVEL_KEYS + tuple(
    f"{section}.{f.name}" for section, cls in SECTIONS.items() for f in fields(cls))
_NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]*$")


# --------------------------------------------------------------------------
# Scene
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class Scene:
    """One simulation, fully described. The defaults are the study's reference
    case ``h5.7-r2.5`` (h = 5.7 d_L, h/h_b = 2.5, L_x = 6 d_L, L_z = 9.5 h,
    t_c = 0.5 ms, dt = t_c/50).

    ``name`` must be usable as a folder name (letters, digits, ``. _ + -``);
    ``seed`` (a non-negative integer) fixes every random draw of the builder.
    """
    name: str = "scene"
    seed: int = 0
    bed: BedSpec = field(default_factory=BedSpec)
    domain: DomainSpec = field(default_factory=DomainSpec)
    wall: WallSpec = field(default_factory=WallSpec)
    blade: BladeSpec = field(default_factory=BladeSpec)
    contact: ContactSpec = field(default_factory=ContactSpec)
    numerics: NumericsSpec = field(default_factory=NumericsSpec)
    effects: EffectsSpec = field(default_factory=EffectsSpec)
    preparation: PreparationSpec = field(default_factory=PreparationSpec)
    run: RunSpec = field(default_factory=RunSpec)

    # ---- geometry [m] ----
    @property
    def h(self) -> float:
        """Target bed depth [m] (the settled depth is measured, not imposed)."""
        return self.bed.depth_over_dL * self.bed.d_large

    @property
    def h_b(self) -> float:
        """Blade height [m], from the wall top to the top of the blade."""
        return self.h / self.blade.height_ratio

    @property
    def L_x(self) -> float:
        """Spanwise period [m]."""
        return self.domain.width_over_dL * self.bed.d_large

    @property
    def L_z(self) -> float:
        """Streamwise period [m]; one blade pass travels this far."""
        return self.domain.length_over_h * self.h

    @property
    def wall_top(self) -> float:
        """Height of the top of the wall spheres [m], the origin of all heights.
        Defined even with the wall effect off (the engine's floor, if any, belongs there)."""
        return self.wall.diameter

    @property
    def blade_top(self) -> float:
        """Height of the top of the blade's top sphere [m]: ``wall_top + h_b``."""
        return self.wall_top + self.h_b

    @property
    def blade_z0(self) -> float:
        """Streamwise centre of the blade at rest [m]: half a blade sphere, so the
        blade occupies ``0 <= z <= blade.diameter``: it stands "at z = 0"."""
        return 0.5 * self.blade.diameter

    @property
    def has_wall(self) -> bool:
        return bool(self.effects.wall)

    @property
    def has_blade(self) -> bool:
        """The blade exists only if both ``blade.enabled`` and ``effects.blade``."""
        return bool(self.blade.enabled and self.effects.blade)

    @property
    def gravity(self) -> float:
        """Gravitational acceleration magnitude [m/s^2] (0 with the effect off)."""
        return GRAVITY if self.effects.gravity else 0.0

    # ---- sizes ----
    @property
    def polydispersity_effective(self) -> float:
        """The half-width p actually used (0 with the polydispersity effect off)."""
        return self.bed.polydispersity if self.effects.polydispersity else 0.0

    @property
    def d_mean(self) -> float:
        """Mean diameter ``c_L d_L + (1 - c_L) d_S`` [m] (6 mm in the study),
        used in the inertial scaling and the rest criterion."""
        c = self.bed.large_fraction
        return c * self.bed.d_large + (1.0 - c) * self.bed.d_small

    @property
    def d_max(self) -> float:
        """Largest bed diameter that can be drawn [m]."""
        return (1.0 + self.polydispersity_effective) * self.bed.d_large

    @property
    def d_min(self) -> float:
        """Smallest bed diameter that can be drawn [m]."""
        return (1.0 - self.polydispersity_effective) * self.bed.d_small

    @property
    def largest_diameter(self) -> float:
        """Largest diameter of any sphere in the scene [m] (bed, wall, blade)."""
        d = self.d_max
        if self.has_wall:
            d = max(d, self.wall.diameter)
        if self.has_blade:
            d = max(d, self.blade.diameter)
        return d

    @property
    def cutoff(self) -> float:
        """Neighbour-search cutoff [m]: the largest contact distance plus the skin."""
        return self.largest_diameter + self.numerics.skin

    @property
    def min_width(self) -> float:
        """Narrowest legal ``L_x`` [m]: the engine needs two cells of ``cutoff``."""
        return 2.0 * self.cutoff

    # ---- bed volume and counts ----
    def sphere_mass(self, diameter: float) -> float:
        """Mass [kg] of one sphere of ``diameter`` [m] at the bed density."""
        return self.bed.density * math.pi / 6.0 * diameter ** 3

    def _mean_cube(self, d: float) -> float:
        # E[d^3] for d uniform in [(1-p) d, (1+p) d] is d^3 (1 + p^2).
        p = self.polydispersity_effective
        return d ** 3 * (1.0 + p * p)

    @property
    def mean_volume_large(self) -> float:
        """Mean volume of one large particle [m^3], ``pi/6 E[d^3]``."""
        return math.pi / 6.0 * self._mean_cube(self.bed.d_large)

    @property
    def mean_volume_small(self) -> float:
        """Mean volume of one small particle [m^3]."""
        return math.pi / 6.0 * self._mean_cube(self.bed.d_small)

    @property
    def bed_solid_volume(self) -> float:
        """Target solid volume of the bed ``phi L_x L_z h`` [m^3]."""
        return self.bed.packing_fraction * self.L_x * self.L_z * self.h

    @property
    def n_large(self) -> int:
        """Exact number of large particles: ``c_L V / E[V_L]``, rounded half up."""
        return _round_half_up(self.bed.large_fraction * self.bed_solid_volume / self.mean_volume_large)

    @property
    def n_small(self) -> int:
        """Exact number of small particles: ``(1 - c_L) V / E[V_S]``, rounded half up."""
        return _round_half_up((1.0 - self.bed.large_fraction) * self.bed_solid_volume
                              / self.mean_volume_small)

    @property
    def n_bed(self) -> int:
        return self.n_large + self.n_small

    @property
    def mean_particle_mass(self) -> float:
        """Mean mass of a bed particle [kg]."""
        n = self.n_bed
        if n == 0:
            return 0.0
        volume = self.n_large * self.mean_volume_large + self.n_small * self.mean_volume_small
        return self.bed.density * volume / n

    # ---- time ----
    @property
    def dt(self) -> float:
        """Time step [s]: ``t_c / tc_over_dt``."""
        return self.contact.contact_time / self.numerics.tc_over_dt

    @property
    def pass_time(self) -> float:
        """Duration of one blade pass [s]: ``L_z / v_b``."""
        return self.L_z / self.blade.speed

    @property
    def steps_per_pass(self) -> int:
        """Time steps per pass (rounded up; the engine counts passes from the
        blade's travelled distance, which it computes from the step count)."""
        return int(math.ceil(self.pass_time / self.dt * (1.0 - 1e-12)))

    @property
    def ly(self) -> float:
        """Box height [m]: ``headroom`` above the highest sphere of the initial
        state (the top of the top grid layer, the blade top or the wall top)."""
        top = max(bed_grid(self).top, self.blade_top if self.has_blade else 0.0,
                  self.wall_top if self.has_wall else 0.0)
        return top + self.domain.headroom

    @property
    def free_fall_time(self) -> float:
        """Time [s] for the top of the initial grid to fall freely to the wall top
        (0 without gravity)."""
        g = self.gravity
        if g <= 0.0:
            return 0.0
        return math.sqrt(2.0 * max(bed_grid(self).top - self.wall_top, 0.0) / g)

    @property
    def rest_check_after(self) -> float:
        """Earliest time [s] at which the rest criterion is checked: twice the
        free-fall time, so the motionless grid at t = 0 is not mistaken for rest."""
        return 2.0 * self.free_fall_time

    @property
    def rest_kinetic_energy_joules(self) -> float:
        """The rest threshold as kinetic energy per bed particle [J]."""
        return self.preparation.rest_kinetic_energy * self.mean_particle_mass * GRAVITY * self.d_mean

    @property
    def inertial_scaling(self) -> float:
        """``sqrt(g h^5) / (v_b h_b d_mean)`` (dimensionless), the study's
        inverse-inertial-number scale for the number of passes tau."""
        return math.sqrt(GRAVITY * self.h ** 5) / (self.blade.speed * self.h_b * self.d_mean)

    # ---- validation ----
    def validate(self) -> "Scene":
        """Check the scene; raise ``ValueError`` listing every problem (each
        message starts with the dotted key to change), warn (``UserWarning``)
        about legal but doubtful choices. Returns ``self``."""
        errors = _field_errors(self)
        if errors:
            raise ValueError(_error_text(self, errors))
        errors, notes = _consistency_errors(self)
        if errors:
            raise ValueError(_error_text(self, errors))
        for note in notes:
            warnings.warn(f"scene {self.name!r}: {note}", UserWarning, stacklevel=2)
        return self

    # ---- dict / TOML ----
    def to_dict(self) -> dict:
        """Nested plain dict (TOML layout); unset optional fields are left out."""
        out: dict = {"name": self.name, "seed": self.seed}
        for section in SECTIONS:
            spec = getattr(self, section)
            out[section] = {f.name: getattr(spec, f.name) for f in fields(spec)
                            if getattr(spec, f.name) is not None}
        return out

    @classmethod
    def from_dict(cls, data: Mapping, validate: bool = True) -> "Scene":
        """Scene from a nested dict; missing keys take the defaults (the study's
        reference case). Unknown keys and wrong types raise ``ValueError``."""
        if not isinstance(data, Mapping):
            raise ValueError(f"a scene must be a table/dict, got {type(data).__name__}")
        for key in data:
            if key not in TOP_LEVEL_KEYS and key not in SECTIONS:
                raise ValueError(_unknown_key_message(str(key)))
        hints = typing.get_type_hints(cls)
        top = {key: _coerce(key, data[key], hints[key]) for key in TOP_LEVEL_KEYS if key in data}
        specs = {}
        for section, spec_cls in SECTIONS.items():
            table = data.get(section, {})
            if not isinstance(table, Mapping):
                raise ValueError(f"{section} must be a table of keys (e.g. {section}.{fields(spec_cls)[0].name}), "
                                 f"got {table!r}")
            spec_hints = typing.get_type_hints(spec_cls)
            known = {f.name for f in fields(spec_cls)}
            kwargs = {}
            for key, value in table.items():
                if key not in known:
                    raise ValueError(_unknown_key_message(f"{section}.{key}"))
                kwargs[key] = _coerce(f"{section}.{key}", value, spec_hints[key])
            specs[section] = spec_cls(**kwargs)
        scene = cls(**top, **specs)
        return scene.validate() if validate else scene

    def to_toml_string(self) -> str:
        """The resolved scene as TOML text (every field; unset ones as comments)."""
        lines = ["# bladeseg scene, resolved: every parameter is written. SI units.",
                 f"name = {_toml_scalar(self.name)}",
                 f"seed = {_toml_scalar(self.seed)}"]
        for section in SECTIONS:
            spec = getattr(self, section)
            lines += ["", f"[{section}]"]
            rows = []
            for f in fields(spec):
                value = getattr(spec, f.name)
                unit = f.metadata.get("unit", "-")
                note = f.metadata.get("doc", "")
                comment = f"# [{unit}] {note}" if unit != "-" else f"# {note}"
                if value is None:
                    rows.append((f"# {f.name} = <unset>", comment))
                else:
                    rows.append((f"{f.name} = {_toml_scalar(value)}", comment))
            width = max(len(r[0]) for r in rows)
            lines += [f"{a.ljust(width)}  {b}" for a, b in rows]
        return "\n".join(lines) + "\n"

    def to_toml(self, path: Union[str, Path]) -> Path:
        """Write the resolved scene to ``path`` as TOML; returns the path."""
        path = Path(path)
        path.write_text(self.to_toml_string(), encoding="utf-8")
        return path

    @classmethod
    def from_toml_string(cls, text: str, validate: bool = True) -> "Scene":
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"not valid TOML: {exc}") from None
        return cls.from_dict(data, validate=validate)

    @classmethod
    def from_toml(cls, path: Union[str, Path], validate: bool = True) -> "Scene":
        """Read a scene from a TOML file (layout of :meth:`to_toml`)."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: not valid TOML: {exc}") from None
        return cls.from_dict(data, validate=validate)

    def with_overrides(self, assignments: Union[Iterable[str], Mapping[str, object]]) -> "Scene":
        """A new scene with ``key=value`` overrides applied (the CLI's ``--set``).

        Keys are dotted (``blade.height_ratio``, ``seed``); values are parsed as
        TOML scalars (``5``, ``2.5e-3``, ``true``, ``"f32"``); a value that is
        not valid TOML is taken as a bare string (``numerics.precision=f32``),
        and ``none`` unsets an optional field. A mapping of key to value (already
        parsed) is accepted too. The result is validated."""
        data = self.to_dict()
        if isinstance(assignments, Mapping):
            items = list(assignments.items())
        else:
            items = []
            for text in assignments:
                if "=" not in text:
                    raise ValueError(f"override {text!r} is not key=value (e.g. blade.height_ratio=5)")
                key, raw = text.split("=", 1)
                items.append((key.strip(), _parse_scalar(raw.strip())))
        for key, value in items:
            parts = key.split(".")
            if len(parts) == 1 and key in TOP_LEVEL_KEYS:
                data[key] = value
            elif len(parts) == 1 and key in SECTIONS:
                raise ValueError(f"{key!r} is a section; set one of its keys, e.g. "
                                 f"{key}.{fields(SECTIONS[key])[0].name}=...")
            elif (len(parts) == 2 and parts[0] in SECTIONS
                  and parts[1] in {f.name for f in fields(SECTIONS[parts[0]])}):
                data[parts[0]][parts[1]] = value
            else:
                raise ValueError(_unknown_key_message(key))
        return Scene.from_dict(data)

    def summary(self) -> str:
        """One line: geometry, counts, time step and cost."""
        c = estimate_counts(self)
        return (f"{self.name}: h={self.h * 1e3:.1f} mm (h/d_L={self.bed.depth_over_dL:g}), "
                f"h/h_b={self.blade.height_ratio:g}, L_x={self.L_x * 1e3:.1f} mm, L_z={self.L_z * 1e3:.1f} mm; "
                f"{c.large} large + {c.small} small + {c.wall} wall + {c.blade} blade = {c.total}; "
                f"dt={self.dt:.3g} s, {self.steps_per_pass} steps/pass, "
                f"{estimate_cost(self):.3g} particle-steps/pass")


# --------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------

def _field_errors(scene: Scene) -> list[str]:
    """Per-field checks: types, signs, ranges, choices."""
    errors: list[str] = []

    def check_type(key, value, hint):
        try:
            _coerce(key, value, hint)
            return True
        except ValueError as exc:
            errors.append(str(exc))
            return False

    hints = typing.get_type_hints(Scene)
    ok = {}
    for key in TOP_LEVEL_KEYS:
        ok[key] = check_type(key, getattr(scene, key), hints[key])
    for section, cls in SECTIONS.items():
        spec = getattr(scene, section)
        if not isinstance(spec, cls):
            errors.append(f"{section} must be a {cls.__name__}, got {type(spec).__name__}")
            continue
        spec_hints = typing.get_type_hints(cls)
        for f in fields(cls):
            key = f"{section}.{f.name}"
            value = getattr(spec, f.name)
            ok[key] = check_type(key, value, spec_hints[f.name])
            if ok[key] and isinstance(value, float) and not math.isfinite(value):
                errors.append(f"{key} must be a finite number, got {value!r}")
                ok[key] = False
    if errors:
        return errors

    def positive(key, value, what="a positive number"):
        if not value > 0:
            errors.append(f"{key} must be {what}, got {value!r}")

    def at_least(key, value, low, what):
        if not value >= low:
            errors.append(f"{key} must be {what}, got {value!r}")

    def choice(key, value, options):
        if value not in options:
            errors.append(f"{key} must be one of {', '.join(options)}; got {value!r}")

    if not _NAME_PATTERN.match(scene.name):
        errors.append(f"name must be usable as a folder name (letters, digits, '.', '_', '+', '-'; "
                      f"starting with a letter or digit), got {scene.name!r}")
    at_least("seed", scene.seed, 0, "a non-negative integer")

    b = scene.bed
    positive("bed.depth_over_dL", b.depth_over_dL)
    positive("bed.d_large", b.d_large, "a positive length in metres")
    positive("bed.d_small", b.d_small, "a positive length in metres")
    if b.d_large > 0 and b.d_small > b.d_large:
        errors.append(f"bed.d_small ({b.d_small!r} m) must not exceed bed.d_large ({b.d_large!r} m); "
                      f"the species are named by size, swap them and use 1 - large_fraction")
    if not 0.0 <= b.large_fraction <= 1.0:
        errors.append(f"bed.large_fraction is a volume fraction and must be in [0, 1], got {b.large_fraction!r}")
    if not 0.0 <= b.polydispersity < 0.5:
        errors.append(f"bed.polydispersity must be in [0, 0.5) (0.1 draws diameters in [0.9 d, 1.1 d]), "
                      f"got {b.polydispersity!r}")
    positive("bed.density", b.density, "a positive density in kg/m^3")
    if not 0.0 < b.packing_fraction <= MAX_PACKING_FRACTION:
        errors.append(f"bed.packing_fraction must be in (0, {MAX_PACKING_FRACTION:.4f}] (random packings "
                      f"settle near 0.6), got {b.packing_fraction!r}")

    d = scene.domain
    positive("domain.width_over_dL", d.width_over_dL)
    positive("domain.length_over_h", d.length_over_h)
    at_least("domain.headroom", d.headroom, 0.0, "a non-negative length in metres")

    positive("wall.diameter", scene.wall.diameter, "a positive length in metres")
    choice("wall.lattice", scene.wall.lattice, WALL_LATTICES)

    bl = scene.blade
    positive("blade.height_ratio", bl.height_ratio, "a positive number (h/h_b > 1: the blade is submerged)")
    positive("blade.speed", bl.speed, "a positive speed in m/s")
    positive("blade.diameter", bl.diameter, "a positive length in metres")

    c = scene.contact
    positive("contact.contact_time", c.contact_time, "a positive time in seconds (the study: 0.5e-3)")
    if not 0.0 < c.restitution <= 1.0:
        errors.append(f"contact.restitution must be in (0, 1] (1 = elastic), got {c.restitution!r}")
    at_least("contact.friction", c.friction, 0.0, "a non-negative friction coefficient")
    choice("contact.kinematic_mass", c.kinematic_mass, KINEMATIC_MASSES)

    n = scene.numerics
    if not n.tc_over_dt >= 5.0:
        errors.append(
            f"numerics.tc_over_dt = {n.tc_over_dt!r} makes dt = t_c/{n.tc_over_dt:g} longer than t_c/5: "
            f"a collision would last fewer than 5 steps, which symplectic Euler cannot resolve "
            f"(it gains energy and particles pass through each other). Use numerics.tc_over_dt >= 5 "
            f"(default 50; about 20 is the cheapest setting worth measuring), or soften the contact "
            f"with a longer contact.contact_time")
    choice("numerics.precision", n.precision, PRECISIONS)
    choice("numerics.arch", n.arch, ARCHES)
    if n.threads is not None and n.threads < 1:
        errors.append(f"numerics.threads must be >= 1 or unset, got {n.threads!r}")
    at_least("numerics.skin", n.skin, 0.0, "a non-negative length in metres")

    p = scene.preparation
    choice("preparation.start", p.start, START_MODES)
    at_least("preparation.blade_start_time", p.blade_start_time, 0.0, "a non-negative time in seconds")
    positive("preparation.rest_kinetic_energy", p.rest_kinetic_energy)
    positive("preparation.max_settle_time", p.max_settle_time, "a positive time in seconds")

    r = scene.run
    at_least("run.passes", r.passes, 0, "a non-negative integer")
    at_least("run.checkpoint_every_passes", r.checkpoint_every_passes, 0, "a non-negative integer (0: never)")
    at_least("run.checkpoint_every_minutes", r.checkpoint_every_minutes, 0.0, "a non-negative number (0: never)")
    at_least("run.snapshot_every_passes", r.snapshot_every_passes, 0, "a non-negative integer (0: first and last only)")
    if r.frames_every is not None:
        positive("run.frames_every", r.frames_every, "a positive time in seconds, or unset")
    return errors


def _consistency_errors(scene: Scene) -> tuple[list[str], list[str]]:
    """Checks across fields: the blade in the bed, the box against the cutoff,
    the lattices against the particles. Returns (errors, warnings)."""
    errors: list[str] = []
    notes: list[str] = []
    mm = 1e3

    if scene.has_blade:
        if scene.h_b >= scene.h * (1.0 - _REL_TOL):
            errors.append(
                f"blade.height_ratio = {scene.blade.height_ratio:g} gives h_b = {scene.h_b * mm:.2f} mm, not "
                f"below the bed depth h = {scene.h * mm:.2f} mm; the blade must be under the surface: "
                f"use blade.height_ratio > 1")
        if scene.h_b < scene.blade.diameter * (1.0 - _REL_TOL):
            errors.append(
                f"blade.height_ratio = {scene.blade.height_ratio:g} gives h_b = {scene.h_b * mm:.3f} mm, lower "
                f"than one blade sphere (blade.diameter = {scene.blade.diameter * mm:.2f} mm): the blade "
                f"would sit inside the wall layer. Use blade.height_ratio <= "
                f"{scene.h / scene.blade.diameter:.3g}")

    if scene.L_x < scene.min_width * (1.0 - _REL_TOL):
        errors.append(
            f"domain.width_over_dL = {scene.domain.width_over_dL:g} gives L_x = {scene.L_x * mm:.2f} mm, "
            f"narrower than the two neighbour cells the engine needs, 2 x (largest diameter "
            f"{scene.largest_diameter * mm:.2f} mm + numerics.skin {scene.numerics.skin * mm:.2f} mm) = "
            f"{scene.min_width * mm:.2f} mm. Use domain.width_over_dL >= "
            f"{scene.min_width / scene.bed.d_large:.4g}")
    if scene.L_z < scene.min_width * (1.0 - _REL_TOL):
        errors.append(
            f"domain.length_over_h = {scene.domain.length_over_h:g} gives L_z = {scene.L_z * mm:.2f} mm, "
            f"shorter than two neighbour cells ({scene.min_width * mm:.2f} mm)")
    elif bed_grid(scene).span_z < bed_grid(scene).cell_min:
        errors.append(
            f"domain.length_over_h = {scene.domain.length_over_h:g}: L_z = {scene.L_z * mm:.2f} mm leaves no "
            f"room beside the blade for one insertion cell ({bed_grid(scene).cell_min * mm:.2f} mm)")
    elif scene.domain.length_over_h < MIN_LENGTH_OVER_H:
        notes.append(
            f"domain.length_over_h = {scene.domain.length_over_h:g} is short: below L_z = "
            f"{MIN_LENGTH_OVER_H:g} h the disturbed zone ahead of the blade may meet the one behind it "
            f"through the periodic boundary (the study uses 9.5 h, and 6.5 h for the deepest bed)")

    d_min = scene.d_min
    if scene.has_wall:
        lattice = wall_lattice(scene)
        if lattice.hole_radius >= 0.5 * d_min:
            errors.append(
                f"wall.diameter = {scene.wall.diameter * mm:.2f} mm: the {scene.wall.lattice} wall lattice "
                f"has holes a sphere of radius {lattice.hole_radius * mm:.2f} mm passes through, and the "
                f"smallest bed sphere has radius {0.5 * d_min * mm:.2f} mm; use a smaller wall.diameter "
                f"or the triangular lattice")
    if scene.has_blade:
        layout = blade_layout(scene)
        if layout.hole_radius >= 0.5 * d_min:
            errors.append(
                f"blade.diameter = {scene.blade.diameter * mm:.2f} mm: the blade's holes let spheres of "
                f"radius {layout.hole_radius * mm:.2f} mm through, the smallest bed sphere has radius "
                f"{0.5 * d_min * mm:.2f} mm; use a smaller blade.diameter")

    p = scene.preparation
    if p.start == "time" and p.blade_start_time < scene.rest_check_after:
        notes.append(
            f"preparation.blade_start_time = {p.blade_start_time:g} s is less than twice the free-fall time "
            f"of the initial grid ({scene.rest_check_after:.2f} s): the blade would start in a bed that "
            f"has not settled")
    if p.start == "rest" and p.max_settle_time < scene.rest_check_after:
        notes.append(
            f"preparation.max_settle_time = {p.max_settle_time:g} s is less than twice the free-fall time "
            f"of the initial grid ({scene.rest_check_after:.2f} s): the bed cannot be at rest by then")
    return errors, notes


def _error_text(scene: Scene, errors: list[str]) -> str:
    head = f"scene {scene.name!r} is not valid:" if len(errors) > 1 else f"scene {scene.name!r}: "
    if len(errors) == 1:
        return head + errors[0]
    return head + "".join(f"\n  - {e}" for e in errors)


# --------------------------------------------------------------------------
# Parsing helpers
# --------------------------------------------------------------------------

def _round_half_up(x: float) -> int:
    # Python's round() rounds half to even; counts should not depend on parity.
    return int(math.floor(x + 0.5))


def _unknown_key_message(key: str) -> str:
    leaf = key.split(".")[-1]
    same_leaf = [k for k in VALID_KEYS if k.split(".")[-1] == leaf and k != key]
    guesses = same_leaf or difflib.get_close_matches(key, VALID_KEYS, n=1, cutoff=0.5)
    if not guesses:
        section = key.split(".")[0]
        if section in SECTIONS:
            guesses = difflib.get_close_matches(
                key, [k for k in VALID_KEYS if k.startswith(section + ".")], n=1, cutoff=0.0)
    hint = f"; did you mean {guesses[0]!r}?" if guesses else ""
    return f"unknown scene key {key!r}{hint} (valid keys: name, seed, and <section>.<field> for sections " \
           f"{', '.join(SECTIONS)})"


def _coerce(key: str, value, hint):
    """Check ``value`` against a field's type and return it normalised
    (ints accepted for floats; bools never taken for numbers)."""
    optional = False
    if typing.get_origin(hint) is Union:
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        optional, hint = True, args[0]
    if value is None:
        if optional:
            return None
        raise ValueError(f"{key} cannot be unset; it needs a {hint.__name__}")
    if hint is bool:
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        raise ValueError(f"{key} must be true or false, got {value!r}")
    if hint is int:
        if isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_)):
            return int(value)
        raise ValueError(f"{key} must be an integer, got {value!r}")
    if hint is float:
        if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
            return float(value)
        raise ValueError(f"{key} must be a number, got {value!r}")
    if hint is str:
        if isinstance(value, str):
            return value
        raise ValueError(f"{key} must be a string, got {value!r}")
    raise TypeError(f"no coercion for {key} of type {hint!r}")  # a bug in this module


def _parse_scalar(raw: str):
    if raw.lower() in ("none", "null", "unset"):
        return None
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def _toml_scalar(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        text = repr(float(value))  # shortest text that reads back to the same double
        return {"inf": "inf", "-inf": "-inf", "nan": "nan"}.get(text, text)
    if isinstance(value, str):
        # JSON string escapes are valid TOML basic-string escapes; TOML also wants DEL escaped.
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    raise TypeError(f"cannot write {value!r} as a TOML scalar")


# --------------------------------------------------------------------------
# Geometry: lattices and the insertion grid (cheap, no particles built)
# --------------------------------------------------------------------------

def _fit_count(length: float, spacing_min: float) -> int:
    # Largest count whose spacing is >= spacing_min; the slack keeps an exact
    # multiple (L = n * s) from losing one to round-off.
    return max(1, int(math.floor(length / spacing_min * (1.0 + 1e-12))))


@dataclass(frozen=True)
class WallLattice:
    """One layer of wall spheres, centres at ``y = diameter/2``, repeating exactly
    over the periodic box: ``nx * ax == L_x``, ``nz * az == L_z`` [m].

    Triangular: rows along ``x`` with spacing ``ax``, odd rows shifted by
    ``ax/2``, rows ``az`` apart (as close as the spheres allow); ``nz`` is even so
    the shift pattern repeats across the ``z`` boundary. Square: ``ax`` by ``az``."""
    lattice: str
    diameter: float
    nx: int
    nz: int
    ax: float
    az: float

    @property
    def count(self) -> int:
        return self.nx * self.nz

    @property
    def nearest_neighbour_distance(self) -> float:
        """Centre distance [m] to the nearest neighbours (periodic)."""
        if self.lattice == "triangular":
            return min(self.ax, math.hypot(0.5 * self.ax, self.az))
        return min(self.ax, self.az)

    @property
    def hole_radius(self) -> float:
        """Radius [m] of the largest sphere that could pass through a hole of the
        layer (centred in the hole, in the layer's plane)."""
        r = 0.5 * self.diameter
        if self.lattice == "triangular":
            b2 = (0.5 * self.ax) ** 2 + self.az ** 2
            if self.az >= 0.5 * self.ax:  # acute triangle: the circumcentre is inside it
                return b2 / (2.0 * self.az) - r
            return 0.5 * max(self.ax, math.sqrt(b2)) - r
        return 0.5 * math.hypot(self.ax, self.az) - r

    def positions(self) -> np.ndarray:
        """Centres, shape (count, 3) [m], rows of ``nx`` along ``x``, row by row in ``z``."""
        i = np.arange(self.nx, dtype=np.float64)
        k = np.arange(self.nz)
        if self.lattice == "triangular":
            # Shifts of ax/4 and 3ax/4 keep both row types inside (0, L_x) with no wrap.
            shift = np.where(k % 2 == 0, 0.25, 0.75)
        else:
            shift = np.full(self.nz, 0.5)
        x = (i[None, :] + shift[:, None]) * self.ax
        z = np.broadcast_to(((k + 0.5) * self.az)[:, None], x.shape)
        y = np.full(x.shape, 0.5 * self.diameter)
        return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


def wall_lattice(scene: Scene) -> WallLattice:
    """The bottom wall's lattice, spacings fitted to ``L_x`` and ``L_z``."""
    d = scene.wall.diameter
    nx = _fit_count(scene.L_x, d)
    ax = scene.L_x / nx
    if scene.wall.lattice == "triangular":
        # Closest row spacing at which spheres of neighbouring rows do not overlap.
        row_min = math.sqrt(d * d - (0.5 * ax) ** 2)  # > 0: nx = floor(L_x/d) makes ax < 2d
        nz = _fit_count(scene.L_z, row_min)
        nz = max(2, nz - nz % 2)
    else:
        nz = _fit_count(scene.L_z, d)
    return WallLattice(scene.wall.lattice, d, nx, nz, ax, scene.L_z / nz)


@dataclass(frozen=True)
class BladeLayout:
    """The blade: ``ny`` rows of ``nx`` spheres in the plane ``z = z0`` [m].
    Spheres touch vertically (row spacing = diameter); across ``x`` the spacing
    ``sx`` is fitted so ``nx * sx == L_x``. The top sphere's top is exactly at
    ``wall_top + h_b``; the lowest row may dip into the wall layer, so nothing
    passes beneath the blade."""
    diameter: float
    nx: int
    ny: int
    sx: float
    y_top_centre: float
    z0: float

    @property
    def count(self) -> int:
        return self.nx * self.ny

    @property
    def hole_radius(self) -> float:
        """Radius [m] of the largest sphere that could pass between four blade spheres."""
        return 0.5 * math.hypot(self.sx, self.diameter) - 0.5 * self.diameter

    def positions(self) -> np.ndarray:
        """Centres, shape (count, 3) [m], row by row from the top."""
        x = (np.arange(self.nx) + 0.5) * self.sx
        y = self.y_top_centre - np.arange(self.ny) * self.diameter
        xx, yy = np.meshgrid(x, y)
        return np.stack([xx.ravel(), yy.ravel(), np.full(xx.size, self.z0)], axis=1)


def blade_layout(scene: Scene) -> BladeLayout:
    d = scene.blade.diameter
    nx = _fit_count(scene.L_x, d)
    ny = max(1, int(math.ceil(scene.h_b / d * (1.0 - 1e-12))))
    return BladeLayout(d, nx, ny, scene.L_x / nx, scene.blade_top - 0.5 * d, scene.blade_z0)


@dataclass(frozen=True)
class BedGrid:
    """The insertion grid: ``nx * nz`` cells per layer, ``layers`` layers, cell
    sizes ``sx, sy, sz`` [m] (each >= the largest bed diameter plus a small gap).
    Cells start at ``y0`` (just above the wall top) and, streamwise, at ``z0``
    (clear of the blade), spanning ``span_z``; ``nx * sx == L_x`` and, without a
    blade, ``nz * sz == L_z``.

    Each cell holds either one large sphere or a ``small_block``-cubed block of
    small spheres (``small_block = 2``: a 2x2x2 block in the cell's octants,
    when the largest small diameter plus a gap fits in half a cell; otherwise
    1, one small sphere per cell). ``n_large_cells + n_small_cells == n_cells``;
    the last small cell may hold a partial block."""
    nx: int
    nz: int
    layers: int
    sx: float
    sy: float
    sz: float
    y0: float
    z0: float
    span_z: float
    cell_min: float
    small_block: int = 1
    n_large_cells: int = 0
    n_small_cells: int = 0

    @property
    def per_layer(self) -> int:
        return self.nx * self.nz

    @property
    def n_cells(self) -> int:
        """Occupied cells (the top layer may be partly filled)."""
        return self.n_large_cells + self.n_small_cells

    @property
    def small_per_cell(self) -> int:
        return self.small_block ** 3

    @property
    def top(self) -> float:
        """Top of the highest layer [m]: no bed particle reaches above it."""
        return self.y0 + self.layers * self.sy


def bed_grid(scene: Scene) -> BedGrid:
    """The insertion grid for the scene's bed particles."""
    gap = GRID_GAP_FRACTION * scene.d_max
    cell_min = scene.d_max + gap
    if scene.has_blade:
        # Cells begin a gap past the blade's downstream face (z = blade_z0 + d/2)
        # and end a gap before its upstream face seen through the periodic boundary.
        z0 = scene.blade_z0 + 0.5 * scene.blade.diameter + gap
        span_z = scene.L_z - scene.blade.diameter - 2.0 * gap
    else:
        z0, span_z = 0.0, scene.L_z
    nx = _fit_count(scene.L_x, cell_min)
    nz = _fit_count(span_z, cell_min) if span_z > 0 else 1
    sx, sy, sz = scene.L_x / nx, cell_min, span_z / nz
    # A 2x2x2 block of small spheres per cell when the largest small sphere,
    # with a gap of the same relative size as the cells', fits in an octant.
    d_small_max = (1.0 + scene.polydispersity_effective) * scene.bed.d_small
    octant = 0.5 * min(sx, sy, sz)
    block = 2 if d_small_max * (1.0 + GRID_GAP_FRACTION) <= octant * (1.0 + 1e-9) else 1
    n_large_cells = scene.n_large
    n_small_cells = -(-scene.n_small // block ** 3)
    n_cells = n_large_cells + n_small_cells
    layers = int(math.ceil(n_cells / (nx * nz))) if n_cells > 0 else 0
    return BedGrid(nx, nz, layers, sx, sy, sz, scene.wall_top + gap, z0, span_z, cell_min,
                   block, n_large_cells, n_small_cells)


# --------------------------------------------------------------------------
# Counts and cost
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class ParticleCounts:
    large: int
    small: int
    wall: int
    blade: int

    @property
    def bed(self) -> int:
        return self.large + self.small

    @property
    def total(self) -> int:
        return self.large + self.small + self.wall + self.blade

    def as_dict(self) -> dict:
        return {"large": self.large, "small": self.small, "wall": self.wall,
                "blade": self.blade, "bed": self.bed, "total": self.total}


def estimate_counts(scene: Scene) -> ParticleCounts:
    """Particle counts of :func:`build_particles` (exact, without building)."""
    return ParticleCounts(
        large=scene.n_large, small=scene.n_small,
        wall=wall_lattice(scene).count if scene.has_wall else 0,
        blade=blade_layout(scene).count if scene.has_blade else 0)


def estimate_cost(scene: Scene) -> int:
    """Particle-steps per pass: all particles (kinematic included, the engine
    visits them) times ``steps_per_pass``. Wall time is roughly proportional."""
    return estimate_counts(scene).total * scene.steps_per_pass


# --------------------------------------------------------------------------
# Builder
# --------------------------------------------------------------------------

def _rng(scene: Scene, stream: int) -> np.random.Generator:
    # One independent stream per purpose, so changing how one thing is drawn
    # does not reshuffle the others.
    return np.random.default_rng([scene.seed, stream])


def _bed(scene: Scene) -> ParticleArrays:
    n_large, n_small = scene.n_large, scene.n_small
    n_bed = n_large + n_small
    grid = bed_grid(scene)
    if n_bed == 0:
        return ParticleArrays(np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int32))
    order_rng, size_rng, jitter_rng = _rng(scene, 1), _rng(scene, 2), _rng(scene, 3)

    # Occupied cells, layer by layer from the bottom; the top layer is only partly
    # filled, on a random subset of its nodes so it has no systematic gap.
    n_cells = grid.n_cells
    per_layer = grid.per_layer
    node = np.arange(per_layer * (grid.layers - 1))
    last = n_cells - node.size
    node = np.concatenate([node, (grid.layers - 1) * per_layer
                           + np.sort(order_rng.choice(per_layer, size=last, replace=False))])

    # Cell types (one large sphere, or a block of small ones) in random order,
    # stratified by layer: every layer gets its share of large cells (to
    # rounding), so the initial grid itself is mixed (Y_CM ~ 0) rather than
    # carrying the sampling noise of a plain shuffle.
    large_cell = np.zeros(n_cells, dtype=bool)
    layer_end = np.minimum(np.arange(1, grid.layers + 1) * per_layer, n_cells)
    large_through = np.array([_round_half_up(grid.n_large_cells * e / n_cells) for e in layer_end])
    start, large_before = 0, 0
    for end, large_upto in zip(layer_end, large_through):
        block = np.zeros(end - start, dtype=bool)
        block[:large_upto - large_before] = True
        order_rng.shuffle(block)
        large_cell[start:end] = block
        start, large_before = end, large_upto

    # Particles per cell: 1 in a large cell, small_per_cell in a small one except
    # the last small cell, which holds the remainder (a partial block on a random
    # subset of its octants). Species counts stay exact.
    per_cell = grid.small_per_cell
    count = np.where(large_cell, 1, per_cell)
    small_cells = np.flatnonzero(~large_cell)
    if small_cells.size:
        count[small_cells[-1]] = n_small - per_cell * (small_cells.size - 1)
    cell_of = np.repeat(np.arange(n_cells), count)
    is_large = large_cell[cell_of]
    # Slot of each particle inside its cell: 0 for a large sphere, an octant
    # index 0..per_cell-1 for a small one.
    slot = np.zeros(n_bed, dtype=np.int64)
    first = np.cumsum(count) - count
    for c in np.flatnonzero(~large_cell):
        k = count[c]
        slot[first[c]:first[c] + k] = (np.arange(k) if k == per_cell
                                       else np.sort(order_rng.choice(per_cell, size=k, replace=False)))

    p = scene.polydispersity_effective
    d_large = scene.bed.d_large * size_rng.uniform(1.0 - p, 1.0 + p, n_large)
    d_small = scene.bed.d_small * size_rng.uniform(1.0 - p, 1.0 + p, n_small)
    diameter = np.empty(n_bed)
    diameter[is_large] = d_large
    diameter[~is_large] = d_small

    cnode = node[cell_of]
    ix = cnode % grid.nx
    iz = (cnode // grid.nx) % grid.nz
    iy = cnode // per_layer
    cell = np.array([grid.sx, grid.sy, grid.sz])
    b = grid.small_block
    # Small spheres sit in sub-cells of size cell/b; the large one fills the cell.
    sub = np.where(is_large[:, None], 1.0, 1.0 / b) * cell[None, :]
    ox, oy, oz = slot % b, (slot // b) % b, slot // (b * b)
    offset = np.stack([ox, oy, oz], axis=1)
    offset = np.where(is_large[:, None], 0.0, offset)
    corner = np.stack([ix * grid.sx, grid.y0 + iy * grid.sy, grid.z0 + iz * grid.sz], axis=1)
    centre = corner + (offset + 0.5) * sub
    free = 0.5 * (sub - diameter[:, None])  # per-axis room for the centre
    position = centre + GRID_JITTER_FRACTION * free * jitter_rng.uniform(-1.0, 1.0, (n_bed, 3))
    position[:, 2] = np.mod(position[:, 2], scene.L_z)  # cells past the blade may wrap
    kind = np.where(is_large, K.LARGE, K.SMALL).astype(np.int32)
    return ParticleArrays(position, 0.5 * diameter, kind)


def build_particles(scene: Scene) -> ParticleArrays:
    """The initial state: bed particles on the insertion grid (first, in grid
    order), then the wall spheres, then the blade spheres; all at rest.

    Deterministic from ``scene.seed``. ``meta`` holds the counts (``n_large``,
    ``n_small``, ``n_bed``, ``n_wall``, ``n_blade``), lengths [m] (``h``, ``h_b``,
    ``wall_top``, ``blade_top``, ``blade_z0``, ``L_x``, ``L_z``, ``ly``), the
    lattice and grid layouts and the ``settle_cache_key``."""
    scene.validate()
    parts = [_bed(scene)]
    lattice = wall_lattice(scene)
    layout = blade_layout(scene)
    if scene.has_wall:
        pos = lattice.positions()
        parts.append(ParticleArrays(pos, np.full(len(pos), 0.5 * lattice.diameter),
                                    np.full(len(pos), K.WALL, np.int32)))
    if scene.has_blade:
        pos = layout.positions()
        parts.append(ParticleArrays(pos, np.full(len(pos), 0.5 * layout.diameter),
                                    np.full(len(pos), K.BLADE, np.int32)))
    particles = ParticleArrays.concatenate(parts)
    counts = estimate_counts(scene)
    grid = bed_grid(scene)
    particles.meta = {
        "scene": scene.name, "seed": scene.seed,
        "n_large": counts.large, "n_small": counts.small, "n_bed": counts.bed,
        "n_wall": counts.wall, "n_blade": counts.blade, "n_total": counts.total,
        "h": scene.h, "h_b": scene.h_b, "wall_top": scene.wall_top, "blade_top": scene.blade_top,
        "blade_z0": scene.blade_z0, "L_x": scene.L_x, "L_z": scene.L_z, "ly": scene.ly,
        "wall_lattice": lattice.lattice, "wall_nx": lattice.nx, "wall_nz": lattice.nz,
        "wall_ax": lattice.ax, "wall_az": lattice.az,
        "blade_nx": layout.nx, "blade_ny": layout.ny, "blade_sx": layout.sx,
        "grid_shape": [grid.nx, grid.layers, grid.nz], "grid_cell": [grid.sx, grid.sy, grid.sz],
        "grid_small_block": grid.small_block,
        "grid_top": grid.top, "settle_cache_key": settle_cache_key(scene),
    }
    return particles


def build_box(scene: Scene) -> Box:
    """The simulation box: periodic ``L_x`` by ``L_z``, height ``Scene.ly``."""
    return Box(scene.L_x, scene.ly, scene.L_z)


def settle_cache_key(scene: Scene) -> str:
    """SHA-256 hex digest of exactly what shapes a settled bed, so runs that
    differ only in what happens after settling share one settled state.

    Included: ``seed``; all of ``bed`` (with the effective polydispersity, 0 when
    that effect is off), ``domain``, ``wall`` and ``contact``; whether the blade
    exists and, if so, ``blade.height_ratio`` and ``blade.diameter`` (it stands
    in the bed while it settles); ``dt`` and ``numerics.precision``; the
    ``effects`` gravity, friction, rotation and wall; the ``preparation`` fields
    of its start mode (``blade_start_time`` for "time"; ``rest_kinetic_energy``
    and ``max_settle_time`` for "rest"); and the builder's version.
    Left out: ``name``, ``blade.speed``, ``numerics`` arch/threads/skin, ``run``."""
    bed = dataclasses.asdict(scene.bed)
    bed["polydispersity"] = scene.polydispersity_effective
    effects = dataclasses.asdict(scene.effects)
    for folded in ("blade", "polydispersity"):  # folded into blade.enabled and bed above
        effects.pop(folded)
    prep = scene.preparation
    preparation = ({"start": "time", "blade_start_time": prep.blade_start_time} if prep.start == "time"
                   else {"start": prep.start, "rest_kinetic_energy": prep.rest_kinetic_energy,
                         "max_settle_time": prep.max_settle_time})
    blade = {"enabled": scene.has_blade}
    if scene.has_blade:
        blade.update(height_ratio=scene.blade.height_ratio, diameter=scene.blade.diameter)
    shaping = {
        "builder_version": BUILDER_VERSION, "seed": scene.seed, "bed": bed,
        "domain": dataclasses.asdict(scene.domain), "wall": dataclasses.asdict(scene.wall),
        "blade": blade, "contact": dataclasses.asdict(scene.contact),
        "numerics": {"dt": scene.dt, "precision": scene.numerics.precision},
        "effects": effects, "preparation": preparation,
    }
    text = json.dumps(shaping, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# --------------------------------------------------------------------------
# Presets
# --------------------------------------------------------------------------

# The study's twelve cases: h/d_L -> (h/h_b values, L_z/h).
STUDY_CASES: dict[float, tuple[tuple[float, ...], float]] = {
    5.7: ((2.5, 5.0, 8.0, 10.0), 9.5),
    11.0: ((2.5, 4.0, 5.0, 10.0), 9.5),
    16.3: ((2.5, 4.0, 5.0, 10.0), 6.5),
}


def _study_case(depth_over_dL: float, height_ratio: float, length_over_h: float) -> Callable[[], Scene]:
    name = f"h{depth_over_dL:g}-r{height_ratio:g}"

    def make() -> Scene:
        return Scene(name=name,
                     bed=BedSpec(depth_over_dL=depth_over_dL),
                     domain=DomainSpec(length_over_h=length_over_h),
                     blade=BladeSpec(height_ratio=height_ratio))

    make.__name__ = name
    make.__doc__ = (f"The study's case h = {depth_over_dL:g} d_L, h/h_b = {height_ratio:g}, "
                    f"L_z = {length_over_h:g} h, at its settings (L_x = 6 d_L, t_c = 0.5 ms, "
                    f"epsilon = 0.8, mu = 0.4, dt = t_c/50, v_b = 0.1 m/s, blade starts at 3 s).")
    return make


def demo() -> Scene:
    """Reduced scene for the README: clear segregation within minutes on 2 cores.

    Shallow bed h = 5.7 d_L with a tall blade (h/h_b = 2.5), the study's fastest
    segregating case. What each change from the study trades:

    * L_x = 3 d_L (study 6 d_L): half the particles; with only three large
      diameters across, profiles are noisier and spanwise structure is cut off.
    * L_z = 5 h (study 9.5 h): about half the particles and steps per pass; the
      disturbed zones ahead of and behind the blade come closer through the
      periodic boundary (5 h is the validation's warning threshold).
    * t_c = 2 ms (study 0.5 ms): 4x longer steps; contacts 16x softer, so
      overlaps grow: about 9 % of d_S in the settled bed and 20-35 % of d_S
      at the blade's collisions (measured max overlap 0.36 mm at rest,
      0.7-1.4 mm per pass), and collisions last longer, which changes the
      dense-flow rheology; treat the demo as an illustration, not a result.
    * dt = t_c/25 (study t_c/50): 2x fewer steps; coarser resolution of each
      collision (restitution and duration less exact).
    * v_b = 0.4 m/s (study 0.1 m/s): 4x fewer steps per pass; a more inertial
      flow (v_b/sqrt(g h) = 0.6 instead of 0.15): the bump and the per-pass
      mixing differ, and tau (in passes) is expected to shrink as 1/v_b.
    * Blade starts once the bed is at rest (start = "rest"), not at 3 s.
    * Verlet skin 1.2 mm (study scenes 0.4 mm): with the longer step, particles
      the fast blade throws cross a 0.4 mm skin in a few steps; the wider skin
      halves the wall time per pass (measured: 1000 steps in 2.0 s at
      0.4 mm, 1.0 s at 1.2 mm, 1.1 s at 1.6 mm). The skin changes no physics.
    Together about 230x fewer particle-steps per pass than ``h5.7-r2.5``.

    Frames are on (``run.frames_every = 0.1`` s: 172 side-view frames over the
    30 passes of 0.57 s), so the run directory ends with ``movie.mp4``.
    """
    return Scene(name="demo",
                 bed=BedSpec(depth_over_dL=5.7),
                 domain=DomainSpec(width_over_dL=3.0, length_over_h=5.0),
                 blade=BladeSpec(height_ratio=2.5, speed=0.4),
                 contact=ContactSpec(contact_time=2e-3),
                 numerics=NumericsSpec(tc_over_dt=25.0, skin=1.2e-3),
                 preparation=PreparationSpec(start="rest", max_settle_time=2.0),
                 run=RunSpec(passes=30, checkpoint_every_passes=5, frames_every=0.1))


def tiny() -> Scene:
    """A few hundred particles, for tests and smoke runs; not for science.

    h = 2 d_L (two large diameters deep), L_x at the two-cell minimum
    (2.3 d_L), L_z = 5 h, soft contacts t_c = 4 ms at dt = t_c/20 and a blade
    at 0.4 m/s: about a thousand steps per pass."""
    return Scene(name="tiny",
                 bed=BedSpec(depth_over_dL=2.0),
                 domain=DomainSpec(width_over_dL=2.3, length_over_h=5.0, headroom=0.01),
                 blade=BladeSpec(height_ratio=2.5, speed=0.4),
                 contact=ContactSpec(contact_time=4e-3),
                 numerics=NumericsSpec(tc_over_dt=20.0),
                 preparation=PreparationSpec(start="time", blade_start_time=0.6, max_settle_time=1.0),
                 run=RunSpec(passes=2, checkpoint_every_passes=1, checkpoint_every_minutes=0.0))


PRESETS: dict[str, Callable[[], Scene]] = {}
for _depth, (_ratios, _length) in STUDY_CASES.items():
    for _ratio in _ratios:
        _make = _study_case(_depth, _ratio, _length)
        PRESETS[_make.__name__] = _make
PRESETS["demo"] = demo
PRESETS["tiny"] = tiny
del _depth, _ratios, _length, _ratio, _make


def list_presets() -> list[str]:
    """Preset names: the study's twelve cases (by depth, then h/h_b), demo, tiny."""
    return list(PRESETS)


def preset(name: str) -> Scene:
    """The named preset scene (validated)."""
    try:
        make = PRESETS[name]
    except KeyError:
        guess = difflib.get_close_matches(name, PRESETS, n=1, cutoff=0.4)
        hint = f"; did you mean {guess[0]!r}?" if guess else ""
        raise ValueError(f"unknown preset {name!r}{hint} (one of {', '.join(PRESETS)})") from None
    return make().validate()


def preset_description(name: str) -> str:
    """First line of the preset's docstring."""
    preset(name)  # same error for an unknown name
    return (PRESETS[name].__doc__ or "").strip().splitlines()[0]
