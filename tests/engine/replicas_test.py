"""Batched replicas (``Engine(..., replicas=sizes)``): independent copies of a
scene in one set of fields, stepped by one kernel launch. Each replica must
follow its lone run bit for bit on the CPU (it is sorted and rebuilt exactly
when it would be alone), whatever its place in the batch and its
neighbours, with the serial and the parallel (GPU) rebuild alike; bad
batches are refused with one line naming what is wrong."""
import numpy as np
import pytest

from bladeseg import runtime
from bladeseg.effects import Effects
from bladeseg.engine import Engine
from bladeseg.errors import InvalidStateError
from bladeseg.particles import ParticleArrays
from bladeseg.sleep import SleepParams

from tests.support import SOFT, small_pile

STEPS = 900
SEEDS = (1, 2, 3)


def piles():
    made = [small_pile(seed=s) for s in SEEDS]
    return [p for p, _ in made], made[0][1]


def outcome(e, p=None):
    p = p if p is not None else e.particles()
    return dict(x=p.position, v=p.velocity, w=p.angular_velocity)


def history_of(e, lo, hi):
    """The batched engine's tangential history of the pairs in tags lo..hi-1, as tags from lo."""
    return {(a - lo, b - lo): h for (a, b), h in e.contact_history().items() if lo <= a < hi}


def alone(p, box, **kw):
    e = Engine(p, box, SOFT, **kw)
    e.step(STEPS)
    out = outcome(e) | dict(history=e.contact_history(), rebuilds=e.stats.rebuilds)
    e.close()
    return out


def batched(ps, box, order, **kw):
    e = Engine(ParticleArrays.concatenate([ps[i] for i in order]), box, SOFT,
               replicas=[len(ps[i]) for i in order], **kw)
    e.step(STEPS)
    out = {}
    for slot, i in enumerate(order):
        lo, hi = int(e.replica_edges[slot]), int(e.replica_edges[slot + 1])
        out[i] = outcome(e, e.replica(slot)) | dict(history=history_of(e, lo, hi),
                                                    rebuilds=int(e.replica_rebuilds[slot]))
    e.close()
    return out


def assert_same_bits(a, b, what):
    assert a["rebuilds"] == b["rebuilds"], what
    for k in ("x", "v", "w"):
        assert np.array_equal(a[k], b[k]), f"{what}: {k} differs by {np.abs(a[k] - b[k]).max():.3g}"
    assert a["history"].keys() == b["history"].keys() and a["history"], what
    for pair, h in a["history"].items():
        assert np.array_equal(h, b["history"][pair]), (what, pair)


@pytest.mark.skipif(runtime.ensure_init().arch != "cpu", reason="the CPU's bits (see docs/performance.md for Vulkan)")
@pytest.mark.parametrize("parallel, capacity", [(False, None), (True, None), (False, 2)],
                         ids=["serial-rebuild", "parallel-rebuild", "rows-grow"])
def test_each_replica_follows_its_lone_run_bit_for_bit(parallel, capacity):
    """Three settling piles (free-free and free-wall pairs, friction history,
    ~20 rebuilds each at different steps), batched in two orders, against
    each run alone: positions, velocities, spins, histories and rebuild
    counts identical. ``capacity=2`` makes the rows overflow: a batch grows
    them while rebuilding one replica and must keep the others' rows."""
    ps, box = piles()
    lone = [alone(p, box, parallel_rebuild=parallel, neighbor_capacity=capacity) for p in ps]
    assert min(r["rebuilds"] for r in lone) > 3, "the runs must rebuild, or per-replica rebuilds are not tested"
    for order in ((0, 1, 2), (2, 0, 1)):
        got = batched(ps, box, order, parallel_rebuild=parallel, neighbor_capacity=capacity)
        for i in range(len(ps)):
            assert_same_bits(lone[i], got[i], f"replica of seed {SEEDS[i]} in batch order {order}")


def test_replicas_are_rebuilt_only_when_they_need_it():
    """One pile at rest-like start next to one thrown upwards: the thrown one
    rebuilds more often, and the quiet one's count equals its lone run's."""
    ps, box = piles()
    quiet = ps[0]
    thrown = ParticleArrays(ps[1].position, ps[1].radius, ps[1].kind,
                            np.where(ps[1].is_kinematic[:, None], 0.0, [0.0, 0.5, 0.0]))
    lone_quiet = alone(quiet, box)
    e = Engine(ParticleArrays.concatenate([quiet, thrown]), box, SOFT, replicas=[len(quiet), len(thrown)])
    e.step(STEPS)
    assert e.replica_rebuilds[0] == lone_quiet["rebuilds"]
    assert e.replica_rebuilds[1] > e.replica_rebuilds[0]
    assert e.stats.rebuilds >= e.replica_rebuilds.max()
    e.close()


def test_a_failing_replica_is_named():
    """A particle of the second replica leaving the domain: the error names that replica."""
    ps, box = piles()
    bad = ParticleArrays(ps[1].position, ps[1].radius, ps[1].kind,
                         np.where(ps[1].is_kinematic[:, None], 0.0, [0.0, 0.0, 0.0]))
    top = int(np.argmax(np.where(bad.is_kinematic, -1.0, bad.position[:, 1])))
    bad.position[top, 1] = box.ly - 1e-3  # alone near the top, leaving the box in y within a few steps
    bad.velocity[top] = [0.0, 5.0, 0.0]
    e = Engine(ParticleArrays.concatenate([ps[0], bad]), box, SOFT, replicas=[len(ps[0]), len(bad)])
    with pytest.raises(InvalidStateError, match=r"particle \d+ \(\w+\) in replica 1 has .*left the domain"):
        e.step(STEPS)
    e.close()


@pytest.mark.parametrize("sizes, message", [
    ([10, 10], "add up to"),
    ([0, 416], "positive particle counts"),
    ("many", "list of particle counts"),
])
def test_bad_replica_sizes_are_refused(sizes, message):
    ps, box = piles()
    with pytest.raises(ValueError, match=message):
        Engine(ParticleArrays.concatenate(ps[:2]), box, SOFT, replicas=sizes)


def test_a_replica_without_free_particles_is_refused():
    ps, box = piles()
    floor = ps[0].subset(ps[0].is_kinematic)
    with pytest.raises(ValueError, match="replica 1 .* no free particle"):
        Engine(ParticleArrays.concatenate([ps[0], floor]), box, SOFT, replicas=[len(ps[0]), len(floor)])


def test_sleep_with_replicas_is_refused():
    ps, box = piles()
    with pytest.raises(ValueError, match="sleep effect runs one system"):
        Engine(ParticleArrays.concatenate(ps[:2]), box, SOFT, effects=Effects(sleep=True),
               sleep=SleepParams(1e-3, 1e-2, 0.1, 0.01, 0.01), replicas=[len(ps[0]), len(ps[1])])


def test_no_replica_fields_for_one_system():
    """A lone engine compiles nothing of the batching (the effect it does not call for)."""
    ps, box = piles()
    e = Engine(ps[0], box, SOFT)
    assert not hasattr(e.state, "replica") and not hasattr(e.state, "replica_status")
    assert e.grid.cell_count.shape[0] == e.grid.ncell
    e.close()
