"""Host-side (numpy) particle sets: what scenes build, snapshots store and the
engine loads. Columns follow the snapshot format: position (n,3) [m],
velocity (n,3) [m/s], angular_velocity (n,3) [rad/s], radius (n,) [m],
kind (n,) int32 with the codes of :mod:`bladeseg.kinds`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bladeseg import kinds as K


@dataclass
class ParticleArrays:
    position: np.ndarray
    radius: np.ndarray
    kind: np.ndarray
    velocity: np.ndarray | None = None
    angular_velocity: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.position = np.ascontiguousarray(self.position, dtype=np.float64).reshape(-1, 3)
        n = len(self.position)
        self.radius = np.ascontiguousarray(self.radius, dtype=np.float64).reshape(n)
        self.kind = np.ascontiguousarray(self.kind, dtype=np.int32).reshape(n)
        if self.velocity is None:
            self.velocity = np.zeros((n, 3))
        if self.angular_velocity is None:
            self.angular_velocity = np.zeros((n, 3))
        self.velocity = np.ascontiguousarray(self.velocity, dtype=np.float64).reshape(n, 3)
        self.angular_velocity = np.ascontiguousarray(self.angular_velocity, dtype=np.float64).reshape(n, 3)

    def __len__(self):
        return len(self.radius)

    def count(self, kind) -> int:
        return int(np.count_nonzero(self.kind == K.code(kind)))

    @property
    def is_kinematic(self) -> np.ndarray:
        return self.kind >= K.FIRST_KINEMATIC

    def subset(self, mask) -> "ParticleArrays":
        return ParticleArrays(self.position[mask], self.radius[mask], self.kind[mask],
                              self.velocity[mask], self.angular_velocity[mask], dict(self.meta))

    @staticmethod
    def concatenate(parts) -> "ParticleArrays":
        parts = list(parts)
        return ParticleArrays(
            np.concatenate([p.position for p in parts]), np.concatenate([p.radius for p in parts]),
            np.concatenate([p.kind for p in parts]), np.concatenate([p.velocity for p in parts]),
            np.concatenate([p.angular_velocity for p in parts]))
