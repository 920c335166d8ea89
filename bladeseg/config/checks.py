"""Validation of a scene: one loop over the declared parameter checks
(:mod:`bladeseg.config.params`), then the checks across fields (the species
sizes, the blade in the bed, the box against the neighbour cutoff, the
lattices against the smallest particle). Every message starts with the dotted
key to change."""
from __future__ import annotations

import math
import typing

from bladeseg.build import bed_grid, blade_layout, estimate_counts, wall_lattice
from bladeseg.config.checks_geometry import annulus_errors, inclination_errors
from bladeseg.config.params import declared_fields, type_error, value_error
from bladeseg.config.resources import resource_errors
from bladeseg.config.sections import SECTIONS


MIN_LENGTH_OVER_H = 5.0
"""Below this L_z/h the disturbed zone ahead of the blade may reach the one
behind it through the periodic boundary (the study uses 9.5 h and 6.5 h)."""
REL_TOL = 1e-9
"""The spec's relative floating-point slack for "exactly at the limit" inputs."""
MAX_BLADE_STEP = 0.1
"""Largest blade advance per time step, in smallest bed diameters: beyond it a
sphere in the blade's way is pushed a tenth of its diameter into it within
one step, before any contact force has acted, and the linear spring answers
with a force spike the step cannot resolve (the study moves 2.5e-4 d_S per
step, the demo 0.009)."""


def declared_values(scene):
    """``(class, field, dotted key, value)`` of every declared parameter of the
    scene: the top-level ones (``name``, ``seed``), then section by section."""
    for f in declared_fields(type(scene)):
        yield type(scene), f, f.name, getattr(scene, f.name)
    for section, cls in SECTIONS.items():
        spec = getattr(scene, section)
        for f in declared_fields(cls):
            yield cls, f, f"{section}.{f.name}", getattr(spec, f.name)


def field_errors(scene) -> list[str]:
    """Per-field checks, as declared: first every type (finite for floats);
    if those pass, every declared check and the size order of the species."""
    errors: list[str] = []
    for section, cls in SECTIONS.items():
        spec = getattr(scene, section)
        if not isinstance(spec, cls):
            errors.append(f"{section} must be a {cls.__name__}, got {type(spec).__name__}")
    if errors:
        return errors
    hints = {}
    for cls, f, key, value in declared_values(scene):
        hint = hints.setdefault(cls, typing.get_type_hints(cls))[f.name]
        message = type_error(key, value, hint)
        if message:
            errors.append(message)
    if errors:
        return errors
    for _, f, key, value in declared_values(scene):
        message = value_error(f, key, value)
        if message:
            errors.append(message)
    b = scene.bed
    if b.d_large > 0 and b.d_small > b.d_large:
        errors.append(f"bed.d_small ({b.d_small!r} m) must not exceed bed.d_large ({b.d_large!r} m); "
                      f"the species are named by size, swap them and use 1 - large_fraction")
    return errors


