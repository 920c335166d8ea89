"""Taichi fields the engine owns: the particle state, the cell grid and the
neighbour rows, each with explicit sizes and capacities. Built after
``ti.init`` (see :mod:`bladeseg.runtime`); freed with ``destroy()``.

Optional fields (angular velocities, torques, pair torques, tangential
history, image flags, sleep state) are allocated only when their effect is on.
"""
from __future__ import annotations

import math

import numpy as np
import taichi as ti

from bladeseg import kinds as K
from bladeseg.contact import ContactModel
from bladeseg.effects import Effects
from bladeseg.errors import CapacityError
from bladeseg.space import Box

__all__ = ["ParticleState", "CellGrid", "NeighborRows", "as_field_dtype", "like"]


def place_dense(fb, shape, *fs):
    """Place fields ``fs`` densely over ``shape`` in the builder ``fb``."""
    axes = ti.i if isinstance(shape, int) else ti.ij
    for f in fs:
        fb.dense(axes, shape).place(f)


def place_rows(fb, n: int, capacity: int, *fs):
    """Place row fields ``fs`` (indexed [particle, slot]) slot-major: slot k of
    every particle is contiguous. Rows are mostly empty (a few used slots of
    tens); slot-major keeps the used ones of neighbouring particles in the
    same cache lines and pages instead of one page per row, and gives a GPU
    coalesced loads (adjacent threads, adjacent particles)."""
    for f in fs:
        fb.dense(ti.j, capacity).dense(ti.i, n).place(f)


