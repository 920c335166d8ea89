"""The bed-and-blade hard cases of the stability matrix: scenes derived from
the ``tiny`` preset (a few hundred particles, soft contacts t_c = 4 ms,
dt = t_c/20, a 0.4 m/s blade), run through the scene's own checks, then
settled and driven with a :class:`~bladeseg.studies.stability_measure.Watch`.

Bounds (``blade_limits``), from the scene's parameters only:

* overlap: below the smallest radius ``d_min / 2``. The blade and the wall
  are one sphere thick, with holes narrower than the smallest bed sphere
  (the scene's checks), and a linear spring has no hard core: a sphere
  compressed by its own radius against them has its centre at their
  surface and passes through. Beyond it the contact law no longer models
  touching spheres, whatever else holds. The estimates beside it (details):
  ``zeta_impact = v_b / omega <= v_b t_c / pi``, a sphere at rest struck by
  the blade (undamped linear spring, ``omega^2 = k_n / m_eff >= (pi/t_c)^2``),
  and ``zeta_load``, the load of a column of the bed's full depth and one
  large sphere's cross-section, ``phi rho g h d_max^2``, on one small-small
  contact (``k_min = m_min/2 (pi/t_c)^2``): about ten times the mean contact
  force at the bottom (a random packing spreads that column over about
  three contacts per sphere and four small-sphere cross-sections), the
  force-chain tail.
* speed scale ``v_ref = 2 v_b + sqrt(2 g (l_y - y_wall)) + v_el``: the
  blade reflects a sphere at rest at most at twice its speed (an elastic
  bounce off an infinitely heavy wall moving at v_b); a sphere falling from
  the top of the box, the highest it can be without stopping the run, lands
  at ``sqrt(2 g (l_y - y_wall))``; ``v_el = sqrt(2 E_el / m_min)`` is the
  speed of the lightest sphere given all the elastic energy the initial
  state stores (a bed settled under a softer contact law, or another
  gravity, stores some). Bound: the largest speed <= ``v_ref``.
* energy, settling only (nothing drives the bed): the largest gain <=
  ``omega dt`` (:func:`~bladeseg.studies.stability_measure.energy_gain_bound`).
"""
from __future__ import annotations

import functools
import math
import warnings

import numpy as np

from bladeseg import config as S
from bladeseg.build.engine_inputs import engine_inputs
from bladeseg.engine import Engine
from bladeseg.particles import ParticleArrays
from bladeseg.space import Box
from bladeseg.studies.stability_measure import Limit, Watch, energy_gain_bound, judge


class Refused(Exception):
    """The scene's checks refused the case up front (the reason names the key)."""


def case_scene(overrides) -> S.Scene:
    """The ``tiny`` preset with ``overrides``, validated; :class:`Refused` with
    the scene's reason (the dotted key first) when its checks refuse it.
    Warnings about legal but doubtful choices are returned in ``scene_notes``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            scene = S.preset("tiny").with_overrides(list(overrides))
        except ValueError as err:
            raise Refused(reason(str(err))) from None
    notes = [str(w.message).replace("scene 'tiny': ", "") for w in caught]
    return scene, notes


def reason(text: str) -> str:
    """A scene's refusal without the scene's name, one line: the first key first."""
    for prefix in ("scene 'tiny': ", "scene 'tiny' is not valid:"):
        if text.startswith(prefix):
            text = text[len(prefix):]
    parts = [p.strip()[2:] if p.strip().startswith("- ") else p.strip() for p in text.splitlines() if p.strip()]
    return "; ".join(parts)


def pair_elastic_energy(p: ParticleArrays, box: Box, kn_per_mass: np.ndarray, density: float,
                        infinite_kinematic: bool = True) -> float:
    """Normal-spring energy of every overlapping pair with a free sphere [J]
    (brute force over pairs, numpy; tangential springs are not carried into
    a new engine, so they store nothing)."""
    free = ~p.is_kinematic
    m = density * 4.0 / 3.0 * np.pi * p.radius ** 3
    total = 0.0
    for i in np.nonzero(free)[0]:
        d = box.minimum_image(p.position[i] - p.position)
        overlap = p.radius[i] + p.radius - np.linalg.norm(d, axis=1)
        j = np.nonzero((overlap > 0) & (np.arange(len(p)) != i) & (p.is_kinematic | (np.arange(len(p)) > i)))[0]
        if len(j) == 0:
            continue
        kin = p.is_kinematic[j]
        m_eff = np.where(kin & infinite_kinematic, m[i], m[i] * m[j] / (m[i] + m[j]))
        total += 0.5 * float((kn_per_mass[p.kind[i], p.kind[j]] * m_eff * overlap[j] ** 2).sum())
    return total


def blade_limits(scene: S.Scene, box: Box, e_el: float, moving: bool, watch: Watch, gain_bound: float | None):
    """The limits of a bed case (module docstring) from its scene and watch;
    ``gain_bound``: the energy gain's bound when the case settled (else None)."""
    g = float(np.linalg.norm(watch.engine.gravity))
    d_min, d_max = scene.d_min, scene.d_max
    m_min = scene.sphere_mass(d_min)
    v_el = math.sqrt(2.0 * e_el / m_min)
    v_b = scene.blade.speed if (moving and scene.has_blade) else 0.0
    v_ref = 2.0 * v_b + math.sqrt(2.0 * g * (box.ly - scene.wall_top)) + v_el
    kn_per_meff = scene.contact.kn_per_meff
    k_min = 0.5 * m_min * kn_per_meff
    estimates = dict(v_ref=v_ref, v_el=v_el, zeta_impact=v_b / math.sqrt(kn_per_meff),
                     zeta_load=scene.bed.packing_fraction * scene.bed.density * g * scene.h * d_max ** 2 / k_min)
    d_s = scene.bed.d_small
    limits = {
        "overlap": Limit(watch.max_overlap / d_s, 0.5 * d_min / d_s, "d_S",
                         "the smallest radius: beyond it spheres pass through the blade and the wall"),
        "speed": Limit(watch.max_speed / v_ref, 1.0, f"v_ref = {v_ref:.3g} m/s",
                       f"2 v_b + sqrt(2 g l_y) + v_el (v_el = {v_el:.3g} m/s)"),
        "energy": (Limit(watch.energy_gain, gain_bound, "largest E_kin + E_el",
                         "omega dt (settling, nothing drives the bed)") if gain_bound is not None else None),
    }
    return limits, estimates


