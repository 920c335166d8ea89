"""The periodic box, kernel side: minimum image and wrapping as ``ti.func``\\ s.

Same conventions as the host module :mod:`bladeseg.space` (periodic in x and
z, bounded in y). ``s`` is the particle state (``s.box``, ``s.inv_box``:
the box lengths and their inverses, f64 fields).
"""
import taichi as ti


@ti.func
def minimum_image(d, s: ti.template()):
    """Nearest periodic image in x and z (multiplying by stored inverse
    lengths: a division per coordinate would be the costliest step of a pair)."""
    box = s.box[None]
    inv = s.inv_box[None]
    d[0] -= box[0] * ti.round(d[0] * inv[0])
    d[2] -= box[2] * ti.round(d[2] * inv[2])
    return d


@ti.func
def wrap_periodic(p, lx, lz):
    """``p`` folded into ``[0, lx) x [0, lz)`` in x and z."""
    p[0] -= lx * ti.floor(p[0] / lx)
    p[2] -= lz * ti.floor(p[2] / lz)
    # floor can land exactly on L for tiny negative values
    if p[0] >= lx:
        p[0] -= lx
    if p[2] >= lz:
        p[2] -= lz
    return p


@ti.func
def wraps(unwrapped, wrapped, s: ti.template()):
    """The whole box lengths in x and z between a position and its wrapped
    image (``wrap_periodic``): a particle's image-flag increment."""
    inv = s.inv_box[None]
    d = unwrapped - wrapped
    return ti.Vector([ti.cast(ti.round(d[0] * inv[0]), ti.i32), 0, ti.cast(ti.round(d[2] * inv[2]), ti.i32)])
