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

from bladeseg.errors import damaged_file
from bladeseg.io.atomic import atomic_savez, atomic_write
from bladeseg.io.npzfile import read_npz as read_npz_file
from bladeseg.io.npzfile import require_finite, require_shape

__all__ = ["SnapshotInfo", "FORMATS", "snapshot_path", "write_npz", "write_dump", "write_vtk", "read_npz",
           "read_dump", "read_vtk", "snapshot_pass"]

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


SNAPSHOT_REMEDY = ("snapshots are written once per record and never rewritten: restore it from a backup, "
                   "or leave it out (the run's other files do not depend on it)")
NPZ_ARRAYS = ("position", "velocity", "radius", "kind", "box", "pass_number", "time")
"""Arrays every ``pass_NNNN.npz`` holds (and the readers need)."""


def read_npz(path: Union[str, Path]) -> dict:
    """A ``pass_NNNN.npz`` snapshot as a dict of arrays;
    :class:`~bladeseg.errors.DamagedFileError` naming the file when it is not
    one (unreadable, lacking an array, shapes that disagree, non-finite
    positions)."""
    a = read_npz_file(path, SNAPSHOT_REMEDY, required=NPZ_ARRAYS)
    n = require_shape(path, a, "position", (None, 3), SNAPSHOT_REMEDY).shape[0]
    require_shape(path, a, "velocity", (n, 3), SNAPSHOT_REMEDY)
    require_shape(path, a, "radius", (n,), SNAPSHOT_REMEDY)
    require_shape(path, a, "kind", (n,), SNAPSHOT_REMEDY)
    require_shape(path, a, "box", (3,), SNAPSHOT_REMEDY)
    if "angular_velocity" in a:
        require_shape(path, a, "angular_velocity", (n, 3), SNAPSHOT_REMEDY)
    require_finite(path, a, ("position", "radius", "box"), SNAPSHOT_REMEDY)
    return a


def read_dump(path: Union[str, Path]) -> dict:
    """Parse a single-frame LAMMPS dump written by :func:`write_dump`:
    ``{"time", "timestep", "box" (3, 2), "columns", <column>: array}``;
    :class:`~bladeseg.errors.DamagedFileError` naming the file (and the line)
    when it is not one."""
    try:
        lines = Path(path).read_text(encoding="ascii").splitlines()
        out = _parse_dump(path, lines)
    except (IsADirectoryError, PermissionError) as err:
        raise damaged_file(path, f"it cannot be read ({err.strerror or err})", SNAPSHOT_REMEDY) from None
    except (ValueError, IndexError) as err:  # UnicodeDecodeError is a ValueError
        raise damaged_file(path, f"it is not a LAMMPS dump bladeseg writes ({err})", SNAPSHOT_REMEDY) from None
    if "columns" not in out or "box" not in out:
        raise damaged_file(path, f"it has no {'ITEM: ATOMS' if 'columns' not in out else 'ITEM: BOX BOUNDS'} "
                                 f"section (truncated?)", SNAPSHOT_REMEDY)
    return out


def _parse_dump(path, lines) -> dict:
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
                raise ValueError(f"atoms table has shape {data.shape}, expected ({n}, {len(cols)})")
            out["columns"] = cols
            for k, c in enumerate(cols):
                out[c] = data[:, k].astype(np.int64) if c in ("id", "type") else data[:, k]
            i += 1 + n
        else:
            raise ValueError(f"line {i + 1}: unexpected line {line[:40]!r}")
    return out


def read_vtk(path: Union[str, Path]) -> dict:
    """Read back a legacy binary VTK file written by :func:`write_vtk`:
    ``{"position" (n, 3), "radius" (n,), "kind" (n,), "velocity" (n, 3)}``;
    :class:`~bladeseg.errors.DamagedFileError` naming the file when it is not one."""
    try:
        data = Path(path).read_bytes()
    except (IsADirectoryError, PermissionError) as err:
        raise damaged_file(path, f"it cannot be read ({err.strerror or err})", SNAPSHOT_REMEDY) from None
    cursor = _Cursor(data)
    try:
        if not cursor.line().startswith("# vtk DataFile"):
            raise ValueError("no '# vtk DataFile' header")
        cursor.line()  # title
        for want in ("BINARY", "DATASET POLYDATA"):
            if cursor.line() != want:
                raise ValueError(f"expected {want!r}")
        n = cursor.count("POINTS", "double")
        out = {"position": cursor.array(">f8", (n, 3))}
        cursor.expect(f"VERTICES {n} {2 * n}")
        cursor.array(">i4", (n, 2))
        cursor.expect(f"POINT_DATA {n}")
        for name, kind, shape in (("radius", ">f8", (n,)), ("kind", ">i4", (n,))):
            cursor.expect(f"SCALARS {name} {'double' if kind == '>f8' else 'int'} 1")
            cursor.expect("LOOKUP_TABLE default")
            out[name] = cursor.array(kind, shape)
        cursor.expect("VECTORS velocity double")
        out["velocity"] = cursor.array(">f8", (n, 3))
    except (ValueError, UnicodeDecodeError) as err:
        raise damaged_file(path, f"it is not a VTK file bladeseg writes ({err})", SNAPSHOT_REMEDY) from None
    return {k: v.astype(v.dtype.newbyteorder("=")) for k, v in out.items()}


class _Cursor:
    """Lines and binary blocks of a legacy VTK file, in order."""

    def __init__(self, data: bytes):
        self.data, self.at = data, 0

    def line(self) -> str:
        while self.data[self.at:self.at + 1] == b"\n":  # the newline after a binary block
            self.at += 1
        end = self.data.find(b"\n", self.at)
        if end < 0:
            raise ValueError(f"truncated at byte {self.at}")
        text, self.at = self.data[self.at:end].decode("ascii"), end + 1
        return text

    def expect(self, want: str) -> None:
        got = self.line()
        if got != want:
            raise ValueError(f"expected {want!r} at byte {self.at}, found {got[:40]!r}")

    def count(self, word: str, suffix: str) -> int:
        parts = self.line().split()
        if len(parts) != 3 or parts[0] != word or parts[2] != suffix:
            raise ValueError(f"expected '{word} <n> {suffix}'")
        return int(parts[1])

    def array(self, dtype: str, shape: tuple) -> np.ndarray:
        size = int(np.prod(shape)) * np.dtype(dtype).itemsize
        if self.at + size > len(self.data):
            raise ValueError(f"truncated: {len(self.data) - self.at} bytes left for a block of {size}")
        block = np.frombuffer(self.data, dtype=dtype, count=int(np.prod(shape)), offset=self.at).reshape(shape)
        self.at += size
        return block