@ti.data_oriented
class ParticleState:
    """Per-particle Taichi fields. Optional fields exist only with their effect."""

    def __init__(self, n: int, real, effects: Effects, box: Box, contact: ContactModel, replicas: int = 1):
        self.n = int(n)
        self.replicas = int(replicas)
        self.real = real
        self.friction = effects.friction
        self.rotation = effects.rotation
        self.gravity = effects.gravity
        self.kinematic = effects.kinematic
        self.revolving = effects.revolving
        self.clamp = bool(contact.normal_clamp)
        self.kinematic_infinite = contact.kinematic_mass == "infinite"
        self.lx, self.ly, self.lz = float(box.lx), float(box.ly), float(box.lz)
        vec = ti.types.vector(3, real)
        vec64 = ti.types.vector(3, ti.f64)
        fb = ti.FieldsBuilder()
        self.position = ti.field(vec64)
        self.velocity = ti.field(vec)
        self.force = ti.field(vec)
        self.radius = ti.field(real)
        self.mass = ti.field(real)
        self.inv_mass = ti.field(real)
        self.kind = ti.field(ti.i32)
        self.tag = ti.field(ti.i32)
        # kinematic motion x = anchor + prescribed_velocity * t (revolving: the anchor
        # turned by omega t, omega in prescribed_velocity[1]), in f64 whatever the
        # precision, so the blade's position is exact to round-off of f64
        self.anchor = ti.field(vec64)
        self.prescribed_velocity = ti.field(vec64)
        per_particle = [self.position, self.velocity, self.force, self.radius, self.mass,
                        self.inv_mass, self.kind, self.tag, self.anchor, self.prescribed_velocity]
        if self.rotation:
            self.angular_velocity = ti.field(vec)
            self.torque = ti.field(vec)
            self.inv_inertia = ti.field(real)
            per_particle += [self.angular_velocity, self.torque, self.inv_inertia]
        self.images = effects.images
        if self.images:
            # whole box lengths each particle has wrapped by in x and z (y stays 0)
            self.image = ti.field(ti.types.vector(3, ti.i32))
            per_particle.append(self.image)
        self.sleep = effects.sleep
        if self.sleep:
            # kernels/sleep.py: asleep flag, calm steps in a row, the net force the calm
            # began with, and "a pair with an awake partner changed this step"
            self.asleep = ti.field(ti.i32)
            self.calm_steps = ti.field(ti.i32)
            self.rest_force = ti.field(vec)
            self.touched = ti.field(ti.i32)
            per_particle += [self.asleep, self.calm_steps, self.rest_force, self.touched]
        if self.replicas > 1:
            # which replica each index belongs to (replicas keep their index ranges:
            # not permuted), and each replica's status bits of the last step
            self.replica = ti.field(ti.i32)
            per_particle.append(self.replica)
        place_dense(fb, self.n, *per_particle)
        if self.replicas > 1:
            self.replica_status = ti.field(ti.i32)
            place_dense(fb, self.replicas, self.replica_status)
        permuted = [self.position, self.velocity, self.radius, self.mass, self.inv_mass,
                    self.kind, self.tag, self.anchor, self.prescribed_velocity]
        if self.rotation:
            permuted += [self.angular_velocity, self.inv_inertia]
        if self.images:
            permuted.append(self.image)
        if self.sleep:
            permuted += [self.asleep, self.calm_steps, self.rest_force]
        scratch = [like(f) for f in permuted]
        place_dense(fb, self.n, *scratch)
        self.permuted = list(zip(permuted, scratch))
        self.kn_per_mass = ti.field(real)
        self.gamma_n = ti.field(real)
        self.mu = ti.field(real)
        place_dense(fb, (K.N_KINDS, K.N_KINDS), self.kn_per_mass, self.gamma_n, self.mu)
        self.status = ti.field(ti.i32)
        self.bad_index = ti.field(ti.i32)
        # box lengths as f64 data, not kernel constants: a Python float inlined
        # into a kernel takes the default (possibly f32) precision
        self.box = ti.Vector.field(3, ti.f64)
        self.inv_box = ti.Vector.field(3, ti.f64)
        fb.place(self.status, self.bad_index, self.box, self.inv_box)
        # the step's constants (dt, gravity x y z, (skin/2)^2, (kinematic skin/2)^2), written by
        # the engine; with the sleep effect its per-step arguments (kernels/sleep.py)
        self.step_constants = ti.Vector.field(6, ti.f64)
        fb.place(self.step_constants)
        if self.sleep:
            self.sleep_args = ti.Vector.field(6, ti.f64)
            fb.place(self.sleep_args)
        if self.revolving:
            # the revolving blade's axis (cx, 0, cz) [m]; its angular speed is in
            # prescribed_velocity (bladeseg.motion)
            self.axis = ti.Vector.field(3, ti.f64)
            fb.place(self.axis)
        # partial sums of the kinetic energy on GPU backends (kernels/integrate.py)
        self.energy_block_size = max(1, math.isqrt(self.n - 1) + 1)
        self.energy_block = ti.field(ti.f64)
        place_dense(fb, -(-self.n // self.energy_block_size), self.energy_block)
        self._tree = fb.finalize()
        self.write_constants()

    @staticmethod
    def layout(n: int, real, effects: Effects, box: Box, contact: ContactModel, replicas: int = 1) -> tuple:
        """What the fields and the kernels compiled for them depend on (bladeseg.engine.pool)."""
        return ("state", int(n), real, effects, float(box.lx), float(box.ly), float(box.lz),
                bool(contact.normal_clamp), contact.kinematic_mass == "infinite", int(replicas))

    def write_constants(self):
        """The values the fields hold from their allocation on (again after a reuse)."""
        self.box[None] = [self.lx, self.ly, self.lz]
        self.inv_box[None] = [1.0 / self.lx, 1.0 / self.ly, 1.0 / self.lz]

    def destroy(self):
        self._tree.destroy()


def as_field_dtype(f, a):
    """A saved array cast to the field's dtype, so a state saved in one
    precision loads into the other."""
    return np.ascontiguousarray(np.asarray(a), dtype=ti.lang.util.to_numpy_type(f.dtype))


def like(f):
    if isinstance(f, ti.MatrixField):
        return ti.Vector.field(f.n, f.dtype)
    return ti.field(f.dtype)


@ti.data_oriented
class CellGrid:
    """Cells at least one cutoff wide; each periodic direction needs >= 2.
    With several replicas each has its own ``ncell`` cells, replica r's from
    ``r * ncell`` on (kernels/neighbor.py)."""

    def __init__(self, n: int, box: Box, cutoff: float, replicas: int = 1):
        self.ncx = int(math.floor(box.lx / cutoff))
        self.ncz = int(math.floor(box.lz / cutoff))
        # floor, not ceil: a cell shorter than the cutoff would hide partners two cells away
        self.ncy = max(1, int(math.floor(box.ly / cutoff)))
        for name, count, length in (("x", self.ncx, box.lx), ("z", self.ncz, box.lz)):
            if count < 2:
                raise ValueError(
                    f"the periodic {name} length {length:.4g} m is shorter than two neighbour "
                    f"cutoffs (2 x {cutoff:.4g} m = largest diameter + skin): a particle would meet "
                    f"several images of a partner; make the domain at least {2 * cutoff:.4g} m")
        self.cell_size_x = box.lx / self.ncx
        self.cell_size_y = box.ly / self.ncy
        self.cell_size_z = box.lz / self.ncz
        # with exactly two cells the -1 and +1 neighbours are the same cell
        self.ox_lo, self.ox_hi = (-1, 1) if self.ncx >= 3 else (0, 1)
        self.oz_lo, self.oz_hi = (-1, 1) if self.ncz >= 3 else (0, 1)
        ncell = self.ncx * self.ncy * self.ncz
        self.ncell = ncell
        self.replicas = int(replicas)
        fb = ti.FieldsBuilder()
        self.cell_count, self.cell_start, self.fill = ti.field(ti.i32), ti.field(ti.i32), ti.field(ti.i32)
        place_dense(fb, ncell * self.replicas, self.cell_count, self.cell_start, self.fill)
        self.cell_of, self.perm, self.rank = ti.field(ti.i32), ti.field(ti.i32), ti.field(ti.i32)
        place_dense(fb, int(n), self.cell_of, self.perm, self.rank)
        # the parallel sort's two-level scan (kernels/neighbor_parallel.py): blocks of
        # ~sqrt(cells) cells, so both levels are ~sqrt(cells) long
        self.scan_block = max(1, math.isqrt(ncell - 1) + 1)
        self.block_sum, self.block_offset = ti.field(ti.i32), ti.field(ti.i32)
        place_dense(fb, -(-ncell // self.scan_block), self.block_sum, self.block_offset)
        self.inv_cell_size = ti.Vector.field(3, ti.f64)
        fb.place(self.inv_cell_size)
        self._tree = fb.finalize()
        self._inv_cell_size = (self.ncx / box.lx, self.ncy / box.ly, self.ncz / box.lz)
        self.write_constants()

    @staticmethod
    def layout(n: int, box: Box, cutoff: float, replicas: int = 1) -> tuple:
        return ("grid", int(n), float(box.lx), float(box.ly), float(box.lz), float(cutoff), int(replicas))

    def write_constants(self):
        self.inv_cell_size[None] = list(self._inv_cell_size)

    def destroy(self):
        self._tree.destroy()


@ti.data_oriented
class NeighborRows:
    """Verlet rows with an explicit capacity (partners per particle).

    The pair buffers (``pair_force``, ``pair_torque``: the partner's share of
    each pair) are packed: row i's slot k is entry ``row_start[i] + k``, rows
    one after another, so a particle's gather through ``reverse_slot`` (which
    holds those entries) reads a few hundred kilobytes of neighbouring rows
    instead of lines spread over ``capacity`` slot arrays. ``row_start`` is
    laid out at each rebuild; replica r's rows start at ``lo * capacity``."""

    def __init__(self, n: int, capacity: int, real, friction: bool, rotation: bool):
        self.capacity = int(capacity)
        if n * self.capacity >= 2 ** 31:
            raise CapacityError(f"{n} particles x {capacity} partners overflows 32-bit row slots")
        fb = ti.FieldsBuilder()
        self.count, self.old_count = ti.field(ti.i32), ti.field(ti.i32)
        self.reverse_count, self.index_of_tag = ti.field(ti.i32), ti.field(ti.i32)
        self.reference = ti.Vector.field(3, ti.f64)
        place_dense(fb, int(n), self.count, self.old_count, self.reverse_count, self.index_of_tag, self.reference)
        self.row_start = ti.field(ti.i32)
        place_dense(fb, int(n), self.row_start)
        self.index, self.old_tag, self.reverse_slot = ti.field(ti.i32), ti.field(ti.i32), ti.field(ti.i32)
        rows = [self.index, self.old_tag, self.reverse_slot]
        self.pair_force = ti.Vector.field(3, real)
        packed = [self.pair_force]
        if rotation:
            self.pair_torque = ti.Vector.field(3, real)
            packed.append(self.pair_torque)
        place_dense(fb, int(n) * self.capacity, *packed)
        # the parallel layout of row_start (kernels/neighbor_parallel.py): blocks of ~sqrt(n) rows
        self.scan_block = max(1, math.isqrt(max(int(n), 1) - 1) + 1)
        self.block_sum, self.block_offset = ti.field(ti.i32), ti.field(ti.i32)
        place_dense(fb, -(-int(n) // self.scan_block), self.block_sum, self.block_offset)
        if friction:
            self.history = ti.Vector.field(3, real)
            self.old_history = ti.Vector.field(3, real)
            rows += [self.history, self.old_history]
        place_rows(fb, int(n), self.capacity, *rows)
        self.needed, self.lost = ti.field(ti.i32), ti.field(ti.i32)
        fb.place(self.needed, self.lost)
        self._tree = fb.finalize()
        self.write_constants()

    @staticmethod
    def layout(n: int, capacity: int, real, friction: bool, rotation: bool) -> tuple:
        return ("rows", int(n), int(capacity), real, bool(friction), bool(rotation))

    def write_constants(self):
        """Nothing beyond zeros; the write is a host access, which makes Taichi check the fields
        made since its last check now: a set destroyed unused (never launched with) would
        otherwise be checked later, after its memory is gone, and fail a later engine's start."""
        self.needed[None] = 0

    def destroy(self):
        self._tree.destroy()


