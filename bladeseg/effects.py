"""The physics a scene asks for (spec section 5).

Every switch is a compile-time constant of the kernels (``ti.static``): an
effect that is off is not compiled, and the fields it would need (angular
velocities, torques, tangential history) are never allocated.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields


@dataclass(frozen=True)
class Effects:
    """The engine's compile-time physics switches. The configuration is the
    scene's :class:`bladeseg.config.EffectsSpec`; from a scene, build them with
    :func:`bladeseg.build.engine_inputs.engine_inputs` (``kinematic`` is on
    when the scene has a wall or a blade)."""
    gravity: bool = True
    friction: bool = True     # tangential spring with history + Coulomb limit
    rotation: bool = True     # angular velocities and torques
    kinematic: bool = True    # prescribed-motion particles (wall, blade)
    # Not physics: count each particle's periodic wraps in x and z (the image
    # flags of the trajectory dump); on only when a scene writes one.
    images: bool = False
    # Particles at rest sleep: not integrated, their mutual contacts not
    # evaluated (bladeseg.sleep); the engine then needs SleepParams.
    sleep: bool = False
    # The blade revolves about a vertical axis (the annulus) instead of
    # translating; the engine then needs its BladeAxis.
    revolving: bool = False

    @classmethod
    def names(cls):
        return [f.name for f in fields(cls)]

    def enabled(self):
        return [k for k, v in asdict(self).items() if v]

    def __str__(self):
        return ", ".join(f"{k}={'on' if v else 'off'}" for k, v in asdict(self).items())
