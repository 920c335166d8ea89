"""Properties of the contact law on random pairs (hypothesis), through the
engine's own pair-force kernel (``kernels.forces.compute_forces``) and step.

One two-particle engine per module (friction, rotation, no gravity) is
compiled once; every example reloads its particles, contact coefficients and
tangential history into it. A pair is drawn as radii and kinds, the normal
``n`` (from B to A), the overlap, velocities, spins and the stretch of the
tangential spring (in the tangent plane, with a small normal part, as a
previous step leaves it), t_c (10 to 100 steps), epsilon and mu.

Properties, each in the session's precision (``--precision``):
  * Newton's third law exactly: the force on B is minus the force on A, bit
    for bit, and the same bits whichever particle owns the pair's row
    (evaluates the law); torques are those of -f_t and f_t applied at the
    contact point, R_A and R_B from the centres.
  * the Coulomb cone: ``|f_t| <= mu f_n`` whenever f_n is repulsive.
  * no energy gain in an isolated collision with epsilon < 1 (see
    :func:`energy_bound`).
  * invariance under rotating and translating both particles.
"""
from dataclasses import dataclass, replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bladeseg import kinds as K
from bladeseg import runtime
from bladeseg.contact import TANGENTIAL_RATIO, ContactModel
from bladeseg.effects import Effects
from bladeseg.engine import Engine
from bladeseg.kernels import forces as kf
from bladeseg.particles import ParticleArrays
from bladeseg.space import Box, wrap_periodic
from strategies import examples, rotations, unit_vectors, vectors

pytestmark = pytest.mark.physics

DT = 1e-5
R_MIN, R_MAX = 1e-3, 4e-3
DENSITY = 2500.0
BOX = Box(0.1, 0.1, 0.1)
CELL_CENTRE = np.array([0.055, 0.055, 0.055])
"""Centre of one neighbour cell (10 mm cells): both particles of a pair placed
around it share the cell, so their order in the engine is their order in the
input, and swapping the input swaps the owner of the pair's row."""
EPS64 = np.finfo(np.float64).eps


def eps_real() -> float:
    return float(np.finfo(runtime.current().np_real).eps)


def centre_line(x: np.ndarray) -> np.ndarray:
    """The unit normal from B to A as the kernel sees it: from the stored f64
    positions (rounding them moves n by up to ~ eps L / |x_A - x_B|, tens of
    ulp for a pair 3 mm apart at 5 cm from the origin)."""
    d = BOX.minimum_image(x[0] - x[1])
    return d / np.linalg.norm(d)


@pytest.fixture(scope="module")
def engine():
    p = ParticleArrays([[0.02, 0.05, 0.05], [0.08, 0.05, 0.05]], [R_MAX, R_MAX], [K.SMALL, K.LARGE])
    e = Engine(p, BOX, ContactModel(), dt=DT, density=DENSITY,
               effects=Effects(gravity=False, friction=True, rotation=True, kinematic=False))
    yield e
    e.close()


@dataclass(frozen=True)
class Pair:
    """Two spheres A (index 0) and B (index 1), A on the +n side of B."""
    radius: np.ndarray
    kind: np.ndarray
    n: np.ndarray            # unit, from B to A
    overlap: float           # R_A + R_B - |x_A - x_B| [m]
    velocity: np.ndarray     # (2, 3) [m/s]
    spin: np.ndarray         # (2, 3) [rad/s]
    stretch: np.ndarray      # beta_AB, the tangential spring seen from A [m]
    contact_time: float
    restitution: float
    friction: float

    def positions(self, centre) -> np.ndarray:
        half = 0.5 * (self.radius.sum() - self.overlap) * self.n
        x = np.array([centre + half, centre - half])
        x[:, 0] = wrap_periodic(x[:, 0], BOX.lx)
        x[:, 2] = wrap_periodic(x[:, 2], BOX.lz)
        return x

    def rotated(self, r: np.ndarray) -> "Pair":
        return replace(self, n=r @ self.n, velocity=self.velocity @ r.T, spin=self.spin @ r.T,
                       stretch=r @ self.stretch)

    @property
    def mass(self) -> np.ndarray:
        return DENSITY * 4.0 / 3.0 * np.pi * self.radius ** 3

    @property
    def m_eff(self) -> float:
        m = self.mass
        return float(m[0] * m[1] / m.sum())

    @property
    def gamma_n(self) -> float:
        return -np.log(self.restitution) / self.contact_time

    @property
    def omega(self) -> float:
        """sqrt(k_n / m_eff) = sqrt((pi / t_c)^2 + gamma_n^2) [1/s]."""
        return float(np.sqrt((np.pi / self.contact_time) ** 2 + self.gamma_n ** 2))

    def force_scale(self) -> float:
        """The largest size the law's terms can have [N]: the normal spring and
        dashpot, the tangential spring (stretch advanced one step) and dashpot,
        at the largest surface speed |V| <= |v_A - v_B| + R_A |w_A| + R_B |w_B|."""
        k_n = self.omega ** 2 * self.m_eff
        speed = np.linalg.norm(self.velocity[0] - self.velocity[1]) + float(
            self.radius @ np.linalg.norm(self.spin, axis=1))
        dashpot = 2.0 * self.gamma_n * self.m_eff * speed
        tangential = TANGENTIAL_RATIO * (k_n * (np.linalg.norm(self.stretch) + speed * DT) + dashpot)
        return k_n * self.overlap + dashpot + tangential


