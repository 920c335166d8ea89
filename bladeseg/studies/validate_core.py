"""What every validation case shares: the :class:`Check` it returns, zero
crossings and extrema of sampled curves, the round-off of the running
precision, the analytic linear spring-dashpot collision, and who owns a pair.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from bladeseg.config.sections import GRAVITY

G = GRAVITY
"""Gravity of the cases [m/s^2], the study's."""


@dataclass
class Check:
    case: str
    quantity: str
    expected: float
    measured: float
    tolerance: float          # relative unless ``absolute``
    absolute: bool = False
    at_least: bool = False    # a lower bound: passes when measured >= expected
    note: str = ""            # where the measured value was found (e.g. the worst phase)

    @property
    def error(self) -> float:
        if self.at_least:
            return max(0.0, self.expected - self.measured)
        diff = abs(self.measured - self.expected)
        return diff if self.absolute else diff / abs(self.expected)

    @property
    def passed(self) -> bool:
        return bool(np.isfinite(self.measured) and self.error <= self.tolerance)

    def to_dict(self):
        d = asdict(self)
        d.update(error=self.error, passed=self.passed)
        return d


def flag(case: str, quantity: str, condition) -> Check:
    """A yes/no precondition of a case (the scene did what it is meant to test)."""
    return Check(case, quantity, 1.0, float(bool(condition)), 0.0)


def zero_crossings(t, y):
    """Times where y changes sign, by linear interpolation between samples."""
    out = []
    for k in range(1, len(y)):
        if (y[k - 1] <= 0 < y[k]) or (y[k - 1] > 0 >= y[k]):
            out.append(t[k - 1] + (t[k] - t[k - 1]) * (0 - y[k - 1]) / (y[k] - y[k - 1]))
    return out


def extrema(t, y):
    """(time, |y|) of each local maximum of |y|, refined by the parabola through
    the sample and its two neighbours (uniform sampling)."""
    a = np.abs(np.asarray(y, float))
    h = t[1] - t[0]
    out = []
    for k in range(1, len(a) - 1):
        if a[k] >= a[k - 1] and a[k] > a[k + 1]:
            curv = a[k - 1] - 2 * a[k] + a[k + 1]
            off = 0.5 * (a[k - 1] - a[k + 1]) / curv if curv != 0 else 0.0
            out.append((t[k] + off * h, a[k] - 0.25 * (a[k - 1] - a[k + 1]) * off))
    return out


def round_off():
    """Relative round-off of the running precision (velocities and forces)."""
    from bladeseg import runtime
    return 1e-12 if runtime.ensure_init().precision == "f64" else 1e-5


def collision_impulses(contact_time: float, restitution: float, closing_speed: float, m_eff: float):
    """The analytic linear spring-dashpot collision (unclamped, k_n = m_eff
    ((pi/t_c)^2 + gamma^2), gamma = -ln(eps)/t_c): overlap
    zeta(t) = (v/w) exp(-gamma t) sin(w t), w = pi/t_c, for 0 <= t <= t_c.

    Returns (net normal impulse, integral of |f_n| dt, largest overlap). The
    force m_eff (k_n/m_eff zeta + 2 gamma zeta') equals -m_eff zeta'', so its
    integral between two times is a difference of zeta'; it is attractive
    after the inflection t* of zeta (zeta'' = 0 at tan(w t*) = 2 gamma w / (gamma^2 - w^2),
    pi/2 < w t* < pi) until t_c, where zeta' = -eps v."""
    gamma = -math.log(restitution) / contact_time
    w = math.pi / contact_time
    v = closing_speed

    def rate(t):  # zeta'(t)
        return v / w * math.exp(-gamma * t) * (w * math.cos(w * t) - gamma * math.sin(w * t))

    net = m_eff * (1.0 + restitution) * v
    t_star = (math.pi + math.atan(2 * gamma * w / (gamma * gamma - w * w))) / w if gamma > 0 else contact_time
    attractive = m_eff * (-restitution * v - rate(t_star))
    t_max = math.atan(w / gamma) / w if gamma > 0 else 0.5 * contact_time
    peak = v / w * math.exp(-gamma * t_max) * math.sin(w * t_max)
    return net, net + 2.0 * attractive, peak


def pair_owner(engine, tag_a: int, tag_b: int):
    """Tag of the particle whose neighbour row holds the pair (a, b) (the one
    that computes its force and keeps its history), or None when unlisted."""
    tag = engine.state.tag.to_numpy()
    index = engine.rows.index.to_numpy()
    count = engine.rows.count.to_numpy()
    pair = {tag_a, tag_b}
    for i in range(engine.n):
        for k in range(count[i]):
            if {int(tag[i]), int(tag[index[i, k]])} == pair:
                return int(tag[i])
    return None
