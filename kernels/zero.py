"""Zeroing a set of fields in one kernel (reused engine fields, bladeseg.engine.pool).

``field.fill(0)`` compiles one kernel per field; an engine's state, grid and rows
hold ~40 fields, so one kernel per owner keeps a reuse cheap.
"""
import taichi as ti


@ti.kernel
def zero_fields(owner: ti.template()):
    """Every field in ``owner.pool_fields`` set to zero (what a fresh allocation holds)."""
    for f in ti.static(owner.pool_fields):
        for i in ti.grouped(f):
            f[i] = ti.zero(f[i])
