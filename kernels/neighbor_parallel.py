"""The rebuild's counting sort and reverse-slot lists without serial loops,
for GPU backends; results identical to the serial kernels of
kernels/neighbor.py, bit for bit.

Why not the serial loops everywhere: on a GPU a serial loop runs on one
thread, and Taichi's Vulkan backend silently skips a serialized loop of more
than 65 535 iterations (measured with Taichi 1.7.4 on lavapipe: the loop body
never runs, no error), which left ``cell_start`` and ``perm`` zero for grids
or beds past that size.

Determinism without serial order: integer atomics hand out slots in an order
that depends on thread timing, so each short segment (a cell's particles, a
particle's reverse slots) is sorted afterwards by its values. The serial
kernels produce exactly these sorted segments (stable counting sort: a cell's
particles in ascending index; reverse slots appended in row order, so in
ascending slot value), hence the same bits on every backend.

The exclusive scans (the cell counts into cell starts, the row counts into
packed row starts) are two-level (:func:`exclusive_scan`): blocks summed in
parallel, each block's offset the sum of the blocks before it (computed in
parallel; ~sqrt(n) blocks of ~sqrt(n) entries).
Integer sums are exact, so the order does not matter.

Objects passed as ``ti.template()`` are those of kernels/neighbor.py; the
grid also carries ``rank`` (per particle) and ``block_sum``, ``block_offset``.
"""
import taichi as ti

from bladeseg.kinds import FIRST_KINEMATIC

from .neighbor import cell_coords, cell_id


@ti.func
def sort_segment(f: ti.template(), row, start, length):
    """Insertion sort of ``f[row, start:start + length]`` (``row`` < 0: a 1-D
    field) in ascending order; segments are a few entries long."""
    for a in range(start + 1, start + length):
        a_val = read(f, row, a)
        b = a - 1
        while b >= start and read(f, row, b) > a_val:
            write(f, row, b + 1, read(f, row, b))
            b -= 1
        write(f, row, b + 1, a_val)


@ti.func
def read(f: ti.template(), row, k):
    v = 0
    if ti.static(len(f.shape) == 1):
        v = f[k]
    else:
        v = f[row, k]
    return v


@ti.func
def write(f: ti.template(), row, k, v):
    if ti.static(len(f.shape) == 1):
        f[k] = v
    else:
        f[row, k] = v


@ti.func
def exclusive_scan(count: ti.template(), start: ti.template(), first, length, base, block, block_sum: ti.template(),
                   block_offset: ti.template()):
    """``start[first + k] = base + sum(count[first:first + k])`` for k < length,
    in two levels: blocks of ``block`` entries summed in parallel, each
    block's offset the sum of the blocks before it (its loops are the
    calling kernel's top-level, parallel loops)."""
    blocks = (length + block - 1) // block
    for b in range(blocks):
        total = 0
        for k in range(b * block, ti.min((b + 1) * block, length)):
            total += count[first + k]
        block_sum[b] = total
    for b in range(blocks):
        offset = base
        for a in range(b):
            offset += block_sum[a]
        block_offset[b] = offset
    for b in range(blocks):
        running = block_offset[b]
        for k in range(b * block, ti.min((b + 1) * block, length)):
            start[first + k] = running
            running += count[first + k]


@ti.kernel
def sort_by_cell(s: ti.template(), g: ti.template(), lo: ti.i32, hi: ti.i32, c_lo: ti.i32):
    """perm[new] = old index for particles lo..hi-1 (one replica, cells from
    c_lo), ordered by cell, ascending index within a cell (the serial
    kernel's stable order)."""
    for c in range(c_lo, c_lo + g.ncell):
        g.cell_count[c] = 0
    for i in range(lo, hi):
        cx, cy, cz = cell_coords(s.position[i], g)
        c = c_lo + cell_id(cx, cy, cz, g)
        g.cell_of[i] = c
        g.rank[i] = ti.atomic_add(g.cell_count[c], 1)
    exclusive_scan(g.cell_count, g.cell_start, c_lo, g.ncell, lo, g.scan_block, g.block_sum, g.block_offset)
    for i in range(lo, hi):
        g.perm[g.cell_start[g.cell_of[i]] + g.rank[i]] = i
    for c in range(c_lo, c_lo + g.ncell):
        sort_segment(g.perm, -1, g.cell_start[c], g.cell_count[c])


@ti.kernel
def row_starts(s: ti.template(), nl: ti.template(), lo: ti.i32, hi: ti.i32):
    """The serial kernel's packed row starts (kernels/neighbor.py), by the
    same two-level scan as the cell starts, over blocks of ``nl.scan_block`` rows."""
    exclusive_scan(nl.count, nl.row_start, lo, hi - lo, lo * nl.capacity, nl.scan_block, nl.block_sum,
                   nl.block_offset)


@ti.kernel
def build_reverse(s: ti.template(), nl: ti.template(), lo: ti.i32, hi: ti.i32):
    """For each free particle, the slots of the rows where it is the partner,
    in ascending slot order (the serial kernel's row order). On overflow the
    kept slots differ from the serial kernel's, but ``needed`` is set and the
    engine grows the rows and rebuilds before anything reads them."""
    for j in range(lo, hi):
        nl.reverse_count[j] = 0
    for i0, k in ti.ndrange(hi - lo, nl.capacity):
        i = lo + i0
        if k < nl.count[i]:
            j = nl.index[i, k]
            if s.kind[j] < FIRST_KINEMATIC:
                m = ti.atomic_add(nl.reverse_count[j], 1)
                if m < nl.capacity:
                    nl.reverse_slot[j, m] = nl.row_start[i] + k
                else:
                    ti.atomic_max(nl.needed[None], m + 1)
    for j in range(lo, hi):
        count = ti.min(nl.reverse_count[j], nl.capacity)
        nl.reverse_count[j] = count
        sort_segment(nl.reverse_slot, j, 0, count)