def consistency_errors(scene) -> tuple[list[str], list[str]]:
    """Checks across fields: the blade in the bed, the box against the cutoff,
    the lattices against the particles. Returns (errors, warnings)."""
    errors: list[str] = []
    notes: list[str] = []
    mm = 1e3

    if scene.has_blade:
        if scene.h_b >= scene.h * (1.0 - REL_TOL):
            errors.append(
                f"blade.height_ratio = {scene.blade.height_ratio:g} gives h_b = {scene.h_b * mm:.2f} mm, not "
                f"below the bed depth h = {scene.h * mm:.2f} mm; the blade must be under the surface: "
                f"use blade.height_ratio > 1")
        if scene.h_b < scene.blade.diameter * (1.0 - REL_TOL):
            errors.append(
                f"blade.height_ratio = {scene.blade.height_ratio:g} gives h_b = {scene.h_b * mm:.3f} mm, lower "
                f"than one blade sphere (blade.diameter = {scene.blade.diameter * mm:.2f} mm): the blade "
                f"would sit inside the wall layer. Use blade.height_ratio <= "
                f"{scene.h / scene.blade.diameter:.3g}")

    ring = scene.annulus.enabled
    if not ring and scene.L_x < scene.min_width * (1.0 - REL_TOL):
        errors.append(
            f"domain.width_over_dL = {scene.domain.width_over_dL:g} gives L_x = {scene.L_x * mm:.2f} mm, "
            f"narrower than the two neighbour cells the engine needs, 2 x (largest diameter "
            f"{scene.largest_diameter * mm:.2f} mm + numerics.skin {scene.numerics.skin * mm:.2f} mm) = "
            f"{scene.min_width * mm:.2f} mm. Use domain.width_over_dL >= "
            f"{scene.min_width / scene.bed.d_large:.4g}")
    if scene.L_z < scene.min_width * (1.0 - REL_TOL):
        errors.append(
            f"domain.length_over_h = {scene.domain.length_over_h:g} gives L_z = {scene.L_z * mm:.2f} mm, "
            f"shorter than two neighbour cells ({scene.min_width * mm:.2f} mm)")
    elif bed_grid(scene).span_z < bed_grid(scene).cell_min:
        errors.append(
            f"domain.length_over_h = {scene.domain.length_over_h:g}: L_z = {scene.L_z * mm:.2f} mm leaves no "
            f"room beside the blade for one insertion cell ({bed_grid(scene).cell_min * mm:.2f} mm)")
    elif not ring and scene.domain.length_over_h < MIN_LENGTH_OVER_H:
        notes.append(
            f"domain.length_over_h = {scene.domain.length_over_h:g} is short: below L_z = "
            f"{MIN_LENGTH_OVER_H:g} h the disturbed zone ahead of the blade may meet the one behind it "
            f"through the periodic boundary (the study uses 9.5 h, and 6.5 h for the deepest bed)")

    d_min = scene.d_min
    if scene.has_wall and not ring:  # the annulus's walls: checks_geometry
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

    errors += record_errors(scene)
    errors += inclination_errors(scene) + annulus_errors(scene)
    if 0 < scene.run.dump_every < scene.dt:
        errors.append(f"run.dump_every = {scene.run.dump_every:g} s is shorter than one step (dt = {scene.dt:.3g} s): "
                      f"a trajectory frame of every particle each step would fill the disk; use run.dump_every "
                      f">= dt (a frame is about 200 bytes per particle in both formats)")
    errors += species_errors(scene)
    errors += contact_softness_errors(scene)
    errors += sleep_errors(scene)
    fastest = scene.blade_end_speed  # the annulus: the blade's outer end moves faster than mid-channel
    if scene.has_blade and fastest * scene.dt > MAX_BLADE_STEP * d_min:
        errors.append(
            f"numerics.tc_over_dt = {scene.numerics.tc_over_dt:g} with blade.speed = {scene.blade.speed:g} m/s: "
            f"the blade moves {fastest * scene.dt * mm:.3g} mm per step of dt = {scene.dt:.3g} s, more "
            f"than {MAX_BLADE_STEP:g} of the smallest bed diameter ({d_min * mm:.2f} mm): a sphere in its way "
            f"would be pushed that deep into it within one step. Use numerics.tc_over_dt >= "
            f"{math.ceil(fastest * scene.contact.contact_time / (MAX_BLADE_STEP * d_min))}, or a "
            f"slower blade.speed")
    if not errors:  # the estimates need a consistent scene
        errors += resource_errors(scene, estimate_counts(scene))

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


def sleep_errors(scene) -> list[str]:
    """``effects.sleep`` needs gravity (its force threshold is in units of the
    weight), and a wake zone that reaches past the blade and one bed sphere:
    a sleeper must wake before the blade can touch it."""
    if not scene.effects.sleep:
        return []
    if not scene.effects.gravity:
        return ["effects.sleep needs effects.gravity: its force threshold sleep.force_change is a fraction of "
                "each particle's weight m g, and a bed without gravity has no rest to sleep in"]
    errors = []
    if scene.has_blade:
        least = 0.5 * scene.blade.diameter + scene.d_max
        for key in ("wake_ahead", "wake_behind"):
            value = getattr(scene.sleep, key)
            if value * scene.h < least * (1.0 - REL_TOL):
                errors.append(
                    f"sleep.{key} = {value:g} h = {value * scene.h * 1e3:.2f} mm lets a sleeping sphere within "
                    f"reach of the blade (half a blade sphere plus the largest bed diameter: {least * 1e3:.2f} mm); "
                    f"use sleep.{key} >= {least / scene.h:.3g}")
    return errors


