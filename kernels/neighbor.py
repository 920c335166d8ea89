"""Neighbour search: cell binning, counting sort, re-ordering by cell, and a
Verlet list with a skin whose tangential history survives each rebuild.

The counting sort runs as serial loops on purpose: it is O(n) once per
rebuild (every tens to hundreds of steps), it works on every backend (Taichi's
PrefixSumExecutor is CUDA/Vulkan only), and its fixed order makes the
neighbour rows - and so the force summation order - deterministic, so runs
are bitwise repeatable even with several threads.

Objects passed as ``ti.template()``:
  ``s``  particle state (bladeseg.engine.ParticleState): position (f64), kind,
         tag, radius, the fields listed in ``s.permuted`` and box lengths.
  ``g``  cell grid (bladeseg.engine.CellGrid): ncx, ncy, ncz, cell_size,
         cell_count, cell_start, fill, cell_of, perm.
  ``nl`` neighbour rows (bladeseg.engine.NeighborRows): capacity, count,
         index, history (with friction), old_count, old_tag, old_history,
         reverse_count, reverse_slot, reference, needed, lost.

Rows are half lists: a pair of free particles is stored once, in the row of
the lower index (its owner), which keeps its tangential history and computes
its force; a pair with a kinematic partner is stored in the free particle's
row. ``reverse_slot`` lists, for each free particle, the pair-buffer
entries (``row_start[owner] + k``, packed rows) where it is the partner, so it can gather its
share of the pair forces without atomics, in a fixed order.

Replicas (independent copies of a scene in one set of fields,
bladeseg.engine.core) occupy fixed index ranges and cell ranges: every
rebuild kernel works on one replica, particles ``lo..hi-1`` and cells from
``c_lo``, so a replica is re-sorted exactly when it would be alone.
"""
import taichi as ti

from bladeseg.kinds import FIRST_KINEMATIC

from .space import minimum_image


@ti.func
def cell_coords(p, g: ti.template()):
    inv = g.inv_cell_size[None]
    cx = ti.cast(ti.floor(p[0] * inv[0]), ti.i32) % g.ncx
    cy = ti.min(ti.max(ti.cast(ti.floor(p[1] * inv[1]), ti.i32), 0), g.ncy - 1)
    cz = ti.cast(ti.floor(p[2] * inv[2]), ti.i32) % g.ncz
    return cx, cy, cz


@ti.func
def cell_id(cx, cy, cz, g: ti.template()):
    return (cz * g.ncy + cy) * g.ncx + cx


@ti.kernel
def sort_by_cell(s: ti.template(), g: ti.template(), lo: ti.i32, hi: ti.i32, c_lo: ti.i32):
    """perm[new] = old index for particles lo..hi-1 (one replica), ordered by
    cell (stable); the replica's cells are c_lo .. c_lo + g.ncell - 1."""
    for c in range(c_lo, c_lo + g.ncell):
        g.cell_count[c] = 0
        g.fill[c] = 0
    ti.loop_config(serialize=True)
    for i in range(lo, hi):
        cx, cy, cz = cell_coords(s.position[i], g)
        c = c_lo + cell_id(cx, cy, cz, g)
        g.cell_of[i] = c
        g.cell_count[c] += 1
    ti.loop_config(serialize=True)
    for c in range(c_lo, c_lo + g.ncell):
        if c == c_lo:
            g.cell_start[c] = lo
        else:
            g.cell_start[c] = g.cell_start[c - 1] + g.cell_count[c - 1]
    ti.loop_config(serialize=True)
    for i in range(lo, hi):
        c = g.cell_of[i]
        g.perm[g.cell_start[c] + g.fill[c]] = i
        g.fill[c] += 1


@ti.kernel
def gather_permuted(s: ti.template(), g: ti.template(), nl: ti.template(), lo: ti.i32, hi: ti.i32):
    """Copy state into scratch in cell order, and each particle's old row
    (as partner tags, with its history) into the old-row buffers."""
    for p in range(lo, hi):
        o = g.perm[p]
        for src, tmp in ti.static(s.permuted):
            tmp[p] = src[o]
        nl.old_count[p] = nl.count[o]
        for k in range(nl.count[o]):
            nl.old_tag[p, k] = s.tag[nl.index[o, k]]
            if ti.static(s.friction):
                nl.old_history[p, k] = nl.history[o, k]


@ti.kernel
def scatter_permuted(s: ti.template(), lo: ti.i32, hi: ti.i32):
    for p in range(lo, hi):
        for src, tmp in ti.static(s.permuted):
            src[p] = tmp[p]


@ti.func
def offsets_in_reach(position, cell, reach, inv):
    """The neighbour cells along one axis (a range of offsets within -1..1)
    that may hold a partner within ``reach`` of ``position``: the cell
    below is skipped when the particle is farther than ``reach`` from its
    own cell's lower face, the one above likewise. ``cell``: the particle's
    cell index along the axis, before the periodic wrap (``frac`` then lies
    in [0, 1) even just outside the box); on the bounded axis the clipped
    index, which is right too: clipping only moves a particle outwards, so
    the faces it shares with its inner neighbours still bound them. The
    partners of a small sphere lie within about two thirds of a cell of its
    centre, so it skips about half of the 27 cells; the cells visited keep
    their order, so the rows do too."""
    frac = position * inv - ti.cast(cell, ti.f64)
    span = reach * inv
    lo, hi = -1, 1
    if frac >= span:
        lo = 0
    if frac + span < 1.0:
        hi = 0
    return lo, hi


