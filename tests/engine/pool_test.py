"""Field sets reused between engines of one layout (bladeseg.engine.pool): a
reused set gives the bits of fresh fields, only an identical layout is reused,
and parked memory stays bounded."""
import numpy as np
import pytest

from bladeseg.engine import Engine, pool
from bladeseg.contact import ContactModel
from bladeseg.engine.fields import NeighborRows
from bladeseg.space import Box

from tests.support import SOFT, small_pile


def run_to_end(p, box, steps=2000, **kw):
    e = Engine(p, box, SOFT, **kw)
    state, grid, rows = e.state, e.grid, e.rows
    e.step(steps)
    out = dict(x=e.positions(), v=e.velocities(), w=e.angular_velocities(), history=e.contact_history(),
               rebuilds=e.stats.rebuilds)
    e.close()
    return out, (state, grid, rows)


def same(a, b):
    assert a["rebuilds"] == b["rebuilds"]
    for k in ("x", "v", "w"):
        assert np.array_equal(a[k], b[k]), k
    assert a["history"].keys() == b["history"].keys()
    for pair, h in a["history"].items():
        assert np.array_equal(h, b["history"][pair]), pair


def test_a_reused_field_set_gives_the_bits_of_fresh_fields():
    p, box = small_pile(seed=3)
    pool.free_parked()
    fresh, first = run_to_end(p, box)
    assert fresh["history"], "the pile must have frictional contacts, or history is not tested"
    # the fields come back holding the end of that run; zeroed, they must give the same bits again
    reused, second = run_to_end(p, box)
    assert second[0] is first[0] and second[1] is first[1], "the state and grid of one layout are reused"
    same(fresh, reused)


def test_only_an_identical_layout_is_reused():
    p, box = small_pile(seed=3)
    pool.free_parked()
    _, (state, grid, _) = run_to_end(p, box, steps=5)
    # another skin: another cutoff, so another cell grid; the particle state is the same layout
    _, (state2, grid2, _) = run_to_end(p, box, steps=5, skin=0.6e-3)
    assert state2 is state and grid2 is not grid
    # the friction switch changes the kernels: nothing of that engine may be reused
    from bladeseg.effects import Effects
    _, (state3, grid3, rows3) = run_to_end(p, box, steps=5, effects=Effects(friction=False))
    assert state3 is not state and not hasattr(rows3, "history")
    pool.free_parked()


def test_parked_memory_stays_within_its_bound(monkeypatch):
    from bladeseg import runtime
    real = runtime.current().real
    pool.free_parked()
    made = [pool.take(NeighborRows.layout(64, cap, real, True, True),
                      lambda cap=cap: NeighborRows(64, cap, real, True, True)) for cap in (8, 9, 10)]
    size = made[0]._pool_bytes
    monkeypatch.setattr(pool, "MAX_PARKED_BYTES", int(2.7 * size))
    for rows in made:
        pool.give(rows)
    assert pool.parked_bytes() == made[1]._pool_bytes + made[2]._pool_bytes  # the oldest was freed
    # the oldest (capacity 8) was freed: taking its layout again makes a new set
    again = pool.take(NeighborRows.layout(64, 8, real, True, True), lambda: NeighborRows(64, 8, real, True, True))
    assert again is not made[0]
    newest = pool.take(NeighborRows.layout(64, 10, real, True, True), lambda: None)
    assert newest is made[2]
    pool.give(again)
    pool.give(newest)
    pool.free_parked()
    assert pool.parked_bytes() == 0


@pytest.mark.long  # CI: a reused field set gives the bits of fresh fields
def test_a_parked_set_comes_back_holding_only_zeros_and_its_constants():
    p, box = small_pile(seed=3)
    pool.free_parked()
    _, (state, grid, rows) = run_to_end(p, box, steps=2000)
    assert np.any(rows.history.to_numpy() != 0) and np.any(state.velocity.to_numpy() != 0)
    for obj in (state, grid, rows):
        back = pool.take(obj._pool_key, lambda: None)
        assert back is obj
        for f in [f for group in back.pool_groups for f in group.pool_fields]:
            if f is getattr(back, "box", None) or f is getattr(back, "inv_box", None) \
                    or f is getattr(back, "inv_cell_size", None):
                continue
            assert not np.any(f.to_numpy()), f"a field of {type(obj).__name__} kept values of the last engine"
        pool.give(back)
    assert np.allclose(state.box.to_numpy(), [box.lx, box.ly, box.lz])
    assert np.allclose(grid.inv_cell_size.to_numpy(), [grid.ncx / box.lx, grid.ncy / box.ly, grid.ncz / box.lz])
    pool.free_parked()


def signature(obj) -> tuple:
    """Every plain value an object holds besides its fields: what the kernels can bake in."""
    from taichi.lang.field import Field
    out = []
    for name, v in sorted(vars(obj).items()):
        if name.startswith("_pool") or name in ("pool_groups", "_tree", "permuted") or isinstance(v, Field):
            continue
        out.append((name, repr(v)))
    return tuple(out)


def test_every_value_the_kernels_can_bake_in_is_in_the_layout_key():
    """Objects built with every switch flipped: whenever two differ in any plain attribute, their
    layout keys differ too (an attribute missing from a key would reuse kernels compiled for
    another value)."""
    from bladeseg import runtime
    from bladeseg.effects import Effects
    from bladeseg.engine.fields import CellGrid, ParticleState
    real = runtime.current().real
    box, other_box = Box(0.05, 0.1, 0.06), Box(0.05, 0.1, 0.07)
    contacts = [ContactModel(2e-3, 0.8, 0.4), ContactModel(2e-3, 0.8, 0.4, normal_clamp=True),
                ContactModel(2e-3, 0.8, 0.4, kinematic_mass="sphere")]
    effects = [Effects(), Effects(friction=False), Effects(rotation=False), Effects(gravity=False),
               Effects(kinematic=False), Effects(images=True)]
    made = []
    for n in (10, 11):
        for b in (box, other_box):
            for c in contacts:
                for e in effects:
                    made.append((ParticleState.layout(n, real, e, b, c), ParticleState(n, real, e, b, c)))
            for cutoff in (0.01, 0.012):
                made.append((CellGrid.layout(n, b, cutoff), CellGrid(n, b, cutoff)))
        for cap in (4, 5):
            for fx in (True, False):
                for rot in (True, False):
                    made.append((NeighborRows.layout(n, cap, real, fx, rot), NeighborRows(n, cap, real, fx, rot)))
    by_key = {}
    for key, obj in made:
        by_key.setdefault(key, set()).add((type(obj).__name__, signature(obj)))
    for key, sigs in by_key.items():
        assert len(sigs) == 1, f"one layout key, objects that differ: {key}"
    assert len(by_key) == len(made), "each variation is its own layout"
    for _, obj in made:
        obj.destroy()
