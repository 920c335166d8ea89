"""The neighbour rebuild, driven from the host: re-sort by cell, list the
rows, grow them on overflow, carry the tangential history, lay out the
packed pair buffers and the reverse slots (the kernels are in
``bladeseg.kernels.neighbor`` and, without serial loops for GPU backends,
``neighbor_parallel``).

With batched replicas only the replicas that need it are rebuilt
(:func:`replicas_to_rebuild`), each over its own index and cell range, so
each replica is rebuilt exactly when it would be alone; rows grown for one
replica keep every other replica's rows as they were.
"""
from __future__ import annotations

import math

import numpy as np

import bladeseg.engine.pool as pool
from bladeseg.engine.fields import NeighborRows
from bladeseg.errors import CapacityError, InvalidStateError
from bladeseg.kernels import integrate as ki
from bladeseg.kernels import neighbor as kn
from bladeseg.kernels import neighbor_parallel as knp

__all__ = ["rebuild", "new_rows", "replicas_to_rebuild", "in_replica"]


def rebuild(engine, replicas=None):
    """Rebuild every replica, or those listed."""
    for r in (range(engine.replicas) if replicas is None else replicas):
        _rebuild_span(engine, *engine.spans[r])
        engine.replica_rebuilds[r] += 1
    engine.stale_pairs = True
    engine.stats.rebuilds += 1


def _sort(engine):
    return knp if engine.parallel_rebuild else kn


def _rebuild_span(engine, lo: int, hi: int, c_lo: int):
    s, g = engine.state, engine.grid
    sort = _sort(engine)
    sort.sort_by_cell(s, g, lo, hi, c_lo)
    kn.gather_permuted(s, g, engine.rows, lo, hi)
    kn.scatter_permuted(s, lo, hi)
    while True:
        kn.build_rows(s, g, engine.rows, engine.skin, 0.5 * (engine.skin + engine.kinematic_skin),
                      engine.reach_pad, lo, hi, c_lo)
        if int(engine.rows.needed[None]) == 0:
            sort.row_starts(s, engine.rows, lo, hi)
            sort.build_reverse(s, engine.rows, lo, hi)
        needed = int(engine.rows.needed[None])
        if needed == 0:
            break
        _grow_rows(engine, needed, (lo, hi))
    if s.friction:
        kn.carry_history(s, engine.rows, lo, hi)
        lost = int(engine.rows.lost[None])
        if lost:
            raise InvalidStateError(
                f"step {engine.step_count}: {lost} contacts lost their tangential history at a "
                f"neighbour rebuild (a pair separated by more than the skin in one list "
                f"lifetime){in_replica(engine, lo)}; the time step is too large for these speeds")
    kn.set_reference(s, engine.rows, lo, hi)


def in_replica(engine, index: int) -> str:
    """`` in replica r`` for the replica holding ``index`` (nothing for one replica)."""
    if engine.replicas == 1:
        return ""
    return f" in replica {int(np.searchsorted(engine.replica_edges, index, side='right')) - 1}"


def new_rows(engine, capacity: int) -> NeighborRows:
    fx, rot = engine.effects.friction, engine.effects.rotation
    return pool.take(NeighborRows.layout(engine.n, capacity, engine.rt.real, fx, rot),
                     lambda: NeighborRows(engine.n, capacity, engine.rt.real, fx, rot))


def _padded(a: np.ndarray, capacity: int) -> np.ndarray:
    out = np.zeros((a.shape[0], capacity) + a.shape[2:], dtype=a.dtype)
    out[:, :a.shape[1]] = a
    return out


def _grow_rows(engine, needed: int, rebuilding: tuple):
    """Rows of a larger capacity: the old rows and history of the replica
    being rebuilt (``rebuilding``: its index range) for its rebuild to carry
    on, and every other replica's rows as they stand, with their packed
    layout and reverse slots laid out again for the new capacity."""
    new_cap = int(math.ceil(needed * 1.25)) + 2
    if new_cap > engine.MAX_CAPACITY:
        raise CapacityError(
            f"a particle has {needed} neighbours within reach, more than the limit of "
            f"{engine.MAX_CAPACITY}; reduce the size ratio or the skin (neighbor_capacity knob)")
    old = engine.rows
    keep = {name: getattr(old, name).to_numpy() for name in ("old_count", "reference", "count")}
    rows_kept = ["old_tag", "index"] + (["old_history", "history"] if engine.effects.friction else [])
    keep.update({name: _padded(getattr(old, name).to_numpy(), new_cap) for name in rows_kept})
    pool.give(old)
    rows = new_rows(engine, new_cap)
    for name, value in keep.items():
        getattr(rows, name).from_numpy(value)
    engine.rows = rows
    engine.stats.capacity_growths += 1
    sort = _sort(engine)
    for lo, hi, _ in engine.spans:
        if (lo, hi) != rebuilding:
            sort.row_starts(engine.state, rows, lo, hi)
            sort.build_reverse(engine.state, rows, lo, hi)


def replicas_to_rebuild(engine):
    """None (all) for one replica; else those with a particle past its half
    skin, or all if round-off let the recheck find none."""
    if engine.replicas == 1:
        return None
    ki.replicas_to_rebuild(engine.state, engine.rows)
    marked = np.nonzero(engine.state.replica_status.to_numpy())[0]
    return marked if len(marked) else None
