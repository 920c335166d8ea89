"""What a scene will cost before anything is allocated, and the refusal of
what cannot work here.

* Memory: the engine's Taichi fields (particle state and its permutation
  scratch, the cell grid, the neighbour rows with pair forces, pair torques
  and tangential history, :mod:`bladeseg.engine.fields`), one host copy of
  the engine state (a checkpoint or the settled-bed cache holds one) and the
  built particle arrays. A scene whose estimate exceeds the memory available
  on this machine (``MemAvailable`` of ``/proc/meminfo``, else
  ``os.sysconf``) is refused with the estimate; ``BLADESEG_ALLOW_LARGE=1``
  in the environment lets it try anyway. The estimate leaves out Taichi's
  runtime and compiled kernels (the resident memory of one engine grew by
  29 MiB more than the estimate for the demo, 5 MiB more for h5.7-r2.5,
  docs/measurements/memory-estimate.md) and the rows' growth past the
  first rebuild. On a GPU backend the fields live in device memory, which is not
  checked; the host copies are of the same size, so the host check still
  applies.
* Time: particle-steps per pass over the throughput measured on 2 CPU cores
  (:data:`MEASURED_RATES`), stated in the refusals.
* Steps: a pass or a settle of more than :data:`MAX_STEPS` steps is refused.

Numpy and the standard library only (no Taichi): the scene checks run before
any runtime starts.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Optional

from bladeseg.build import blade_layout, build_box, wall_lattice

__all__ = ["MEASURED_RATES", "estimated_rate", "duration", "MAX_STEPS", "ALLOW_LARGE_ENV", "MemoryEstimate",
           "row_capacity", "memory_estimate", "available_memory", "resource_errors"]

MEASURED_RATES = ((3881, 3.4e6), (14790, 1.05e7), (46047, 5.6e6))
"""Throughput [particle-steps/s] on 2 CPU cores in f64: the ``demo`` preset
(3881 particles, 30 passes) and one full pass of ``h5.7-r2.5`` (14 790
particles), measured; for the ``h11`` beds (46 047 particles) that pass's
rate times 0.53, the ratio of ``bladeseg bench engine`` throughputs of the
h = 11 d_L bed and the shallow one timed alternately (docs/performance.md).
:func:`estimated_rate` interpolates in the particle count between them and
holds the last value beyond (the ``h16.3`` beds were not measured)."""

MAX_STEPS = 10 ** 8
"""Most time steps one pass (or the settling) may take. The study's longest
pass is 848 000 steps; 1e8 is more than 100 times that, and at the fastest
throughput measured here (1.05e7 particle-steps/s) even the ``tiny`` bed
(about 700 particles) would need about 2 h per pass and a study bed months:
a scene beyond it has a contact time, a blade speed or a box that is a
mistake, not a plan."""

ALLOW_LARGE_ENV = "BLADESEG_ALLOW_LARGE"
"""Environment variable: ``1`` lets a scene run whose memory estimate exceeds
the memory available here."""

_GIB = 2.0 ** 30


def estimated_rate(n_particles: int) -> float:
    """Particle-steps per second for ``n_particles``, from :data:`MEASURED_RATES`."""
    for (n0, r0), (n1, r1) in zip(MEASURED_RATES, MEASURED_RATES[1:]):
        if n_particles <= n1:
            w = max(0.0, (n_particles - n0) / (n1 - n0))
            return r0 + w * (r1 - r0)
    return MEASURED_RATES[-1][1]


def duration(seconds: float) -> str:
    """A duration in the largest unit that keeps it readable."""
    if seconds < 10:
        return f"{seconds:.2g} s"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} d"


@dataclass(frozen=True)
class MemoryEstimate:
    """Bytes a scene's engine needs, by part."""
    particles: int
    capacity: int
    cells: int
    fields: int          # Taichi fields: state, scratch, cells, rows
    rows: int            # of which the neighbour rows
    host_copies: int     # one engine state on the host, and the built particle arrays

    @property
    def total(self) -> int:
        return self.fields + self.host_copies

    def describe(self) -> str:
        return (f"{self.total / _GIB:.3g} GiB ({self.particles} particles x {self.capacity} neighbour slots: "
                f"rows {self.rows / _GIB:.3g} GiB, other fields {(self.fields - self.rows) / _GIB:.3g} GiB "
                f"over {self.cells} cells, host copies {self.host_copies / _GIB:.3g} GiB)")


def row_capacity(scene) -> int:
    """Neighbour slots per particle the estimate counts: the engine's own
    first guess (``Engine._estimate_capacity``: a random packing, phi = 0.64,
    of the smallest bed spheres within reach of the largest, 25 % margin, and
    8 for wall and blade spheres), or, when more, the partners of a largest
    sphere resting on the wall: that packing over the upper half of its shell
    and the wall spheres within the engine's free-kinematic reach
    (``R_i + R_j + (skin + kinematic_skin)/2``, the kinematic skin as the
    engine picks it) on a disc of the lattice, with the rows' growth margin
    (x 1.25 + 2, ``Engine._grow_rows``). The blade's spheres stand in a
    plane too and are counted the same way when they are more. An estimate
    of the rows after the first rebuild, not of their later growth."""
    skin = scene.numerics.skin
    big, small = 0.5 * scene.d_max, 0.5 * scene.d_min
    reach = big + small + skin
    shell = (reach ** 3 - big ** 3) / small ** 3
    first = min(4096, max(16, math.ceil(0.64 * shell * 1.25 + 8)))
    kinematic = [(0.5 * scene.wall.diameter, lambda: wall_lattice(scene).ax * wall_lattice(scene).az)
                 ] if scene.has_wall else []
    if scene.has_blade:
        kinematic.append((0.5 * scene.blade.diameter, lambda: blade_layout(scene).sx * scene.blade.diameter))
    if not kinematic:
        return first
    r_kin = max(r for r, _ in kinematic)
    speed = scene.blade.speed if scene.has_blade else 0.0
    kin_skin = min(max(skin, 100.0 * speed * scene.dt), max(skin, skin + 2.0 * max(0.0, big - r_kin)))
    planes = []
    for r, area in kinematic:
        far = big + r + 0.5 * (skin + kin_skin)           # listed up to this centre distance
        near = big + r                                    # the plane of centres, touching
        planes.append(math.pi * max(far * far - near * near, 0.0) / area())
    touching = 0.5 * 0.64 * shell + max(planes)
    return int(min(4096, max(first, math.ceil(touching * 1.25) + 2)))


