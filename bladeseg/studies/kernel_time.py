"""Where a step's time goes (``bladeseg bench engine --profile``): Taichi's
kernel profiler over the blade phase, grouped into the step's pair-force loop,
its integration loop (with the partners' gather), the neighbour rebuild, other
kernels and the host (Python, launches: wall time minus kernel time), beside
a roofline estimate: the bytes a step streams at the least (every field it
touches read or written once per step) against this machine's measured copy
bandwidth.

The profiler waits for each kernel to end, so the profiled wall time is
longer than the timed one; the shares are what it measures, the throughput
comes from the unprofiled runs.
"""
from __future__ import annotations

import time

import numpy as np

REBUILD_KERNELS = ("sort_by_cell", "gather_permuted", "scatter_permuted", "build_rows", "row_starts",
                   "build_reverse", "carry_history", "set_reference", "replicas_to_rebuild")
PHASES = ("pair forces", "integration + gather", "step, serial parts", "rebuild", "other kernels", "host")


def step_loops(names) -> list:
    """The step kernel's parallel tasks among profiler record names, in task order."""
    loops = {n for n in names if n.split("_c")[0] == "step" and n.endswith("range_for")}
    return sorted(loops, key=lambda n: int(n.split("_kernel_")[1].split("_")[0]))


def phase_of(name: str, loops: list) -> str:
    """The phase of a profiler record ``name`` (``<kernel>_c<id>_<n>_kernel_<task>_<type>``);
    ``loops``: :func:`step_loops` of all the records (the first is the pair forces)."""
    kernel = name.split("_c")[0]
    if kernel == "step":
        if name in loops:
            return "pair forces" if loops.index(name) == 0 else "integration + gather"
        return "step, serial parts"
    return "rebuild" if kernel in REBUILD_KERNELS else "other kernels"


def copy_bandwidth(megabytes: int = 256, repeats: int = 5) -> float:
    """Bytes per second of a large array copy (read + write counted), best of ``repeats``."""
    a = np.ones(megabytes * 2 ** 20 // 8)
    b = np.empty_like(a)
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        np.copyto(b, a)
        best = min(best, time.perf_counter() - t0)
    return 2 * a.nbytes / best


def _bytes(f) -> int:
    from taichi.lang.util import to_numpy_type
    return int(np.dtype(to_numpy_type(f.dtype)).itemsize * getattr(f, "n", 1))


def streamed_bytes_per_step(engine) -> float:
    """The least a step moves: each per-particle field it touches once (read,
    or read and written: twice), each row field over the used slots of each
    row in whole 64-byte lines (a row's slots lie in ``capacity`` slot-major
    arrays: a conservative count), the packed pair buffers over their used
    entries."""
    s, nl = engine.state, engine.rows
    reads = [s.position, s.velocity, s.radius, s.mass, s.inv_mass, s.kind, s.anchor, s.prescribed_velocity,
             nl.count, nl.reverse_count, nl.reference]
    writes = [s.force, s.velocity, s.position]
    rows_read, rows_write = [nl.index, nl.reverse_slot], []
    packed = [nl.pair_force]
    if s.rotation:
        reads += [s.angular_velocity, s.inv_inertia]
        writes += [s.torque, s.angular_velocity]
        packed.append(nl.pair_torque)
    if s.friction:
        rows_read.append(nl.history)
        rows_write.append(nl.history)
    per_particle = sum(_bytes(f) for f in reads) + 2 * sum(_bytes(f) for f in writes)
    counts = nl.count.to_numpy().astype(float)
    lines = lambda f: np.ceil(counts * _bytes(f) / 64.0).sum() * 64.0  # noqa: E731
    rows = sum(lines(f) for f in rows_read) + sum(lines(f) for f in rows_write)
    # packed pair buffers: written once by the pair loop, read once by the gather
    rows += 2 * sum(counts.sum() * _bytes(f) for f in packed)
    return per_particle * engine.n + rows


def profile_engine(engine, steps: int) -> dict:
    """Run ``steps`` profiled steps; seconds per phase, wall, and the roofline estimate."""
    import taichi as ti
    # one launch per step: a launch of many steps (bladeseg.engine.team) is
    # one loop to the profiler, with the phases inside it
    engine.steps_per_launch = 1
    ti.profiler.clear_kernel_profiler_info()
    t0 = time.perf_counter()
    engine.step(steps)
    ti.sync()
    wall = time.perf_counter() - t0
    prof = ti.profiler.kernel_profiler.get_default_kernel_profiler()
    prof._update_records()
    seconds = dict.fromkeys(PHASES, 0.0)
    loops = step_loops(rec.name for rec in prof._traced_records)
    for rec in prof._traced_records:
        seconds[phase_of(rec.name, loops)] += rec.kernel_time / 1e3
    seconds["host"] = max(0.0, wall - sum(seconds.values()))
    streamed = streamed_bytes_per_step(engine)
    bandwidth = copy_bandwidth()
    return dict(profiled_wall_s=wall, steps=steps, seconds=seconds,
                share={k: v / wall for k, v in seconds.items()},
                bytes_per_particle_step=streamed / engine.n, copy_bandwidth_GB_s=bandwidth / 1e9,
                roofline_s=streamed * steps / bandwidth,
                mean_row=float(engine.rows.count.to_numpy().mean()))


def profile_table(rec: dict) -> str:
    """A Markdown table of one profile record (``measure(..., profile=True)``)."""
    p = rec["profile"]
    head = (f"where the time goes: bladeseg {rec['arch']}, {rec['precision']}, {rec['threads']} thread(s), "
            f"{p['steps']} profiled steps, {p['profiled_wall_s']:.2f} s")
    lines = [head, "", "| phase | seconds | share |", "|---|---|---|"]
    for k in PHASES:
        lines.append(f"| {k} | {p['seconds'][k]:.3f} | {100 * p['share'][k]:.1f} % |")
    kernel_s = p["profiled_wall_s"] - p["seconds"]["host"]
    lines += ["", f"roofline: a step streams at least {p['bytes_per_particle_step']:.0f} bytes per particle "
                  f"(mean row {p['mean_row']:.2f} slots); at the measured copy bandwidth "
                  f"{p['copy_bandwidth_GB_s']:.1f} GB/s that is {p['roofline_s']:.3f} s for these steps, "
                  f"{100 * p['roofline_s'] / kernel_s:.0f} % of the kernel time"]
    return "\n".join(lines)
