"""Engine mechanics: effects compiled on demand, capacities, errors,
determinism, and neighbour bookkeeping."""
import numpy as np
import pytest

from bladeseg import kinds as K
from bladeseg.contact import ContactModel
from bladeseg.effects import Effects
from bladeseg.engine import Engine, InvalidStateError
from bladeseg.particles import ParticleArrays
from bladeseg.space import Box

from tests.support import SOFT, small_pile  # noqa: E402


def test_effects_off_allocate_nothing():
    p, box = small_pile()
    e = Engine(p, box, SOFT, effects=Effects(friction=False, rotation=False))
    assert e.memory_fields() == []
    assert not hasattr(e.rows, "history") and not hasattr(e.state, "angular_velocity")
    e.step(50)
    assert e.contact_history() == {}
    e.close()
    e = Engine(p, box, SOFT)
    assert set(e.memory_fields()) == {"angular_velocity", "torque", "inv_inertia", "pair_torque",
                                      "history", "old_history"}
    e.close()


def test_multithreaded_run_is_bitwise_repeatable():
    p, box = small_pile()
    runs = []
    for _ in range(2):
        e = Engine(p, box, SOFT)
        e.step(400)
        runs.append((e.positions(), e.velocities(), e.angular_velocities()))
        assert e.stats.rebuilds > 1
        e.close()
    for a, b in zip(*runs):
        assert np.array_equal(a, b)


def test_state_dict_resumes_bit_for_bit():
    p, box = small_pile()
    a = Engine(p, box, SOFT)
    a.step(150)
    saved = a.state_dict()
    a.step(150)
    b = Engine(p, box, SOFT, state=saved)
    assert b.step_count == 150
    b.step(150)
    assert np.array_equal(a.positions(), b.positions())
    assert np.array_equal(a.angular_velocities(), b.angular_velocities())
    a.close(), b.close()


def test_a_state_with_larger_spheres_than_the_engine_is_refused():
    """The cells and the rebuild's search reach only as far as the engine's
    own largest spheres: a state holding larger ones would lose partners."""
    p, box = small_pile()
    original = Engine(p, box, SOFT)
    saved = original.state_dict()
    original.close()
    smaller = p.subset(np.ones(len(p), bool))
    smaller.radius *= 0.9
    e = Engine(smaller, box, SOFT)
    with pytest.raises(ValueError, match="larger than the largest the engine was made for"):
        e.load_state_dict(saved)
    e.close()


def test_capacity_overflow_grows_and_keeps_history():
    p, box = small_pile()
    ref = Engine(p, box, SOFT)
    ref.step(300)
    e = Engine(p, box, SOFT, neighbor_capacity=2)
    e.step(300)
    assert e.stats.capacity_growths >= 1 and e.rows.capacity > 2
    assert np.array_equal(ref.positions(), e.positions())
    ref.close(), e.close()


def test_kinematic_pairs_are_never_listed():
    p, box = small_pile()
    e = Engine(p, box, SOFT)
    kind = e.state.kind.to_numpy()
    count = e.rows.count.to_numpy()
    assert np.all(count[kind >= K.FIRST_KINEMATIC] == 0)
    e.close()


def test_two_cell_periodic_direction_counts_each_pair_once():
    # box of exactly two cells in x and z: a pair must appear once per row
    r = 2e-3
    p = ParticleArrays([[0.001, 0.01, 0.001], [0.0095, 0.01, 0.0095]], [r, r], [K.SMALL, K.SMALL])
    e = Engine(p, Box(0.0105, 0.05, 0.0105), SOFT, effects=Effects(gravity=False, kinematic=False), skin=1e-3)
    assert e.grid.ncx == 2 and e.grid.ncz == 2
    cnt = e.rows.count.to_numpy()
    assert cnt.sum() == 1  # half rows: the pair once, in one row
    e.close()