def species_errors(scene) -> list[str]:
    """Both species are in the bed: with one, Y_CM = (y_L/y_CM - 1)/(1 - c_L)
    is undefined (no large or no small particles to segregate)."""
    if scene.n_large >= 1 and scene.n_small >= 1:
        return []
    missing = "large" if scene.n_large < 1 else "small"
    return [f"bed.large_fraction = {scene.bed.large_fraction:g} gives {scene.n_large} large and {scene.n_small} "
            f"small particles in this box: with no {missing} particle the segregation index Y_CM is undefined; "
            f"use a large_fraction further from {0 if missing == 'large' else 1} or a larger bed"]


def record_errors(scene) -> list[str]:
    """The blade region and the tracer window fit in the periodic box (the
    streamwise distances are minimum images, within L_z/2 of the blade)."""
    length = scene.L_z / scene.h if scene.annulus.enabled else scene.domain.length_over_h
    r, half = scene.record, 0.5 * length
    errors = []
    if r.region_behind + r.region_ahead >= 2 * half * (1.0 - REL_TOL):
        errors.append(f"record.region_behind + record.region_ahead = {r.region_behind + r.region_ahead:g} h "
                      f"must be shorter than L_z = {2 * half:g} h")
    elif max(r.region_behind, r.region_ahead) > half:
        errors.append(f"record.region_behind and record.region_ahead must be at most L_z/2 = {half:g} h")
    if r.trajectory_window[1] > half:
        errors.append(f"record.trajectory_window ends {r.trajectory_window[1]:g} h ahead of the blade, beyond "
                      f"L_z/2 = {half:g} h")
    return errors


def error_text(scene, errors: list[str]) -> str:
    """The text of the ``ValueError`` listing ``errors``."""
    head = f"scene {scene.name!r} is not valid:" if len(errors) > 1 else f"scene {scene.name!r}: "
    if len(errors) == 1:
        return head + errors[0]
    return head + "".join(f"\n  - {e}" for e in errors)


def contact_softness_errors(scene) -> list[str]:
    """Contacts too soft for the blade or for the bed's weight (estimates of
    docs/stability.md, refused where the spheres would pass through each
    other or through the one-sphere-thick blade and wall):

    * the blade strikes a sphere at rest at v_b and compresses the contact by
      up to ``v_b / omega <= v_b t_c / pi`` (undamped linear spring); pushing
      the pile behind it, by 1.4-2.9 times that (measured). Refused when
      ``v_b t_c / pi`` reaches half the smallest radius.
    * the weight of a column of the bed's full depth and one large sphere's
      cross-section, ``phi rho g h d_max^2``, on one contact of the two
      smallest spheres (``k = m_min / 2 (pi / t_c)^2``), about ten times the
      mean contact force at the bottom; the largest resting overlaps measured
      sit 2-4 times below it. Refused when it reaches the smallest diameter."""
    import math as _math
    c, b = scene.contact, scene.bed
    d_min = scene.d_min
    mm = 1e3
    errors = []
    if scene.has_blade:
        push = scene.blade.speed * c.contact_time / _math.pi
        if push >= 0.25 * d_min:
            longest = 0.999 * 0.25 * d_min * _math.pi / scene.blade.speed  # printed to 3 digits: stay below
            errors.append(
                f"contact.contact_time = {c.contact_time:g} s is too soft for blade.speed = {scene.blade.speed:g} m/s: "
                f"a sphere the blade strikes is compressed by up to v_b t_c / pi = {push * mm:.3g} mm, and the pile "
                f"it pushes by up to about three times that, against a smallest radius of {0.5 * d_min * mm:.3g} mm: "
                f"spheres would pass through the blade. Use contact.contact_time <= {longest:.3g} s or a slower "
                f"blade.speed")
    g = scene.gravity
    k_min = 0.5 * scene.sphere_mass(d_min) * (_math.pi / c.contact_time) ** 2
    load = b.packing_fraction * b.density * g * scene.h * scene.d_max ** 2 / k_min
    if load >= d_min:
        longest = 0.999 * c.contact_time * _math.sqrt(d_min / load)
        errors.append(
            f"contact.contact_time = {c.contact_time:g} s is too soft for this bed: the weight of a column of its "
            f"depth ({scene.h * mm:.3g} mm) and one large sphere's cross-section on a contact of the smallest "
            f"spheres compresses it by about {load * mm:.3g} mm, more than their diameter ({d_min * mm:.3g} mm; "
            f"size ratio {scene.d_max / d_min:.3g}). Use contact.contact_time <= {longest:.3g} s, or a shallower "
            f"bed.depth_over_dL or smaller size ratio")
    return errors