@st.composite
def pairs(draw, max_overlap=0.1):
    """Random touching pairs; ``max_overlap``: of the smaller diameter."""
    radius = np.array([draw(st.floats(R_MIN, R_MAX)), draw(st.floats(R_MIN, R_MAX))])
    kind = np.array([draw(st.sampled_from((K.SMALL, K.LARGE))) for _ in range(2)])
    n = draw(unit_vectors())
    overlap = draw(st.floats(1e-4, max_overlap)) * 2.0 * radius.min()
    velocity = np.array([draw(vectors(2.0)), draw(vectors(2.0))])
    spin = np.array([draw(vectors(400.0)), draw(vectors(400.0))])
    # the spring as a previous step leaves it: in the previous tangent plane,
    # up to 5 times the overlap long (Coulomb allows 3.5 mu overlaps)
    t = draw(vectors(1.0))
    t = t - t.dot(n) * n
    length = draw(st.floats(0.0, 5.0)) * overlap
    tilt = draw(st.floats(-0.05, 0.05))
    stretch = length * (t / np.linalg.norm(t) + tilt * n) if np.linalg.norm(t) > 1e-3 else np.zeros(3)
    return Pair(radius, kind, n, overlap, velocity, spin, stretch,
                contact_time=DT * draw(st.floats(10.0, 100.0)), restitution=draw(st.floats(0.05, 1.0)),
                friction=draw(st.floats(0.0, 1.5)))


@dataclass
class PairForces:
    force: np.ndarray    # (2, 3): on A, on B
    torque: np.ndarray   # (2, 3)
    owner: int           # 0: A owns the pair's row, 1: B


def load(e: Engine, pair: Pair, positions: np.ndarray, first: int = 0):
    """Put ``pair`` into engine ``e`` (``first``: which of A, B is particle 0),
    with its coefficients and the spring stretch on the row that lists it.
    Returns the physical particle (0 = A) of each tag."""
    order = [first, 1 - first]
    e.contact = ContactModel(pair.contact_time, pair.restitution, pair.friction)
    e._load(ParticleArrays(positions[order], pair.radius[order], pair.kind[order], pair.velocity[order],
                           pair.spin[order]))
    e.step_count = 0
    e.rebuild()
    count = e.rows.count.to_numpy()
    rows = np.nonzero(count)[0]
    assert list(count[rows]) == [1], "the pair must be listed once"
    owner_tag = int(e.state.tag.to_numpy()[rows[0]])
    history = e.rows.history.to_numpy()
    sign = 1.0 if order[owner_tag] == 0 else -1.0  # beta_BA = -beta_AB
    history[rows[0], 0] = sign * pair.stretch
    e.rows.history.from_numpy(history.astype(runtime.current().np_real))
    return order, order[owner_tag]


