"""The rebuild without serial loops (kernels/neighbor_parallel.py), the GPU
backends' default: the same cell order, reverse lists and trajectories as the
serial kernels, bit for bit, also past the 65 535 iterations at which Taichi's
Vulkan backend skips a serialized loop."""
import numpy as np
import pytest

from bladeseg import kinds as K
from bladeseg.effects import Effects
from bladeseg.engine import Engine
from bladeseg.particles import ParticleArrays
from bladeseg.space import Box

from tests.support import SOFT, small_pile


def run(p, box, parallel, steps=1500, **kw):
    e = Engine(p, box, SOFT, parallel_rebuild=parallel, **kw)
    first = dict(perm=e.grid.perm.to_numpy(), start=e.grid.cell_start.to_numpy(),
                 count=e.rows.reverse_count.to_numpy(), slots=e.rows.reverse_slot.to_numpy())
    e.step(steps)
    out = dict(x=e.positions(), v=e.velocities(), w=e.angular_velocities(), history=e.contact_history(),
               rebuilds=e.stats.rebuilds, growths=e.stats.capacity_growths, ke=e.kinetic_energy())
    e.close()
    return first, out


def reverse_lists(d):
    return [tuple(d["slots"][j, :d["count"][j]]) for j in range(len(d["count"]))]


@pytest.mark.parametrize("capacity", [None, 2])
def test_parallel_rebuild_gives_the_serial_bits(capacity):
    """A settling pile on frozen floor spheres (free-free and free-wall pairs,
    rebuilds, tangential history); ``capacity=2`` makes the rows overflow and
    grow, the path where the parallel reverse lists keep other slots than the
    serial ones until the rebuild is redone."""
    p, box = small_pile(seed=5)
    serial_first, serial = run(p, box, False, neighbor_capacity=capacity)
    parallel_first, parallel = run(p, box, True, neighbor_capacity=capacity)
    assert serial["rebuilds"] > 3, "the run must rebuild, or the rebuild is not tested"
    if capacity:
        assert serial["growths"] > 0 and parallel["growths"] == serial["growths"]
    for k in ("perm", "start"):
        assert np.array_equal(serial_first[k], parallel_first[k]), k
    assert reverse_lists(serial_first) == reverse_lists(parallel_first)
    assert serial["rebuilds"] == parallel["rebuilds"]
    for k in ("x", "v", "w"):
        assert np.array_equal(serial[k], parallel[k]), k
    assert serial["history"].keys() == parallel["history"].keys() and serial["history"]
    for pair, h in serial["history"].items():
        assert np.array_equal(h, parallel["history"][pair]), pair
    # the blocked sum differs from the serial one only in round-off
    assert parallel["ke"] == pytest.approx(serial["ke"], rel=1e-12)


def test_parallel_sort_past_65535_cells():
    """A sparse box of 95 697 cells (more than Vulkan runs in a serialized loop):
    cell starts and order equal a stable sort by cell id, computed here."""
    L, spacing, r = 0.1, 0.05, 2e-3
    pos = []
    for n in range(20):
        x = spacing * (n + 0.5)
        pos += [[x, L / 2, L / 2 - r - 1e-4], [x, L / 2, L / 2 + r + 1e-4], [x, 0.3 * L, 0.8 * L]]
    pos = np.array(pos)
    p = ParticleArrays(pos, [r] * len(pos), [K.SMALL] * len(pos))
    e = Engine(p, Box(spacing * 20, L, L), SOFT, parallel_rebuild=True,
               effects=Effects(gravity=False, friction=False, rotation=False, kinematic=False))
    g = e.grid
    ncell = g.ncx * g.ncy * g.ncz
    assert ncell > 65535 and g.block_sum.shape[0] * g.scan_block >= ncell
    inv = np.array([g.ncx, g.ncy, g.ncz]) / np.array([e.box.lx, e.box.ly, e.box.lz])
    c = np.floor(pos * inv).astype(int)
    cell = (c[:, 2] * g.ncy + c[:, 1]) * g.ncx + c[:, 0]
    # the engine's initial order is the input's; the first rebuild sorts it
    assert np.array_equal(g.perm.to_numpy(), np.argsort(cell, kind="stable"))
    counts = np.bincount(cell, minlength=ncell)
    assert np.array_equal(g.cell_start.to_numpy(), np.concatenate([[0], np.cumsum(counts)[:-1]]))
    assert int(e.rows.count.to_numpy().sum()) == 20, "each head-on pair is listed once"
    e.close()
