"""Contact parameters of the linear spring-dashpot model (spec section 2).

Host-side (numpy) counterparts of the kernels' laws: coefficients from a
contact time and a restitution coefficient, and the per kind-pair tables the
kernels read. Parameters are keyed by particle kind pair, HOOMD-style::

    model = ContactModel(contact_time=5e-4, restitution=0.8, friction=0.4)
    model.friction_of["large", "wall"] = 0.5
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bladeseg import kinds as K

TANGENTIAL_RATIO = 2.0 / 7.0  # k_t / k_n and gamma_t / gamma_n, as in the study


def damping_rate(contact_time: float, restitution: float) -> float:
    """gamma_n = -ln(epsilon) / t_c  [1/s]."""
    return -math.log(restitution) / contact_time


def stiffness_per_mass(contact_time: float, restitution: float) -> float:
    """k_n / m_eff = (pi / t_c)^2 + gamma_n^2  [1/s^2]: every pair then has the
    same contact duration t_c and restitution epsilon whatever its masses."""
    g = damping_rate(contact_time, restitution)
    return (math.pi / contact_time) ** 2 + g * g


class PairTable:
    """A symmetric table keyed by kind pairs: ``table["small", "wall"] = 0.4``."""

    def __init__(self, default: float):
        self.values = np.full((K.N_KINDS, K.N_KINDS), float(default))

    def __setitem__(self, pair, value):
        a, b = (K.code(p) for p in pair)
        self.values[a, b] = self.values[b, a] = float(value)

    def __getitem__(self, pair):
        a, b = (K.code(p) for p in pair)
        return float(self.values[a, b])


@dataclass
class ContactModel:
    contact_time: float = 0.5e-3
    restitution: float = 0.8
    friction: float = 0.4
    normal_clamp: bool = False
    kinematic_mass: str = "infinite"  # or "sphere": wall/blade spheres' own mass enters m_eff
    friction_of: PairTable = field(init=False)
    contact_time_of: PairTable = field(init=False)
    restitution_of: PairTable = field(init=False)

    def __post_init__(self):
        validate_contact(self.contact_time, self.restitution, self.friction)
        if self.kinematic_mass not in ("infinite", "sphere"):
            raise ValueError("kinematic_mass must be 'infinite' or 'sphere', "
                             f"got {self.kinematic_mass!r}")
        self.friction_of = PairTable(self.friction)
        self.contact_time_of = PairTable(self.contact_time)
        self.restitution_of = PairTable(self.restitution)

    def tables(self):
        """(k_n/m_eff, gamma_n, mu) as (N_KINDS, N_KINDS) arrays for the kernels."""
        tc, eps, mu = self.contact_time_of.values, self.restitution_of.values, self.friction_of.values
        for a in range(K.N_KINDS):
            for b in range(K.N_KINDS):
                validate_contact(tc[a, b], eps[a, b], mu[a, b],
                                 where=f" for the pair ({K.NAMES[a]}, {K.NAMES[b]})")
        gamma = -np.log(eps) / tc
        return (np.pi / tc) ** 2 + gamma ** 2, gamma, mu.copy()

    @property
    def shortest_contact_time(self) -> float:
        return float(self.contact_time_of.values.min())


def validate_contact(contact_time, restitution, friction, where=""):
    if not (np.isfinite(contact_time) and contact_time > 0):
        raise ValueError(f"contact_time t_c must be a positive number of seconds{where}, got {contact_time!r}")
    if not (np.isfinite(restitution) and 0 < restitution <= 1):
        raise ValueError(f"restitution epsilon must be in (0, 1]{where}, got {restitution!r}")
    if not (np.isfinite(friction) and friction >= 0):
        raise ValueError(f"friction coefficient mu must be >= 0{where}, got {friction!r}")