@ti.kernel
def build_rows(s: ti.template(), g: ti.template(), nl: ti.template(), skin: ti.f64, kinematic_margin: ti.f64,
               reach_pad: ti.f64, lo: ti.i32, hi: ti.i32, c_lo: ti.i32):
    """Half Verlet rows: free particle p lists the free partners q > p and all
    kinematic partners within R_p + R_q + skin; kinematic particles own no
    row, so kinematic pairs (wall-wall, wall-blade, blade-blade) never form.
    Free-kinematic pairs use ``kinematic_margin`` = (skin + kinematic skin)/2.
    ``reach_pad`` bounds R_q + margin over every partner (a little more, for
    rounding): only cells within R_p + reach_pad are searched.
    Rows of particles lo..hi-1, partners from the replica's cells (from c_lo)."""
    nl.needed[None] = 0
    for p in range(lo, hi):
        count = 0
        if s.kind[p] < FIRST_KINEMATIC:
            xp = s.position[p]
            rp = ti.cast(s.radius[p], ti.f64)
            cx, cy, cz = cell_coords(xp, g)
            inv = g.inv_cell_size[None]
            farthest = rp + reach_pad
            # with two cells in a periodic direction, -1 and +1 are one cell: search all
            x_lo, x_hi = g.ox_lo, g.ox_hi
            if ti.static(g.ox_lo == -1):
                x_lo, x_hi = offsets_in_reach(xp[0], ti.floor(xp[0] * inv[0]), farthest, inv[0])
            z_lo, z_hi = g.oz_lo, g.oz_hi
            if ti.static(g.oz_lo == -1):
                z_lo, z_hi = offsets_in_reach(xp[2], ti.floor(xp[2] * inv[2]), farthest, inv[2])
            y_lo, y_hi = offsets_in_reach(xp[1], cy, farthest, inv[1])
            for oz in range(z_lo, z_hi + 1):
                for oy in range(y_lo, y_hi + 1):
                    ny = cy + oy
                    if 0 <= ny < g.ncy:
                        for ox in range(x_lo, x_hi + 1):
                            c = c_lo + cell_id((cx + ox) % g.ncx, ny, (cz + oz) % g.ncz, g)
                            start = g.cell_start[c]
                            for q in range(start, start + g.cell_count[c]):
                                if q > p or s.kind[q] >= FIRST_KINEMATIC:
                                    d = minimum_image(xp - s.position[q], s)
                                    margin = skin
                                    if s.kind[q] >= FIRST_KINEMATIC:
                                        margin = kinematic_margin
                                    reach = rp + ti.cast(s.radius[q], ti.f64) + margin
                                    if d.norm_sqr() < reach * reach:
                                        if count < nl.capacity:
                                            nl.index[p, count] = q
                                        count += 1
        nl.count[p] = ti.min(count, nl.capacity)
        if count > nl.capacity:
            ti.atomic_max(nl.needed[None], count)


@ti.kernel
def row_starts(s: ti.template(), nl: ti.template(), lo: ti.i32, hi: ti.i32):
    """Packed rows of particles lo..hi-1, one after another from entry
    ``lo * capacity`` (a replica's own region), serially."""
    ti.loop_config(serialize=True)
    for i in range(lo, hi):
        if i == lo:
            nl.row_start[i] = lo * nl.capacity
        else:
            nl.row_start[i] = nl.row_start[i - 1] + nl.count[i - 1]


@ti.kernel
def build_reverse(s: ti.template(), nl: ti.template(), lo: ti.i32, hi: ti.i32):
    """For each free particle of lo..hi-1, the slots of the rows where it is
    the partner, appended in row order (serial: deterministic gather order)."""
    for j in range(lo, hi):
        nl.reverse_count[j] = 0
    ti.loop_config(serialize=True)
    for i in range(lo, hi):
        for k in range(nl.count[i]):
            j = nl.index[i, k]
            if s.kind[j] < FIRST_KINEMATIC:
                m = nl.reverse_count[j]
                if m < nl.capacity:
                    nl.reverse_slot[j, m] = nl.row_start[i] + k
                else:
                    ti.atomic_max(nl.needed[None], m + 1)
                nl.reverse_count[j] = m + 1
    for j in range(lo, hi):
        nl.reverse_count[j] = ti.min(nl.reverse_count[j], nl.capacity)


@ti.kernel
def carry_history(s: ti.template(), nl: ti.template(), lo: ti.i32, hi: ti.i32):
    """Give each new row entry the tangential history its pair had before the
    rebuild, matched by particle tag (periodic wraps and re-ordering are
    harmless). Re-ordering can hand a pair to its other particle: then the
    history moves to that row with its sign flipped (beta_ji = -beta_ij).
    Only entries in contact carry history, so only they are searched."""
    nl.lost[None] = 0
    for p in range(lo, hi):
        for k in range(nl.count[p]):
            nl.history[p, k] = ti.Vector.zero(nl.history.dtype, 3)
        nl.index_of_tag[s.tag[p]] = p
    for p in range(lo, hi):
        for ko in range(nl.old_count[p]):
            h = nl.old_history[p, ko]
            if h.norm_sqr() > 0.0:
                tag = nl.old_tag[p, ko]
                found = False
                for k in range(nl.count[p]):
                    if not found and s.tag[nl.index[p, k]] == tag:
                        nl.history[p, k] = h
                        found = True
                if not found:
                    q = nl.index_of_tag[tag]
                    for k in range(nl.count[q]):
                        if not found and nl.index[q, k] == p:
                            nl.history[q, k] = -h
                            found = True
                if not found:
                    nl.lost[None] += 1


@ti.kernel
def set_reference(s: ti.template(), nl: ti.template(), lo: ti.i32, hi: ti.i32):
    for i in range(lo, hi):
        nl.reference[i] = s.position[i]