TINY_SETTLE = 0.37
"""Seconds the shared ``tiny`` bed settles: its rest check (twice the insertion
grid's free-fall time, 0.17 s) plus 0.2 s of ring-down."""


def settled_tiny(settle_time: float, contact_time: float | None = None) -> ParticleArrays:
    """The ``tiny`` bed settled for ``settle_time`` with the blade at rest, once
    per process: the start of the cases that change only the blade, the step
    or gravity (each loads it under its own contact law and box). With a
    shorter ``contact_time`` the settled bed is relaxed under that contact
    law for 20 of its contact times first (a ring-down of
    ``epsilon^20`` = 1 %), so that the stiffer springs
    release the soft bed's overlaps before the case starts."""
    if contact_time is None or contact_time >= S.preset("tiny").contact.contact_time:
        return _settled(settle_time, None)
    return _settled(settle_time, float(contact_time))


@functools.lru_cache(maxsize=None)
def _settled(settle_time: float, contact_time) -> ParticleArrays:
    scene = S.preset("tiny")
    if contact_time is None:
        inputs = engine_inputs(scene)
        e = Engine(S.build_particles(scene), S.build_box(scene), inputs.contact, **inputs.engine_kwargs(False))
        e.step(int(round(settle_time / e.dt)))
    else:
        soft = _settled(settle_time, None)
        stiff = scene.with_overrides([f"contact.contact_time={contact_time!r}"])
        inputs = engine_inputs(stiff)
        e = Engine(soft, S.build_box(stiff), inputs.contact, **inputs.engine_kwargs(False))
        e.step(int(round(20 * contact_time / e.dt)))
    p = e.particles()
    e.close()
    return p


def run_bed_case(name: str, what: str, overrides, passes: float, settle: float | None = None,
                 reload_settle: float = TINY_SETTLE, stiffen: float | None = None, gravity_scale: float = 1.0,
                 headroom=None):
    """Build the case's scene (refused if its checks refuse it); with
    ``settle`` (seconds) settle its own bed from the insertion grid, watching
    the energy, else load the shared settled ``tiny`` bed; then drive the blade
    ``passes`` passes (fraction allowed). ``gravity_scale`` multiplies g once
    the blade starts; ``headroom(scene, duration)`` gives the box height above
    the bed for the driven phase (default: the scene's own)."""
    scene, notes = case_scene(overrides)
    inputs = engine_inputs(scene)
    kwargs = inputs.engine_kwargs(blade_moving=settle is None)
    box = S.build_box(scene)
    drive_steps = int(round(passes * scene.steps_per_pass)) if scene.has_blade else 0
    if headroom is not None:
        box = Box(box.lx, box.ly - scene.headroom + headroom(scene, drive_steps * scene.dt), box.lz)
    if settle is not None:
        with warnings.catch_warnings():  # the scene's notes are kept above
            warnings.simplefilter("ignore")
            particles = S.build_particles(scene)
    else:
        particles = settled_tiny(reload_settle, stiffen)
    kwargs["gravity"] = tuple(gravity_scale * np.asarray(kwargs["gravity"]))
    e = Engine(particles, box, inputs.contact, **kwargs)
    kn_table = e.state.kn_per_mass.to_numpy().astype(np.float64)
    e_el = pair_elastic_energy(particles, box, kn_table, scene.bed.density)
    watch = Watch(e)
    gain_bound = energy_gain_bound(e) if settle is not None else None
    details = {"particles": e.n, "free": e.n_free, "dt": e.dt, "notes": notes}
    try:
        if settle is not None:
            watch.run(int(round(settle / e.dt)), energy=True)
            details["overlap_settled_over_dS"] = e.max_overlap() / scene.bed.d_small
            if drive_steps:
                e.set_blade_velocity((0.0, 0.0, scene.blade.speed))
        if drive_steps:
            watch.run(drive_steps)
    finally:
        e.close()
    limits, derived = blade_limits(scene, box, e_el, drive_steps > 0, watch, gain_bound)
    details.update(derived)
    details["box_height"] = box.ly
    return judge(name, what, limits, watch.steps, watch.seconds, details)


def blade_headroom(scene: S.Scene, duration: float) -> float:
    """The headroom a thrown sphere needs: ``(2 v_b)^2 / 2g`` (it leaves the
    blade at most at 2 v_b), plus one large diameter (``Scene.launch_height``)."""
    return scene.launch_height


def weightless_headroom(scene: S.Scene, duration: float) -> float:
    """Near-zero gravity: a thrown sphere flies straight on, ``2 v_b`` times the
    driven duration, plus one large diameter."""
    return 2.0 * scene.blade.speed * duration + scene.bed.d_large


__all__ = ["Refused", "case_scene", "run_bed_case", "settled_tiny", "blade_headroom", "weightless_headroom",
           "pair_elastic_energy", "blade_limits"]
