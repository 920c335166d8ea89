"""Checks of the geometry beyond the periodic slab: an inclined blade and
the annulus (:mod:`bladeseg.build.annulus`). Every message starts with the
dotted key to change; called from :func:`bladeseg.config.checks.consistency_errors`."""
from __future__ import annotations

from bladeseg.build import blade_layout
from bladeseg.build import annulus as annulus_layout

REL_TOL = 1e-9


def inclination_errors(scene) -> list[str]:
    """An inclined blade's streamwise footprint, with the blade window's
    margins on both sides, must leave bed outside the window: the run measures
    only there."""
    if not scene.has_blade or scene.blade.inclination == 0.0:
        return []
    if scene.effects.sleep:
        return [f"effects.sleep does not combine with blade.inclination = {scene.blade.inclination:g} deg: the "
                f"wake zone that keeps particles near the blade awake follows one streamwise position, and an "
                f"inclined blade spans several; use a vertical blade (blade.inclination = 0) with sleeping"]
    behind, ahead = footprint(scene)
    reach = ahead - behind
    r = scene.record
    window = (r.region_behind + r.region_ahead) * scene.h + reach
    if window >= scene.L_z * (1.0 - REL_TOL):
        return [f"blade.inclination = {scene.blade.inclination:g} deg leans the blade over {reach * 1e3:.3g} mm "
                f"along z; with the blade window's margins ({r.region_behind:g} h behind, {r.region_ahead:g} h "
                f"ahead) that covers all of L_z = {scene.L_z * 1e3:.3g} mm and leaves no bed to measure: use a "
                f"smaller inclination or a longer domain.length_over_h"]
    return []


def footprint(scene) -> tuple[float, float]:
    """The blade's streamwise footprint [m] behind (<= 0) and ahead (>= 0) of
    its top row, as measurements see it: in the annulus, a row's lean is a
    distance at its own radius, so along the mid-channel arc it is longest at
    the innermost row (scaled by ``r_mid / r``)."""
    layout = blade_layout(scene)
    behind, ahead = layout.footprint_from_top()
    if scene.annulus.enabled:
        ch = scene.channel
        stretch = ch.r_mid / (ch.r_inner + 0.5 * layout.sx)
        return behind * stretch, ahead * stretch
    return behind, ahead


def annulus_errors(scene) -> list[str]:
    """The annulus: its walls in order, a channel two neighbour cells wide,
    side walls and bottom without holes a bed sphere passes through, and no
    sleeping (its wake zone is a slab's)."""
    a = scene.annulus
    if not a.enabled:
        return []
    mm = 1e3
    if a.outer_diameter <= a.inner_diameter * (1.0 + REL_TOL):
        return [f"annulus.outer_diameter = {a.outer_diameter:g} m must exceed annulus.inner_diameter = "
                f"{a.inner_diameter:g} m (the channel lies between them)"]
    errors = []
    if not scene.has_wall:
        errors.append("effects.wall = false leaves the annulus without its walls and bottom: nothing would hold "
                      "the bed; keep effects.wall on with annulus.enabled")
    if scene.L_x < scene.min_width * (1.0 - REL_TOL):
        errors.append(
            f"annulus.outer_diameter - annulus.inner_diameter = {2 * scene.L_x * mm:.2f} mm gives a channel "
            f"{scene.L_x * mm:.2f} mm wide, narrower than the two neighbour cells the engine needs "
            f"({scene.min_width * mm:.2f} mm)")
    if scene.effects.sleep:
        errors.append("effects.sleep does not combine with annulus.enabled: the wake zone that keeps particles "
                      "near the blade awake is measured along the slab's z; switch one off")
    if scene.has_wall and not errors:
        half = 0.5 * scene.d_min
        for name, rows in (("bottom", annulus_layout.bottom_rings(scene)),
                           ("side walls", annulus_layout.side_walls(scene))):
            if rows.hole_radius >= half:
                errors.append(
                    f"wall.diameter = {scene.wall.diameter * mm:.2f} mm: the annulus's {name} "
                    f"{'has' if name == 'bottom' else 'have'} holes a sphere "
                    f"of radius {rows.hole_radius * mm:.2f} mm passes through, and the smallest bed sphere has "
                    f"radius {half * mm:.2f} mm; use a smaller wall.diameter")
    return errors
