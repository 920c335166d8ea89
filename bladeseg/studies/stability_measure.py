"""What every hard case of the stability matrix measures, and how a measured
limit is held against its bound (:mod:`bladeseg.studies.stability`).

A :class:`Watch` steps an engine and samples, every ``t_c / 5`` of simulated
time (at most every step), the largest contact overlap and the largest speed
of a free particle and, in the phases where nothing drives the system, up to
:data:`ENERGY_SAMPLES` times its mechanical energy. An overlap peak (a half
sine of duration t_c) then lies within ``t_c / 10`` of a sample, which sees it
to within ``1 - cos(pi / 10)`` = 5 %.

The energy (:func:`energy_parts`): translational and rotational kinetic
energy at the stored velocities, gravitational energy ``-m g . x``, the normal
springs ``k_n zeta^2 / 2`` and the tangential springs ``k_t |beta|^2 / 2``, all
in f64. Symplectic Euler stores velocities half a step behind the positions;
read that way the energy of a contact oscillates about the conserved (shadow)
energy with a relative amplitude of ``omega dt / 2`` per contact, ``omega =
sqrt(k_n / m_eff)`` (the harmonic oscillator's modified energy
``(v^2 + omega^2 x^2 - omega^2 dt x v) / 2``). In a system that nothing drives,
gravity, dashpots and Coulomb sliding only remove energy (free fall under
symplectic Euler loses ``g^2 dt^2 / 2`` per step), so the largest *gain* of
the sampled energy over any interval is at most one trough-to-peak swing,
``omega dt`` times the largest energy held in motion and springs
(:func:`energy_gain_bound`). A driven phase (a moving blade does work) has no
such bound and reports none.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from bladeseg import kinds as K
from bladeseg.config.sections import TANGENTIAL_RATIO

SAMPLES_PER_CONTACT = 5
"""Samples per contact time (at most one per step)."""
ENERGY_SAMPLES = 200
"""Energy samples per phase at most (each reads every field back)."""


@dataclass
class Layout:
    """The per-particle constants in the engine's current (cell) order; they
    are permuted only at a neighbour rebuild, so one read serves until then."""
    rebuilds: int
    kind: np.ndarray
    free: np.ndarray
    mass: np.ndarray
    radius: np.ndarray

    @classmethod
    def of(cls, engine, last: "Layout | None" = None) -> "Layout":
        if last is not None and last.rebuilds == engine.stats.rebuilds:
            return last
        s = engine.state
        kind = s.kind.to_numpy()
        return cls(engine.stats.rebuilds, kind, kind < K.FIRST_KINEMATIC, s.mass.to_numpy().astype(np.float64),
                   s.radius.to_numpy().astype(np.float64))


def energy_parts(engine, layout: Layout | None = None) -> tuple[float, float, float]:
    """(kinetic, gravitational, elastic) energy of the free particles [J]; see the module docstring."""
    s, rows = engine.state, engine.rows
    layout = Layout.of(engine, layout)
    kind, free, m, r = layout.kind, layout.free, layout.mass, layout.radius
    v = s.velocity.to_numpy().astype(np.float64)
    x = s.position.to_numpy()
    kinetic = 0.5 * float((m[free] * (v[free] ** 2).sum(1)).sum())
    if s.rotation:
        w = s.angular_velocity.to_numpy().astype(np.float64)
        kinetic += 0.5 * float((0.4 * m * r * r)[free] @ (w[free] ** 2).sum(1))
    potential = -float(m[free] @ (x[free] @ engine.gravity)) if s.gravity else 0.0
    count, index = rows.count.to_numpy(), rows.index.to_numpy()
    owner = np.repeat(np.arange(engine.n), count)
    slot = np.arange(len(owner)) - np.repeat(np.cumsum(count) - count, count)
    partner = index[owner, slot]
    overlap = r[owner] + r[partner] - np.linalg.norm(engine.box.minimum_image(x[owner] - x[partner]), axis=1)
    touching = overlap > 0
    kinematic = kind[partner] >= K.FIRST_KINEMATIC
    m_eff = np.where(kinematic & s.kinematic_infinite, m[owner], m[owner] * m[partner] / (m[owner] + m[partner]))
    k_n = s.kn_per_mass.to_numpy()[kind[owner], kind[partner]].astype(np.float64) * m_eff
    elastic = 0.5 * float((k_n * overlap ** 2)[touching].sum())
    if s.friction:
        beta = rows.history.to_numpy().astype(np.float64)[owner, slot]
        elastic += 0.5 * float((TANGENTIAL_RATIO * k_n * (beta ** 2).sum(1))[touching].sum())
    return kinetic, potential, elastic


def energy_gain_bound(engine) -> float:
    """``omega dt`` of the stiffest pair: the largest relative gain of the
    sampled energy a system that nothing drives may show (module docstring)."""
    return math.sqrt(float(engine.state.kn_per_mass.to_numpy().max())) * engine.dt


@dataclass
class Watch:
    """Running limits of one engine: step it with :meth:`run`, read the maxima."""
    engine: object
    max_overlap: float = 0.0
    max_speed: float = 0.0
    energy_gain: float = 0.0          # largest rise of E over any sampled interval, / largest E_kin + E_el
    energy_samples: int = 0
    steps: int = 0
    seconds: float = 0.0
    _layout: Layout | None = field(default=None, repr=False)
    _energy_every: int = field(default=1, repr=False)
    _samples: int = field(default=0, repr=False)
    _lowest: float = field(default=math.inf, repr=False)
    _largest_moving: float = field(default=0.0, repr=False)
    _largest_rise: float = field(default=0.0, repr=False)

    @property
    def stride(self) -> int:
        e = self.engine
        return max(1, int(e.contact.shortest_contact_time / e.dt / SAMPLES_PER_CONTACT))

    def sample(self, energy: bool):
        e = self.engine
        self.max_overlap = max(self.max_overlap, e.max_overlap())
        self._layout = Layout.of(e, self._layout)
        v = e.state.velocity.to_numpy().astype(np.float64)
        self.max_speed = max(self.max_speed, float(np.sqrt((v[self._layout.free] ** 2).sum(1)).max()))
        self._samples += 1
        if energy and (self._samples - 1) % self._energy_every == 0:
            kinetic, potential, elastic = energy_parts(e, self._layout)
            total, moving = kinetic + potential + elastic, kinetic + elastic
            self._lowest = min(self._lowest, total)
            self._largest_rise = max(self._largest_rise, total - self._lowest)
            self._largest_moving = max(self._largest_moving, moving)
            self.energy_samples += 1
            if self._largest_moving > 0:
                self.energy_gain = self._largest_rise / self._largest_moving

    def run(self, steps: int, energy: bool = False):
        """Advance ``steps`` steps, sampling every :attr:`stride` steps (and now).
        ``energy``: also sample the mechanical energy (phases nothing drives)."""
        t0 = time.perf_counter()
        self._energy_every = max(1, int(steps) // (self.stride * ENERGY_SAMPLES))
        self._samples = 0
        if self.steps == 0:
            self.sample(energy)
        left = int(steps)
        while left > 0:
            n = min(self.stride, left)
            self.engine.step(n)
            left -= n
            self.steps += n
            self.sample(energy)
        self.seconds += time.perf_counter() - t0
        if energy:  # a driven phase next starts its own reference
            self._lowest = math.inf


@dataclass
class Limit:
    """One measured limit against its bound (``bound`` None: not bounded in
    this case; ``lower``: the bound is a least value, not a largest)."""
    measured: float
    bound: float | None
    scale: str = ""           # what the measured value is divided by, in words
    derivation: str = ""      # where the bound comes from, in one line
    lower: bool = False

    @property
    def within(self) -> bool:
        if self.bound is None:
            return True
        if not math.isfinite(self.measured):
            return False
        return self.measured >= self.bound if self.lower else self.measured <= self.bound

    def describe(self, name: str) -> str:
        return f"{name} {self.measured:.3g} {'<' if self.lower else '>'} {self.bound:.3g}"


@dataclass
class Outcome:
    """What one case did: stable within its bounds, refused up front, out of
    bounds, or failed (the engine stopped with an error). ``overlap``,
    ``speed`` and ``energy`` are the matrix's columns; ``checks`` the case's
    own further limits (momentum, crossings, an order of convergence...)."""
    case: str
    what: str
    verdict: str                      # "stable" | "refused" | "out of bounds" | "failed"
    reason: str = ""
    overlap: Limit | None = None      # max overlap / d_S (or the case's stated scale)
    speed: Limit | None = None        # largest speed / the case's speed scale
    energy: Limit | None = None       # relative energy drift or gain
    checks: dict = field(default_factory=dict)
    steps: int = 0
    wall_seconds: float = 0.0
    details: dict = field(default_factory=dict)

    def limits(self) -> dict:
        """Every limit of the case by name, the columns first."""
        named = {"overlap": self.overlap, "speed": self.speed, "energy": self.energy}
        named.update(self.checks)
        return {k: v for k, v in named.items() if v is not None}

    def to_dict(self) -> dict:
        return asdict(self)


def judge(case: str, what: str, limits: dict, steps: int, seconds: float, details=None, checks=None) -> Outcome:
    """The outcome of a case that ran: stable when every limit is within its bound."""
    out = Outcome(case, what, "stable", checks=dict(checks or {}), steps=steps, wall_seconds=seconds,
                  details=dict(details or {}), **limits)
    broken = [(name, lim) for name, lim in out.limits().items() if not lim.within]
    if broken:
        out.verdict = "out of bounds"
        out.reason = "; ".join(lim.describe(name) for name, lim in broken)
    return out
