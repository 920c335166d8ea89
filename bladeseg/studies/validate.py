"""Analytic validation cases of the contact model and integrator.

Each case builds a tiny system, runs it, and returns a :class:`Check` per
quantity: expected (analytic) and measured values with a stated tolerance.
``bladeseg validate`` prints them; the tests assert them.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from bladeseg import kinds as K
from bladeseg.contact import ContactModel, stiffness_per_mass
from bladeseg.effects import Effects
from bladeseg.engine import Engine
from bladeseg.particles import ParticleArrays
from bladeseg.space import Box

G = 9.8


@dataclass
class Check:
    case: str
    quantity: str
    expected: float
    measured: float
    tolerance: float          # relative unless ``absolute``
    absolute: bool = False
    at_least: bool = False    # a lower bound: passes when measured >= expected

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


def _zero_crossings(t, y):
    """Times where y changes sign, by linear interpolation between samples."""
    out = []
    for k in range(1, len(y)):
        if (y[k - 1] <= 0 < y[k]) or (y[k - 1] > 0 >= y[k]):
            out.append(t[k - 1] + (t[k] - t[k - 1]) * (0 - y[k - 1]) / (y[k] - y[k - 1]))
    return out


# ------------------------------------------------------------------ impacts
def measure_impact(model: ContactModel, dt: float, radius_ratio: float = 1.0, onto_wall: bool = False,
                   speed: float = 0.5, phase: float = 0.37, periods: float = 3.0):
    """(duration / t_c, restitution) of a head-on collision without gravity or
    friction, for any contact model and time step; with ``onto_wall`` a free
    4 mm sphere strikes a frozen 2.2 mm wall sphere.

    The gap is chosen so that contact begins ``phase`` of a step after a step
    boundary (an exact hit on a boundary is the worst case of first-order
    contact detection); the run lasts ``periods`` contact times after it."""
    r1 = 2e-3
    r2 = 1.1e-3 if onto_wall else r1 * radius_ratio
    closing = speed if onto_wall else 2 * speed
    gap = (10 + phase) * closing * dt
    L = 0.1
    z1, z2 = 0.05 - r1 - gap / 2, 0.05 + r2 + gap / 2
    v = [[0, 0, speed], [0, 0, 0 if onto_wall else -speed]]
    p = ParticleArrays([[0.05, 0.05, z1], [0.05, 0.05, z2]], [r1, r2],
                       [K.SMALL, K.WALL if onto_wall else K.SMALL], v)
    e = Engine(p, Box(L, L, L), model, dt=dt,
               effects=Effects(gravity=False, friction=False, rotation=False, kinematic=onto_wall))
    steps = int(round(periods * model.contact_time / dt)) + 20
    t, overlap = [0.0], [r1 + r2 - np.linalg.norm(e.positions()[1] - e.positions()[0])]
    for _ in range(steps):
        e.step()
        x = e.positions()
        t.append(e.time)
        overlap.append(r1 + r2 - np.linalg.norm(x[1] - x[0]))
    v_after = e.velocities()
    e.close()
    cross = _zero_crossings(np.array(t), np.array(overlap))
    duration = cross[1] - cross[0] if len(cross) >= 2 else math.nan
    return duration / model.contact_time, float(v_after[1, 2] - v_after[0, 2]) / closing


def impact(radius_ratio: float = 1.0, onto_wall: bool = False, contact_time: float = 0.5e-3,
           restitution: float = 0.8, tc_over_dt: float = 50.0, speed: float = 0.5,
           phase: float = 0.37, tolerance: float = 0.005):
    """Head-on collision (see :func:`measure_impact`): the contact lasts t_c and
    restitutes epsilon."""
    model = ContactModel(contact_time, restitution, friction=0.0)
    duration, measured = measure_impact(model, contact_time / tc_over_dt, radius_ratio, onto_wall,
                                        speed, phase)
    name = "sphere on wall sphere" if onto_wall else f"head-on, radius ratio {radius_ratio:g}"
    return [Check(name, "contact duration / t_c", 1.0, duration, tolerance),
            Check(name, "restitution", restitution, measured, tolerance)]


# ------------------------------------------------------------------ surfaces
def _on_boulder(radius=2e-3, boulder_ratio=1000.0, gravity_dir=(0, -1, 0), friction=0.4,
                velocity=(0, 0, 0), contact_time=0.5e-3, restitution=0.8, tc_over_dt=50.0):
    """A free sphere resting on top of a frozen sphere ``boulder_ratio`` times
    larger: locally a flat surface, in the general particle-particle code path."""
    big = radius * boulder_ratio
    kn_m = stiffness_per_mass(contact_time, restitution)
    g = np.asarray(gravity_dir, float) * G
    sink = -g[1] / kn_m  # static overlap under the normal load
    L = 2.2 * (big + radius) * 1.05
    pos = [[L / 2, big, L / 2], [L / 2, 2 * big + radius - sink, L / 2]]
    p = ParticleArrays(pos, [big, radius], [K.WALL, K.SMALL], [[0, 0, 0], list(velocity)])
    model = ContactModel(contact_time, restitution, friction=friction)
    e = Engine(p, Box(L, 2 * big + 20 * radius, L), model, dt=contact_time / tc_over_dt,
               effects=Effects(gravity=True, friction=True, rotation=True, kinematic=True),
               gravity=g, skin=0.3 * radius)
    return e


def slide_to_roll(v0=0.1, friction=0.4, tc_over_dt=50.0, tolerance=0.01):
    """Sphere launched sliding without spin: slips until t* = 2 v0 / (7 mu g),
    then rolls at 5/7 v0 (Coulomb friction, uniform sphere)."""
    r = 2e-3
    e = _on_boulder(radius=r, friction=friction, velocity=(0, 0, v0), tc_over_dt=tc_over_dt)
    t_star = 2 * v0 / (7 * friction * G)
    t, slip, vz = [0.0], [v0], [v0]
    while e.time < 1.5 * t_star:
        e.step()
        v = e.velocities()[1]
        w = e.angular_velocities()[1]
        t.append(e.time)
        slip.append(v[2] - r * w[0])  # contact-point velocity along z for a floor below
        vz.append(v[2])
    e.close()
    t, slip, vz = map(np.array, (t, slip, vz))
    cross = _zero_crossings(t, slip - 1e-12)
    t_end = cross[0] if cross else math.nan
    v_end = float(np.interp(t_end, t, vz)) if cross else math.nan
    name = "slide to roll"
    return [Check(name, "slip time / t*", 1.0, t_end / t_star, tolerance),
            Check(name, "rolling speed / v0", 5 / 7, v_end / v0, tolerance)]


def incline(theta_deg: float, friction: float, tc_over_dt=50.0, tolerance=0.01, duration=0.03):
    """Sphere released on a surface tilted by theta (gravity tilted instead):
    rolls with 5/7 g sin(theta) when tan(theta) < 7/2 mu, else slides with
    g (sin(theta) - mu cos(theta))."""
    th = math.radians(theta_deg)
    e = _on_boulder(friction=friction, gravity_dir=(0, -math.cos(th), math.sin(th)), tc_over_dt=tc_over_dt)
    rolls = math.tan(th) < 3.5 * friction
    expected = 5 / 7 * G * math.sin(th) if rolls else G * (math.sin(th) - friction * math.cos(th))
    t, vz = [], []
    while e.time < duration:
        e.step()
        t.append(e.time)
        vz.append(e.velocities()[1, 2])
    e.close()
    t, vz = np.array(t), np.array(vz)
    late = t > duration / 3  # past the tangential spring's loading transient
    accel = np.polyfit(t[late], vz[late], 1)[0]
    name = f"incline {theta_deg:g} deg, mu {friction:g} ({'rolling' if rolls else 'sliding'})"
    return [Check(name, "acceleration [m/s^2]", expected, accel, tolerance)]


# ------------------------------------------------------------------ conservation
def gas(n_side=5, radius=2e-3, restitution=0.8, friction=0.4, seed=1, contact_time=0.5e-3,
        tc_over_dt=50.0, effects=None, speed=0.3):
    """Free spheres in a periodic box without gravity, far from the y bounds."""
    rng = np.random.default_rng(seed)
    spacing = 2.6 * radius
    L = n_side * spacing
    ly = 40 * L
    idx = np.array([(i, j, k) for i in range(n_side) for j in range(n_side) for k in range(n_side)], float)
    pos = (idx + 0.5) * spacing + rng.uniform(-0.2, 0.2, idx.shape) * radius
    pos[:, 1] += ly / 2 - L / 2
    rad = radius * rng.uniform(0.8, 1.2, len(pos))
    vel = rng.normal(0, speed, pos.shape)
    vel[:, 1] *= 0.2  # stay clear of the y bounds
    vel -= vel.mean(0)
    p = ParticleArrays(pos, rad, np.zeros(len(pos), int), vel, rng.normal(0, 50, pos.shape))
    eff = effects or Effects(gravity=False, friction=True, rotation=True, kinematic=False)
    model = ContactModel(contact_time, restitution, friction=friction)
    return Engine(p, Box(L, ly, L), model, dt=contact_time / tc_over_dt, effects=eff)


def _round_off():
    """Relative round-off of the running precision (velocities and forces)."""
    from bladeseg import runtime
    return 1e-12 if runtime.ensure_init().precision == "f64" else 1e-5


def momentum(steps=400, tolerance=None):
    """Total linear momentum of free, colliding, frictional, rotating spheres:
    conserved to round-off (1e-12 relative in f64, 1e-5 in f32)."""
    tolerance = _round_off() if tolerance is None else tolerance
    e = gas()
    m = e.density * 4 / 3 * np.pi * e.particles().radius ** 3
    p0 = (m[:, None] * e.velocities()).sum(0)
    scale = (m[:, None] * np.abs(e.velocities())).sum()
    contacts = 0
    for _ in range(steps // 20):
        e.step(20)
        contacts = max(contacts, e.contact_count())
    p1 = (m[:, None] * e.velocities()).sum(0)
    e.close()
    drift = float(np.abs(p1 - p0).max() / scale)
    return [Check("momentum, 125 colliding spheres", "|dP| / sum m|v|", 0.0, drift, tolerance, absolute=True),
            Check("momentum, 125 colliding spheres", "contacts seen (> 0)", 1.0, float(contacts > 0), 0.0)]


def total_energy(e: Engine) -> float:
    """Kinetic energy at synchronised velocities v_n = v_{n-1/2} + F(x_n) dt / 2
    (symplectic Euler's velocities lag half a step) plus the springs' energy."""
    from bladeseg.kernels import forces as kf
    kf.compute_forces(e.state, e.rows, e.dt)
    f = e.state.force.to_numpy()
    v = e.state.velocity.to_numpy().astype(np.float64)
    inv_m = e.state.inv_mass.to_numpy().astype(np.float64)
    free = inv_m > 0
    v_sync = v + 0.5 * e.dt * f * inv_m[:, None]
    m = np.where(free, 1 / np.where(free, inv_m, 1), 0)
    kinetic = 0.5 * (m * (v_sync ** 2).sum(1))[free].sum()
    x = e.state.position.to_numpy()
    r = e.state.radius.to_numpy().astype(np.float64)
    kn_m = e.state.kn_per_mass.to_numpy()[0, 0]
    idx, cnt = e.rows.index.to_numpy(), e.rows.count.to_numpy()
    spring = 0.0
    for i in range(e.n):
        for k in range(cnt[i]):
            j = idx[i, k]  # half rows: each pair once
            d = e.box.minimum_image(x[i] - x[j])
            ov = r[i] + r[j] - np.linalg.norm(d)
            if ov > 0:
                spring += 0.5 * kn_m * m[i] * m[j] / (m[i] + m[j]) * ov * ov
    return kinetic + spring


def energy_convergence(ratios=(25, 50, 100, 200), duration=0.003, samples=10, min_order=0.9):
    """epsilon = 1, mu = 0: the largest relative energy error over ``duration`` shrinks
    with dt at least at first order, the order of symplectic Euler. (Measured at
    synchronised velocities the scheme is leapfrog and the order is higher; the
    contacts' kinks in the force keep it from being exactly 2.)"""
    errors = []
    eff = Effects(gravity=False, friction=False, rotation=False, kinematic=False)
    for r in ratios:
        e = gas(restitution=1.0, friction=0.0, tc_over_dt=r, effects=eff, speed=0.5)
        e0 = total_energy(e)
        worst = 0.0
        for _ in range(samples):
            e.step(int(round(duration / e.dt / samples)))
            worst = max(worst, abs(total_energy(e) - e0) / e0)
        errors.append(worst)
        e.close()
    order = float(np.polyfit(np.log(1 / np.array(ratios, float)), np.log(errors), 1)[0])
    name = "energy, elastic frictionless gas"
    checks = [Check(name, "order of the energy error in dt", min_order, order, 0.0, at_least=True),
              Check(name, f"energy error at t_c/dt = {ratios[1]}", 0.0, errors[1], 1e-3, absolute=True)]
    return checks, dict(ratios=list(ratios), errors=[float(x) for x in errors], order=order)


# ------------------------------------------------------------------ kinematics
def blade_kinematics(steps=300, speed=0.1):
    """Blade spheres move exactly v_b dt per step (position from the step count)
    and re-enter at z = 0 after leaving at z = L_z."""
    L = 0.05
    dt = 1e-5
    z0 = L - speed * dt * steps / 2  # wraps half-way through
    pos = [[0.01, 0.01, z0], [0.03, 0.03, 0.02]]
    p = ParticleArrays(pos, [1.1e-3, 2e-3], [K.BLADE, K.SMALL])
    e = Engine(p, Box(L, 0.05, L), ContactModel(), dt=dt, blade_velocity=(0, 0, speed),
               effects=Effects(gravity=False))
    worst = 0.0
    wrapped = False
    for k in range(1, steps + 1):
        e.step()
        z = e.positions()[0, 2]
        expect = (z0 + speed * k * dt) % L
        worst = max(worst, abs(z - expect))
        wrapped |= z < z0 - L / 2
    e.close()
    return [Check("blade kinematics", "max |z - (z0 + v_b n dt) mod L_z| [m]", 0.0, worst, 1e-15, absolute=True),
            Check("blade kinematics", "re-entered at z = 0", 1.0, float(wrapped), 0.0)]


def periodic_history(steps=400):
    """A sliding frictional pair crossing the periodic boundary keeps its contact
    and tangential history: identical to the same pair away from the boundary."""
    def run(shift):
        r = 2e-3
        L = 0.05
        sink = 9.8 / stiffness_per_mass(0.5e-3, 0.8)
        # a free sphere resting on a blade sphere that carries it across z = L_z
        # while it slides forward over it
        base = np.array([[0.025, 0.02, L - 0.004], [0.025, 0.02 + 2 * r - sink, L - 0.004]])
        base[:, 2] = (base[:, 2] + shift) % L
        p = ParticleArrays(base, [r, r], [K.BLADE, K.SMALL], [[0, 0, 0], [0, 0, 0.35]])
        e = Engine(p, Box(L, 0.05, L), ContactModel(), dt=1e-5, blade_velocity=(0, 0, 0.3),
                   effects=Effects(), skin=2e-4)
        hist = []
        for _ in range(steps):
            e.step()
            hist.append(e.contact_history().get((1, 0), np.zeros(3)))
        rebuilds = e.stats.rebuilds
        e.close()
        return np.array(hist), rebuilds
    crossing, rebuilds = run(0.0)
    inside, _ = run(-0.02)
    scale = np.abs(inside).max()
    diff = float(np.abs(crossing - inside).max() / scale)
    tol = 1e-6 if _round_off() < 1e-9 else 1e-4
    return [Check("periodic crossing", "history difference / |history|", 0.0, diff, tol, absolute=True),
            Check("periodic crossing", "history present throughout", 1.0,
                  float(np.all(np.linalg.norm(crossing, axis=1)[5:] > 0)), 0.0),
            Check("periodic crossing", "neighbour rebuilds during contact (> 1)", 1.0, float(rebuilds > 1), 0.0)]


CASES = {
    "impact-equal": lambda: impact(1.0),
    "impact-unequal": lambda: impact(2.0),
    "impact-wall": lambda: impact(onto_wall=True),
    "slide-to-roll": lambda: slide_to_roll(),
    "incline-roll": lambda: incline(10.0, 0.4),
    "incline-slide": lambda: incline(30.0, 0.1),
    "momentum": lambda: momentum(),
    "energy-order": lambda: energy_convergence()[0],
    "blade-kinematics": lambda: blade_kinematics(),
    "periodic-history": lambda: periodic_history(),
}


def run_all(names=None):
    out = []
    for name in names or CASES:
        out.extend(CASES[name]())
    return out
