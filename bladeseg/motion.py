"""Prescribed motion of the blade: the anchors and velocities the kernels
place kinematic spheres from (kernels/integrate.py).

A translating blade (the slab) moves as ``anchor + velocity t``. A revolving
blade (the annulus, the ``revolving`` effect) turns about a vertical axis
through ``(cx, cz)`` at the angular speed that gives the prescribed blade
speed at the reference radius ``r_ref``: its position is the anchor turned by
``omega t``, towards increasing ``theta = atan2(z - cz, x - cx)`` (the
convention of :class:`bladeseg.space.AnnulusChannel`). Either way the
position is a function of the step count, so it carries no drift.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bladeseg import kinds as K
from bladeseg.sleep import blade_path

__all__ = ["BladeAxis", "revolve", "revolving_motion", "prescribe_blade"]


@dataclass(frozen=True)
class BladeAxis:
    """The vertical axis a revolving blade turns about [m], and the radius at
    which its prescribed speed (``blade_velocity[2]``) holds."""
    cx: float
    cz: float
    r_ref: float

    def __post_init__(self):
        if not (np.isfinite([self.cx, self.cz, self.r_ref]).all() and self.r_ref > 0):
            raise ValueError(f"a blade axis needs a finite centre and a positive reference radius, got {self}")

    @property
    def centre(self) -> np.ndarray:
        return np.array([self.cx, 0.0, self.cz])

    def omega(self, blade_velocity) -> float:
        """Angular speed [rad/s] of the blade, from its speed at ``r_ref``."""
        return float(np.asarray(blade_velocity, dtype=np.float64).reshape(3)[2]) / self.r_ref


def revolve(offset, phi) -> np.ndarray:
    """Offsets ``(n, 3)`` from the axis turned by ``phi`` [rad] about it
    (``x, z`` mixed exactly as the kernel mixes them)."""
    d = np.asarray(offset, dtype=np.float64)
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([d[:, 0] * c - d[:, 2] * s, d[:, 1], d[:, 0] * s + d[:, 2] * c], axis=1)


def revolving_motion(axis: BladeAxis, blade_velocity, position, time: float):
    """``(anchor, prescribed, velocity, angular_velocity)`` of blade spheres
    standing at ``position (n, 3)`` at ``time``: the anchor is where each stood
    at t = 0, ``prescribed`` holds the rotation ``(0, omega, 0)`` the kernel
    reads, and the rigid body's velocity ``omega x (p - c)`` and spin
    ``(0, -omega, 0)`` (about ``+y``, turning ``theta`` forward) enter the contacts."""
    omega = axis.omega(blade_velocity)
    c = axis.centre
    d = np.asarray(position, dtype=np.float64) - c
    n = len(d)
    anchor = c + revolve(d, -omega * time)
    prescribed = np.tile([0.0, omega, 0.0], (n, 1))
    velocity = np.stack([-omega * d[:, 2], np.zeros(n), omega * d[:, 0]], axis=1)
    spin = np.tile([0.0, -omega, 0.0], (n, 1))
    return anchor, prescribed, velocity, spin


def prescribe_blade(engine):
    """Write ``engine.blade_velocity`` into the blade spheres' prescribed motion
    from the engine's current time on, each continuing from where it stands."""
    s = engine.state
    kind = s.kind.to_numpy()
    blade = kind == K.BLADE
    v = s.velocity.to_numpy()
    pv = s.prescribed_velocity.to_numpy()
    anchor = s.anchor.to_numpy()
    pos = s.position.to_numpy()
    if s.revolving:
        a, prescribed, velocity, spin = revolving_motion(engine.blade_axis, engine.blade_velocity,
                                                         pos[blade], engine.time)
        anchor[blade], pv[blade], v[blade] = a, prescribed, velocity
        if s.rotation:
            w = s.angular_velocity.to_numpy()
            w[blade] = spin
            s.angular_velocity.from_numpy(w)
    else:
        v[blade] = engine.blade_velocity
        pv[blade] = engine.blade_velocity
        if s.images:  # from the unwrapped position, so the blade's image flags continue their count
            box = engine.box
            pos = pos + s.image.to_numpy() * np.array([box.lx, box.ly, box.lz])
        anchor[blade] = pos[blade] - engine.blade_velocity * engine.time
    s.velocity.from_numpy(v)
    s.prescribed_velocity.from_numpy(pv)
    s.anchor.from_numpy(anchor)
    if s.sleep:
        engine.blade_path = blade_path(kind, anchor, pv)