def memory_estimate(scene, counts) -> MemoryEstimate:
    """The :class:`MemoryEstimate` of ``scene`` with ``counts`` (its
    :class:`bladeseg.build.ParticleCounts`), from the field layout of
    :mod:`bladeseg.engine.fields`."""
    r = 4 if scene.numerics.precision == "f32" else 8
    rot, fric = scene.effects.rotation, scene.effects.friction
    n = counts.total
    cap = row_capacity(scene)
    # position, anchor, prescribed velocity (f64 vectors), kind, tag; velocity,
    # force, radius, mass, inverse mass; rotation: angular velocity, torque, inverse inertia
    state = 3 * 24 + 8 + 9 * r + (7 * r if rot else 0)
    permuted = 3 * 24 + 8 + 6 * r + (4 * r if rot else 0)   # the scratch copy, and a saved state
    box = build_box(scene)  # the annulus: the square around it
    cells = (max(1, math.floor(box.lx / scene.cutoff)) * max(1, math.floor(scene.ly / scene.cutoff))
             * max(1, math.floor(box.lz / scene.cutoff)))
    per_row = 4 * 4 + 24                                   # counts, index of tag, reference position
    per_slot = 3 * 4 + 3 * r + (3 * r if rot else 0) + (6 * r if fric else 0)
    rows = n * (per_row + cap * per_slot)
    fields = n * (state + permuted + 8) + 12 * cells + rows
    saved = n * (permuted + 4 + 24 + cap * (4 + (3 * r if fric else 0)))
    built = n * (3 * 24 + 8 + 4)                           # ParticleArrays: position, velocities, radius, kind
    return MemoryEstimate(n, cap, cells, fields, rows, saved + built)


def available_memory() -> Optional[int]:
    """Bytes of memory available here (``MemAvailable``), or None if unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def resource_errors(scene, counts) -> list[str]:
    """Refusals of a scene that cannot run here: too many steps per pass or
    to settle, or more memory than this machine has (see the module doc)."""
    errors = []
    dt = scene.dt
    steps = scene.L_z / scene.blade.speed / dt if scene.has_blade else 0.0
    if not steps <= MAX_STEPS:
        errors.append(
            f"contact.contact_time = {scene.contact.contact_time:g} s, numerics.tc_over_dt = "
            f"{scene.numerics.tc_over_dt:g}, blade.speed = {scene.blade.speed:g} m/s and L_z = {scene.L_z:g} m "
            f"give {steps:.3g} steps of dt = {dt:.3g} s per pass, more than the {MAX_STEPS:.0e} bladeseg runs "
            f"(the study's longest pass is 848 000 steps); one pass would take about "
            f"{duration(steps * counts.total / estimated_rate(counts.total))} at the throughput measured on 2 "
            f"cores. Use a longer contact.contact_time, a smaller numerics.tc_over_dt, a faster blade.speed "
            f"or a shorter domain.length_over_h")
    prep = scene.preparation
    settle_end, key = ((prep.blade_start_time, "preparation.blade_start_time") if prep.start == "time"
                       else (prep.max_settle_time, "preparation.max_settle_time"))
    if not settle_end / dt <= MAX_STEPS:
        errors.append(f"{key} = {settle_end:g} s is {settle_end / dt:.3g} steps of dt = {dt:.3g} s, more than "
                      f"the {MAX_STEPS:.0e} steps bladeseg settles for (the study settles for 3 s); use a "
                      f"shorter {key}")
    if os.environ.get(ALLOW_LARGE_ENV, "") not in ("", "0"):
        return errors
    need, have = memory_estimate(scene, counts), available_memory()
    if have is not None and need.total > have:
        if 12 * need.cells > need.fields / 2:
            knobs = "domain.headroom (the cell grid fills the box height)"
        else:
            knobs = "domain.width_over_dL, domain.length_over_h or bed.depth_over_dL (fewer particles)"
        steps_text = (f"; one pass would take about "
                      f"{duration(steps * counts.total / estimated_rate(counts.total))} at the throughput "
                      f"measured on 2 cores" if steps <= MAX_STEPS and steps > 0 else "")
        errors.append(f"{knobs.split(' ')[0].rstrip(',')}: the scene needs about {need.describe()}, more than "
                      f"the {have / _GIB:.3g} GiB of memory available here{steps_text}. Reduce {knobs}, or set "
                      f"{ALLOW_LARGE_ENV}=1 to try anyway")
    return errors
