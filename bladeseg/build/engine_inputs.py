"""The one conversion from a scene to what the engine takes.

:func:`engine_inputs` turns the scene's sections (the configuration) into the
engine-side objects: the kind-pair contact tables
(:class:`~bladeseg.contact.ContactModel`), the compile-time physics switches
(:class:`~bladeseg.effects.Effects`), the gravity vector, the time step, the
density, the skin and the blade's speed. Every engine made from a scene (the
run, the settling, the benchmark) goes through it, so they agree.

Not imported by :mod:`bladeseg.build` itself: the contact model reuses the
scene's declared checks, and the scene description imports the builder.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Optional

from bladeseg.contact import ContactModel
from bladeseg.effects import Effects
from bladeseg.motion import BladeAxis
from bladeseg.sleep import SleepParams


@dataclass(frozen=True)
class EngineInputs:
    """What :class:`bladeseg.engine.Engine` takes from a scene, besides the
    particles and the box."""
    contact: ContactModel
    effects: Effects
    dt: float                                 # [s]
    density: float                            # particle material density [kg/m^3]
    gravity: tuple[float, float, float]       # [m/s^2], along -y
    skin: float                               # Verlet skin [m]
    blade_speed: float                        # v_b [m/s] along +z, once the blade moves
    kinematic_speed: float                    # fastest kinematic sphere [m/s] (0 without a blade)
    sleep: Optional[SleepParams] = None       # with effects.sleep: when particles at rest sleep
    blade_axis: Optional[BladeAxis] = None    # the annulus: the revolving blade's axis

    def engine_kwargs(self, blade_moving: bool = False) -> dict:
        """Keyword arguments of ``Engine(particles, box, contact, **kwargs)``;
        the blade stands still while the bed settles (``blade_moving=False``),
        and the bed settles awake: sleeping is on only with the blade moving."""
        sleeping = self.effects.sleep and blade_moving
        return dict(dt=self.dt, effects=replace(self.effects, sleep=sleeping), density=self.density,
                    blade_velocity=(0.0, 0.0, self.blade_speed if blade_moving else 0.0),
                    gravity=self.gravity, skin=self.skin, kinematic_speed=self.kinematic_speed,
                    sleep=self.sleep if sleeping else None, blade_axis=self.blade_axis)


def engine_inputs(scene) -> EngineInputs:
    """The engine inputs of ``scene``: contact coefficients from ``contact``,
    effects from ``effects`` (``kinematic`` on when a wall or a blade is
    built, ``images`` when the run writes a trajectory), ``dt = t_c /
    numerics.tc_over_dt``, gravity ``(0, -g, 0)`` (0
    with the effect off), ``numerics.skin``, ``blade.speed``, and with
    ``effects.sleep`` the ``[sleep]`` table in SI units (:func:`sleep_params`);
    in the annulus the blade revolves (``revolving``) about its axis at
    ``blade.speed`` at mid-channel."""
    c, e = scene.contact, scene.effects
    contact = ContactModel(c.contact_time, c.restitution, c.friction, c.normal_clamp, c.kinematic_mass)
    revolving = scene.annulus.enabled and scene.has_blade
    effects = Effects(gravity=e.gravity, friction=e.friction, rotation=e.rotation,
                      kinematic=scene.has_wall or scene.has_blade, images=scene.run.dump_every > 0,
                      sleep=e.sleep, revolving=revolving)
    axis = None
    if revolving:  # blade.speed holds at mid-channel
        ch = scene.channel
        axis = BladeAxis(ch.cx, ch.cz, ch.r_mid)
    fastest = scene.blade_end_speed if scene.has_blade else 0.0
    return EngineInputs(contact=contact, effects=effects, dt=scene.dt, density=scene.bed.density,
                        gravity=(0.0, -scene.gravity, 0.0), skin=scene.numerics.skin,
                        blade_speed=scene.blade.speed, kinematic_speed=fastest,
                        sleep=sleep_params(scene) if e.sleep else None, blade_axis=axis)


def sleep_params(scene) -> SleepParams:
    """The scene's ``[sleep]`` table in SI units: speeds in ``sqrt(g d_mean)``,
    times in ``sqrt(d_mean / g)``, forces in ``m g`` (per unit mass: ``g``),
    distances in ``h``."""
    sl, g, d = scene.sleep, scene.gravity, scene.d_mean
    return SleepParams(speed=sl.speed * math.sqrt(g * d), calm_time=sl.calm_time * math.sqrt(d / g),
                       force_change=sl.force_change * g, wake_ahead=sl.wake_ahead * scene.h,
                       wake_behind=sl.wake_behind * scene.h)