def offset_columns(box, n_side, r, seed):
    """Vertical columns of touching spheres (radii 0.9-1 r, centres 0.97 (R_i + R_j)
    apart, jittered sideways), on an n_side x n_side lattice, column k starting
    k / n_side^2 of a spacing higher than column 0: whatever the cell height
    below the contact distance, some vertical pair spans two cell boundaries."""
    rng = np.random.default_rng(seed)
    pos, rad = [], []
    spacing_x, spacing_z = box.lx / n_side, box.lz / n_side
    for k in range(n_side * n_side):
        x0, z0 = (k % n_side + 0.5) * spacing_x, (k // n_side + 0.5) * spacing_z
        ri = r * rng.uniform(0.9, 1.0)
        y = ri + k / n_side ** 2 * 2 * r
        while y < box.ly - ri:
            pos.append([x0 + rng.uniform(-0.1, 0.1) * r, y, z0 + rng.uniform(-0.1, 0.1) * r])
            rad.append(ri)
            rj = r * rng.uniform(0.9, 1.0)
            y += 0.97 * (ri + rj)
            ri = rj
    return np.array(pos), np.array(rad)


def brute_force_contacts(pos, rad, box):
    """Every touching pair by an O(n^2) search with the minimum image in x and z."""
    pairs = []
    for i in range(len(pos)):
        for j in range(i + 1, len(pos)):
            d = box.minimum_image(pos[i] - pos[j])
            if np.linalg.norm(d) < rad[i] + rad[j]:
                pairs.append((i, j, d))
    return pairs


def test_box_height_not_a_multiple_of_the_cutoff_misses_no_contact(tolerance):
    """Regression for y cells shorter than the cutoff: with a box 2.2 cutoffs
    tall, three cells of 0.73 cutoff would hide partners two cells apart in y.
    The engine's contacts and first-step forces are compared with an O(n^2)
    pair search and the spec's normal law (zero velocities, so the force is
    the spring alone: F_i = k_n zeta n_ij with k_n = [(pi/t_c)^2 + gamma_n^2]
    m_eff, gamma_n = -ln(epsilon)/t_c)."""
    r, skin = 2e-3, 0.4e-3
    cutoff = 2 * r + skin  # the largest diameter (radii <= r) + skin
    box = Box(6 * 0.98 * 2 * r, 2.2 * cutoff, 6 * 0.98 * 2 * r)  # neighbouring columns touch too
    pos, rad = offset_columns(box, 6, r, seed=4)
    p = ParticleArrays(pos, rad, np.full(len(pos), K.SMALL))
    model = ContactModel(contact_time=2e-3, restitution=0.8, friction=0.4)
    e = Engine(p, box, model, effects=Effects(gravity=False, kinematic=False), skin=skin)
    assert e.cutoff <= cutoff and e.grid.cell_size_y >= e.cutoff
    pairs = brute_force_contacts(pos, rad, box)
    assert len(pairs) > len(pos) // 2  # vertical and sideways contacts
    assert e.contact_count() == len(pairs)
    mass = 2500.0 * 4 / 3 * np.pi * rad ** 3
    gamma = -np.log(0.8) / 2e-3
    kn_per_m = (np.pi / 2e-3) ** 2 + gamma ** 2
    force = np.zeros_like(pos)
    for i, j, d in pairs:
        dist = np.linalg.norm(d)
        f = kn_per_m * mass[i] * mass[j] / (mass[i] + mass[j]) * (rad[i] + rad[j] - dist) * d / dist
        force[i] += f
        force[j] -= f
    e.step(1)
    expected = force / mass[:, None] * e.dt
    scale = np.abs(expected).max()
    np.testing.assert_allclose(e.velocities(), expected, rtol=0, atol=tolerance(1e-9, 1e-5) * scale)
    e.close()


@pytest.mark.parametrize("bad, match", [
    (dict(dt=1e-3), "t_c / 5"),
    (dict(dt=-1e-5), "positive"),
    (dict(skin=0.0), "skin"),
    (dict(density=-1.0), "density"),
])
def test_bad_engine_input_is_refused(bad, match):
    p, box = small_pile()
    with pytest.raises(ValueError, match=match):
        Engine(p, box, SOFT, **bad)


def test_bad_particles_are_refused():
    p, box = small_pile()
    for mutate, match in ((lambda q: q.radius.__setitem__(0, 0.0), "radius"),
                          (lambda q: q.position.__setitem__((1, 0), np.nan), "non-finite"),
                          (lambda q: q.position.__setitem__((2, 1), 1.0), "outside")):
        q = p.subset(np.ones(len(p), bool))
        mutate(q)
        with pytest.raises(ValueError, match=match):
            Engine(q, box, SOFT)
    with pytest.raises(ValueError, match="two neighbour"):
        Engine(p, Box(0.005, 0.1, 0.05), SOFT)


def test_escape_in_y_is_reported_with_step_and_particle():
    r = 2e-3
    p = ParticleArrays([[0.01, 0.04, 0.01], [0.03, 0.02, 0.03]], [r, r], [K.SMALL, K.SMALL],
                       [[0, 3.0, 0], [0, 0, 0]])
    e = Engine(p, Box(0.05, 0.05, 0.05), SOFT, effects=Effects(gravity=False, kinematic=False))
    with pytest.raises(InvalidStateError, match=r"step \d+.*particle 0 .*left the domain"):
        e.step(2000)
    e.close()


def test_nan_is_reported_with_step_and_particle():
    r = 2e-3
    p = ParticleArrays([[0.01, 0.02, 0.01], [0.03, 0.02, 0.03]], [r, r], [K.SMALL, K.SMALL])
    e = Engine(p, Box(0.05, 0.05, 0.05), SOFT, effects=Effects(gravity=False, kinematic=False))
    v = e.velocities()
    v[1, 0] = np.nan
    e.set_velocities(v)
    with pytest.raises(InvalidStateError, match=r"step 1 .*particle 1 .*non-finite"):
        e.step(5)
    e.close()
