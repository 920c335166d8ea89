"""Particle snapshots, one format per function (each written atomically):

* ``pass_NNNN.npz``: numpy arrays (position, velocity, angular velocity,
  radius, kind, box and the record's scalars), read with ``np.load``;
* ``pass_NNNN.dump``: LAMMPS dump text (OVITO opens it): columns
  ``id type radius x y z vx vy vz``, ``id`` from 1, ``type = kind + 1``
  (1 small, 2 large, 3 wall, 4 blade), box ``pp ff pp``;
* ``pass_NNNN.vtk``: legacy binary VTK poly data (ParaView opens it): points
  with ``radius``, ``kind`` and ``velocity``.
"""
from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import Union

import numpy as np

from bladeseg.io.atomic import atomic_savez, atomic_write

__all__ = ["SnapshotInfo", "FORMATS", "snapshot_path", "write_npz", "write_dump", "write_vtk", "read_dump",
           "snapshot_pass"]

FORMATS = ("npz", "dump", "vtk")
SNAPSHOT_PREFIX = "pass_"


@dataclass(frozen=True)
class SnapshotInfo:
    """The scalars stored with a snapshot."""
    pass_number: int
    time: float
    step: int
    segregation_index: float
    blade_z: float
    wall_top: float


def snapshot_path(directory: Union[str, Path], pass_number: int, fmt: str) -> Path:
    """``directory/pass_NNNN.<fmt>``."""
    return Path(directory) / f"{SNAPSHOT_PREFIX}{pass_number:04d}.{fmt}"


def snapshot_pass(path: Union[str, Path]):
    """The pass number of a snapshot file name, or None if it is not one."""
    name = Path(path).name
    if not name.startswith(SNAPSHOT_PREFIX):
        return None
    try:
        return int(name[len(SNAPSHOT_PREFIX):len(SNAPSHOT_PREFIX) + 4])
    except ValueError:
        return None


def write_npz(path, particles, box, info: SnapshotInfo) -> Path:
    p = particles
    return atomic_savez(path, {
        "position": p.position, "velocity": p.velocity, "angular_velocity": p.angular_velocity,
        "radius": p.radius, "kind": p.kind.astype(np.int32), "box": box.lengths,
        "time": np.float64(info.time), "step": np.int64(info.step), "pass_number": np.int64(info.pass_number),
        "segregation_index": np.float64(info.segregation_index), "blade_z": np.float64(info.blade_z),
        "wall_top": np.float64(info.wall_top)})


def write_dump(path, particles, box, info: SnapshotInfo) -> Path:
    p = particles
    n = len(p)

    def dump(f):
        head = (f"ITEM: TIME\n{info.time!r}\nITEM: TIMESTEP\n{int(info.step)}\nITEM: NUMBER OF ATOMS\n{n}\n"
                f"ITEM: BOX BOUNDS pp ff pp\n0 {box.lx!r}\n0 {box.ly!r}\n0 {box.lz!r}\n"
                f"ITEM: ATOMS id type radius x y z vx vy vz\n")
        f.write(head.encode("ascii"))
        table = np.column_stack([np.arange(1, n + 1), p.kind + 1, p.radius, p.position, p.velocity])
        buf = io.StringIO()
        np.savetxt(buf, table, fmt=["%d", "%d"] + ["%.9g"] * 7)
        f.write(buf.getvalue().encode("ascii"))

    return atomic_write(path, dump)


def write_vtk(path, particles, box, info: SnapshotInfo) -> Path:
    p = particles
    n = len(p)

    def vtk(f):
        f.write((f"# vtk DataFile Version 3.0\nbladeseg pass {info.pass_number} t={info.time:.6g} s\nBINARY\n"
                 f"DATASET POLYDATA\nPOINTS {n} double\n").encode("ascii"))
        f.write(np.ascontiguousarray(p.position, dtype=">f8").tobytes())
        f.write(f"\nVERTICES {n} {2 * n}\n".encode("ascii"))
        cells = np.column_stack([np.ones(n, dtype=np.int64), np.arange(n)]).astype(">i4")
        f.write(cells.tobytes())
        f.write(f"\nPOINT_DATA {n}\nSCALARS radius double 1\nLOOKUP_TABLE default\n".encode("ascii"))
        f.write(np.ascontiguousarray(p.radius, dtype=">f8").tobytes())
        f.write("\nSCALARS kind int 1\nLOOKUP_TABLE default\n".encode("ascii"))
        f.write(np.ascontiguousarray(p.kind, dtype=">i4").tobytes())
        f.write("\nVECTORS velocity double\n".encode("ascii"))
        f.write(np.ascontiguousarray(p.velocity, dtype=">f8").tobytes())
        f.write(b"\n")

    return atomic_write(path, vtk)


WRITERS = {"npz": write_npz, "dump": write_dump, "vtk": write_vtk}


def read_dump(path: Union[str, Path]) -> dict:
    """Parse a single-frame LAMMPS dump written by :func:`write_dump`:
    ``{"time", "timestep", "box" (3, 2), "columns", <column>: array}``."""
    lines = Path(path).read_text(encoding="ascii").splitlines()
    out: dict = {"time": None}
    i = 0
    n = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("ITEM: TIMESTEP"):
            out["timestep"] = int(lines[i + 1]); i += 2
        elif line.strip() == "ITEM: TIME":
            out["time"] = float(lines[i + 1]); i += 2
        elif line.startswith("ITEM: NUMBER OF ATOMS"):
            n = int(lines[i + 1]); i += 2
        elif line.startswith("ITEM: BOX BOUNDS"):
            out["box"] = np.array([[float(v) for v in lines[i + k].split()] for k in (1, 2, 3)])
            out["boundary"] = line.split()[3:]
            i += 4
        elif line.startswith("ITEM: ATOMS"):
            cols = line.split()[2:]
            data = np.loadtxt(lines[i + 1:i + 1 + n], ndmin=2)
            if data.shape != (n, len(cols)):
                raise ValueError(f"{path}: atoms table has shape {data.shape}, expected ({n}, {len(cols)})")
            out["columns"] = cols
            for k, c in enumerate(cols):
                out[c] = data[:, k].astype(np.int64) if c in ("id", "type") else data[:, k]
            i += 1 + n
        else:
            raise ValueError(f"{path}:{i + 1}: unexpected line {line[:40]!r}")
    return out