def pair_forces(e: Engine, pair: Pair, positions: np.ndarray, first: int = 0) -> PairForces:
    """Force and torque on A and B from one evaluation of the pair force kernel."""
    order, owner = load(e, pair, positions, first)
    kf.compute_forces(e.state, e.rows, e.dt)
    internal = np.argsort(e.state.tag.to_numpy())  # internal index of each tag
    physical = internal[np.argsort(order)]          # internal index of A, of B
    force = e.state.force.to_numpy()[physical].astype(np.float64)
    torque = e.state.torque.to_numpy()[physical].astype(np.float64)
    return PairForces(force, torque, owner)


@settings(max_examples=examples(80))
@given(pair=pairs())
def test_newtons_third_law_holds_bitwise_whichever_particle_owns_the_pair(engine, pair):
    """f_B = -f_A exactly, and the law evaluated from B's row gives A the same
    bits as from A's: n_BA = -n_AB, V_BA = -V_AB and beta_BA = -beta_AB are
    exact negations in floating point, so the evaluation is antisymmetric to
    the last bit. Torques: T_A = -R_A n x f_A and T_B = -R_B n x f_t (the
    force -f_t at +R_B n from B), to a few roundings of n and the products."""
    x = pair.positions(CELL_CENTRE)
    from_a, from_b = pair_forces(engine, pair, x, first=0), pair_forces(engine, pair, x, first=1)
    assert (from_a.owner, from_b.owner) == (0, 1)
    for got in (from_a, from_b):
        np.testing.assert_array_equal(got.force[1], -got.force[0])
    np.testing.assert_array_equal(from_a.force, from_b.force)
    np.testing.assert_array_equal(from_a.torque, from_b.torque)
    f, t, n = from_a.force[0], from_a.torque, centre_line(x)
    tol = 8.0 * eps_real() * pair.radius.max() * np.linalg.norm(f) + np.finfo(float).tiny
    np.testing.assert_allclose(t[0], -pair.radius[0] * np.cross(n, f), rtol=0, atol=tol)
    np.testing.assert_allclose(t[1], -pair.radius[1] * np.cross(n, f), rtol=0, atol=tol)


def split(force: np.ndarray, n: np.ndarray):
    """(f_n, |f_t|): the normal component along n and the tangential magnitude."""
    f_n = float(force @ n)
    return f_n, float(np.linalg.norm(force - f_n * n))


CONE_TOLERANCE = 8.0
"""ulp of |f| allowed above mu f_n: the cap rescales f_t to mu |f_n| with three
roundings, and splitting the total force along n (:func:`centre_line`; the
kernel's n is rounded to the session's precision) errs by a few more."""


@settings(max_examples=examples(100))
@given(pair=pairs())
def test_the_tangential_force_stays_inside_the_coulomb_cone(engine, pair):
    x = pair.positions(CELL_CENTRE)
    got = pair_forces(engine, pair, x)
    f_n, f_t = split(got.force[0], centre_line(x))
    if f_n > 0.0:
        assert f_t <= pair.friction * f_n + CONE_TOLERANCE * eps_real() * np.linalg.norm(got.force[0])


def test_a_sliding_contact_sits_on_the_cone(engine):
    """A spring stretched far beyond mu f_n / k_t slides: |f_t| = mu f_n (the
    property above could not see a cap that never acts)."""
    n = np.array([0.0, 1.0, 0.0])
    pair = Pair(np.array([2e-3, 3e-3]), np.array([K.SMALL, K.LARGE]), n, 1e-4, np.zeros((2, 3)),
                np.zeros((2, 3)), np.array([5e-3, 0.0, 0.0]), 5e-4, 0.8, 0.4)
    x = pair.positions(CELL_CENTRE)
    f_n, f_t = split(pair_forces(engine, pair, x).force[0], centre_line(x))
    k_n = pair.omega ** 2 * pair.m_eff
    assert f_n == pytest.approx(k_n * pair.overlap, rel=1e-5)
    assert f_t == pytest.approx(0.4 * f_n, rel=CONE_TOLERANCE * eps_real())


INVARIANCE_TOLERANCE = 32.0
"""ulp of the law's largest term allowed between R f(x) and f(R x + c): each
force component is some twenty roundings of terms no larger than
:meth:`Pair.force_scale`, with inputs (n, velocities, stretch) rounded to the
session's precision once more in the rotated frame."""


@settings(max_examples=examples(80))
@given(pair=pairs(), rotation=rotations(), centre=st.tuples(st.floats(0.0, BOX.lx), st.floats(0.02, 0.08),
                                                           st.floats(0.0, BOX.lz)).map(np.array))
