"""The Verlet rows against an O(n^2) search: every pair within reach is
listed, once, in its owner's row, and nothing else.

The rebuild searches only the neighbour cells within a particle's reach
(kernels/neighbor.py): for a small sphere beside large ones most of the 27
cells are skipped, so the beds here mix radii 2.5 apart, as the study does,
with frozen wall spheres (their own margin), in boxes of three and more
cells per periodic direction and of two (where -1 and +1 are one cell)."""
import numpy as np
import pytest

from bladeseg import kinds as K
from bladeseg.effects import Effects
from bladeseg.engine import Engine
from bladeseg.particles import ParticleArrays
from bladeseg.space import Box

from tests.support import SOFT

R_LARGE, R_SMALL, R_WALL, SKIN = 4e-3, 1.6e-3, 1.1e-3, 0.4e-3


def mixed_bed(box: Box, seed: int):
    """Random centres (overlaps allowed: only the rows are looked at), a
    tenth of them large, a floor of wall spheres."""
    rng = np.random.default_rng(seed)
    n = int(box.lx * box.ly * box.lz / (2.2 * R_SMALL) ** 3)
    pos = rng.uniform([0, R_LARGE, 0], [box.lx, box.ly - R_LARGE, box.lz], size=(n, 3))
    rad = np.where(rng.random(n) < 0.1, R_LARGE, R_SMALL) * rng.uniform(0.9, 1.0, n)
    kind = np.where(rad > 2 * R_SMALL, K.LARGE, K.SMALL)
    gx, gz = np.meshgrid(np.arange(0, box.lx, 2 * R_WALL), np.arange(0, box.lz, 2 * R_WALL))
    wall = np.column_stack([gx.ravel(), np.full(gx.size, R_WALL), gz.ravel()])
    pos = np.vstack([pos, wall])
    rad = np.concatenate([rad, np.full(len(wall), R_WALL)])
    kind = np.concatenate([kind, np.full(len(wall), K.WALL)])
    return ParticleArrays(pos, rad, kind)


def listed_pairs(e: Engine) -> set:
    """(tag of the owner, tag of the partner) for every row entry."""
    tag = e.state.tag.to_numpy()
    count, index = e.rows.count.to_numpy(), e.rows.index.to_numpy()
    return {(tag[p], tag[index[p, k]]) for p in range(e.n) for k in range(count[p])}


def pairs_in_reach(p: ParticleArrays, box: Box, skin: float, kinematic_margin: float) -> set:
    """The rows' rule by brute force, in tags: free pairs within R_i + R_j +
    skin once, owned by the lower position in cell order (so both orders are
    accepted here and the test below checks each pair once); free-kinematic
    pairs within R_i + R_j + kinematic_margin, owned by the free sphere."""
    kinematic = p.is_kinematic
    out = set()
    for i in np.nonzero(~kinematic)[0]:
        d = box.minimum_image(p.position[i] - p.position)
        dist = np.linalg.norm(d, axis=1)
        margin = np.where(kinematic, kinematic_margin, skin)
        near = np.nonzero(dist < p.radius[i] + p.radius + margin)[0]
        out.update((int(i), int(j)) for j in near if j != i and (kinematic[j] or i < j))
    return out


@pytest.mark.parametrize("cells", [5, 2], ids=["five cells", "two cells"])
def test_rows_list_every_pair_within_reach_and_nothing_else(cells):
    cutoff = 2 * R_LARGE + SKIN
    box = Box(cells * cutoff * 1.05, 3.3 * cutoff, cells * cutoff * 1.05)
    p = mixed_bed(box, seed=cells)
    e = Engine(p, box, SOFT, effects=Effects(gravity=False), skin=SKIN)
    assert (e.grid.ncx, e.grid.ncz) == (cells, cells)
    margin = 0.5 * (e.skin + e.kinematic_skin)
    want = pairs_in_reach(p, box, e.skin, margin)
    got = listed_pairs(e)
    # a free pair may be owned by either sphere (the lower index in cell order)
    kinematic = p.is_kinematic
    unordered = {(min(i, j), max(i, j)) if not kinematic[j] else (i, j) for i, j in got}
    assert len(unordered) == len(got), "a pair is listed twice"
    assert unordered == want, (f"{len(want - unordered)} pairs within reach missing, "
                               f"{len(unordered - want)} listed beyond reach")
    # the skipped cells matter here: small spheres beside large ones, walls below
    assert sum(1 for i, j in want if kinematic[j]) > 10
    small = p.kind == K.SMALL
    assert sum(1 for i, j in want if small[i] != small[j]) > 10
    e.close()