def test_forces_rotate_and_translate_with_the_pair(engine, pair, rotation, centre):
    """Both particles rotated by R and moved anywhere in the periodic box (the
    pair may straddle a boundary): the forces and torques are R times the
    original ones, to round-off. The overlap and n come from f64 positions
    that moving the pair rounds differently, by up to a few ulp of the box
    length: the overlap by that (times k_n), n by that over the distance
    (times the whole force); both are added to the tolerance."""
    here = pair_forces(engine, pair, pair.positions(CELL_CENTRE))
    moved_pair = pair.rotated(rotation)
    there = pair_forces(engine, moved_pair, moved_pair.positions(centre))
    k_n = pair.omega ** 2 * pair.m_eff
    position_ulps = 8.0 * EPS64 * BOX.lz
    distance = pair.radius.sum() - pair.overlap
    tol = (INVARIANCE_TOLERANCE * eps_real() + position_ulps / distance) * pair.force_scale() \
        + position_ulps * k_n
    np.testing.assert_allclose(there.force, here.force @ rotation.T, rtol=0, atol=tol)
    np.testing.assert_allclose(there.torque, here.torque @ rotation.T, rtol=0, atol=tol * pair.radius.max())


@st.composite
def collisions(draw):
    """Isolated collisions with epsilon < 1: a pair just apart, closing along n
    at 0.05 to 1 m/s with sliding, spin and a drift of the centre of mass; the
    contact begins ``phase`` of a step after the first or second step."""
    base = draw(pairs(max_overlap=1e-3))
    u = draw(st.floats(0.05, 1.0))
    phase = draw(st.floats(0.01, 1.0))
    t = draw(vectors(1.0))
    relative = -u * base.n + (t - t.dot(base.n) * base.n)
    drift = draw(vectors(1.0))
    velocity = np.array([drift + 0.5 * relative, drift - 0.5 * relative])
    return replace(base, overlap=-(1.0 + phase) * u * DT, velocity=velocity, stretch=np.zeros(3),
                   restitution=draw(st.floats(0.05, 0.99)))


def energy_bound(pair: Pair, internal_energy: float) -> float:
    """The energy symplectic Euler may gain in one collision [J].

    During a contact the scheme conserves (undamped) or dissipates a modified
    energy that differs from the true one by dt/2 v.F per mode of the contact;
    for a spring F = k x, |dt/2 k x v| <= (omega dt / 2) (m v^2/2 + k x^2/2)
    (AM-GM, omega^2 = k/m), so entering and leaving the contact can gain at
    most omega dt of the energy of the relative motion (the kinetic energy
    in the centre-of-mass frame, spins included). With rotation the tangential
    mode has the normal one's frequency (k_t/k_n = 2/7, and a solid sphere's
    spin adds 5/2 to the tangential compliance 1/m_eff), so omega is
    sqrt(k_n/m_eff) for both. First order in dt: omega dt = 0.063 at
    t_c/dt = 50 and epsilon = 0.8."""
    return pair.omega * DT * internal_energy


@settings(max_examples=examples(50))
@given(pair=collisions())
def test_an_isolated_collision_gains_no_energy(engine, pair):
    """Kinetic energy (translation and rotation) after the contact ends is at
    most the energy before plus :func:`energy_bound`, plus round-off: 4 ulp of
    the kinetic energy per step (each step rounds every velocity once)."""
    load(engine, pair, pair.positions(CELL_CENTRE))
    before = engine.kinetic_energy()
    momentum = pair.mass @ pair.velocity
    internal = before - 0.5 * momentum @ momentum / pair.mass.sum()
    touched, steps = False, 0
    limit = int(5 * pair.contact_time / DT) + 10
    while steps < limit:
        engine.step()
        steps += 1
        x = engine.positions()
        overlap = pair.radius.sum() - np.linalg.norm(BOX.minimum_image(x[0] - x[1]))
        if overlap > 0.0:
            touched = True
        elif touched:
            break  # apart: the force of the next step is zero, the velocities are final
    assert touched and steps < limit, (touched, steps)
    after = engine.kinetic_energy()
    roundoff = 4.0 * steps * eps_real() * before
    assert after - before <= energy_bound(pair, internal) + roundoff, (after - before, internal)
