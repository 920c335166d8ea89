"""Trajectory files: frames of every particle at regular simulated times, for
OVITO and ParaView (written by :class:`bladeseg.sim.trajectory_writer.TrajectoryWriter`).

* ``trajectory.dump``: one multi-frame LAMMPS dump, appended frame after
  frame (each append fsynced; a resume cuts it back to a byte offset). Per
  frame ``ITEM: TIME`` (simulated seconds, as LAMMPS writes it with
  ``dump_modify time yes``), ``ITEM: TIMESTEP`` (the engine's step count),
  ``ITEM: NUMBER OF ATOMS``, ``ITEM: BOX BOUNDS pp ff pp`` and
  ``ITEM: ATOMS`` with the columns of :data:`DUMP_COLUMNS`: ``id`` from 1,
  ``type = kind + 1`` (1 small, 2 large, 3 wall, 4 blade), wrapped positions
  and the image flags ``ix iy iz`` (``x + ix L_x`` is continuous; ``iy`` is
  always 0, y is bounded), velocities and angular velocities.
* ``trajectory/frame_NNNNNN.vtk``: the same frame as legacy binary VTK, an
  unstructured grid of one vertex per particle with the point data of
  :func:`bladeseg.io.snapshot.write_vtk` (``radius``, ``kind``,
  ``velocity``) and ``id``, ``angular_velocity``, ``image``; each written
  atomically;
* ``trajectory.vtk.series``: ParaView's JSON file series
  (``{"file-series-version": "1.0", "files": [{"name", "time"}]}``, the
  simulated time of each frame), replaced atomically after every frame.
  ParaView's ``.pvd`` collections only take its XML formats, not legacy
  ``.vtk``; the ``.series`` file does.

Particles are in their original order in every frame (``id`` = index + 1).
"""
from __future__ import annotations

import io
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Union

import numpy as np

from bladeseg.errors import RunError, damaged_file
from bladeseg.io.atomic import atomic_text, atomic_write

__all__ = ["TrajectoryFrame", "DUMP_FILE", "SERIES_FILE", "FRAMES_DIR", "DUMP_COLUMNS", "TRAJECTORY_FILES",
           "vtk_frame_name", "is_vtk_frame", "vtk_frame_number", "append_dump", "truncate_dump",
           "write_vtk_frame", "write_series", "read_series"]

DUMP_FILE = "trajectory.dump"
SERIES_FILE = "trajectory.vtk.series"
FRAMES_DIR = "trajectory"
TRAJECTORY_FILES = (DUMP_FILE, SERIES_FILE)
"""The trajectory's files at the top of a run directory."""
DUMP_COLUMNS = ("id", "type", "radius", "x", "y", "z", "ix", "iy", "iz", "vx", "vy", "vz",
                "omegax", "omegay", "omegaz")
_VTK_FRAME = re.compile(r"^frame_(\d{6,})\.vtk$")
REMEDY = ("the trajectory is appended frame by frame and cut back to the checkpoint on a resume: restore "
          "the file from a copy, or start over with --overwrite")


@dataclass(frozen=True)
class TrajectoryFrame:
    """One frame, arrays in original particle order: ``position`` (n, 3),
    wrapped; ``image`` (n, 3) int; ``velocity``, ``angular_velocity`` (n, 3);
    ``radius`` (n,); ``kind`` (n,); ``box`` (3,) lengths; ``step``; ``time`` [s]."""
    step: int
    time: float
    box: np.ndarray
    position: np.ndarray
    image: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray
    radius: np.ndarray
    kind: np.ndarray

    def __len__(self):
        return len(self.position)


def vtk_frame_name(number: int) -> str:
    """``frame_NNNNNN.vtk`` (numbered from 0)."""
    return f"frame_{int(number):06d}.vtk"


def is_vtk_frame(name: str) -> bool:
    return bool(_VTK_FRAME.match(name))


def vtk_frame_number(name: str):
    """The number of a frame file name, or None if it is not one."""
    m = _VTK_FRAME.match(name)
    return int(m.group(1)) if m else None


def dump_frame(frame: TrajectoryFrame) -> bytes:
    """One frame of the LAMMPS dump as ASCII bytes (9 significant digits, as the snapshots)."""
    n = len(frame)
    lx, ly, lz = (float(v) for v in frame.box)
    head = (f"ITEM: TIME\n{float(frame.time)!r}\nITEM: TIMESTEP\n{int(frame.step)}\nITEM: NUMBER OF ATOMS\n{n}\n"
            f"ITEM: BOX BOUNDS pp ff pp\n0 {lx!r}\n0 {ly!r}\n0 {lz!r}\nITEM: ATOMS {' '.join(DUMP_COLUMNS)}\n")
    table = np.column_stack([np.arange(1, n + 1), frame.kind + 1, frame.radius, frame.position, frame.image,
                             frame.velocity, frame.angular_velocity])
    buf = io.StringIO()
    np.savetxt(buf, table, fmt=["%d", "%d", "%.9g", "%.9g", "%.9g", "%.9g", "%d", "%d", "%d"] + ["%.9g"] * 6)
    return head.encode("ascii") + buf.getvalue().encode("ascii")


def append_dump(path: Union[str, Path], frame: TrajectoryFrame, expected_size: int) -> int:
    """Append ``frame`` to the dump at ``path`` (fsynced), first cutting off
    whatever lies beyond ``expected_size`` (a frame a failed write left half
    written); returns the file's new size in bytes."""
    path = Path(path)
    data = dump_frame(frame)
    with open(path, "ab") as f:
        size = f.seek(0, os.SEEK_END)
        if size < expected_size:
            raise RunError(f"{path} holds {size} bytes, fewer than the {expected_size} bladeseg wrote to it: "
                           f"frames are missing; {REMEDY}")
        if size > expected_size:
            f.truncate(expected_size)
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
        return f.tell()


def truncate_dump(path: Union[str, Path], size: int) -> int:
    """Cut the dump back to ``size`` bytes (fsynced); returns the bytes removed.
    A dump shorter than ``size`` lost frames the checkpoint counts: ValueError."""
    path = Path(path)
    actual = path.stat().st_size if path.exists() else 0
    if actual < size:
        raise ValueError(f"{path} holds {actual} bytes, fewer than the {size} it held at the checkpoint")
    if actual > size:
        with open(path, "r+b") as f:
            f.truncate(size)
            f.flush()
            os.fsync(f.fileno())
    return actual - size


VTK_VERTEX = 1
"""The legacy VTK cell type of a single point."""


def write_vtk_frame(path: Union[str, Path], frame: TrajectoryFrame) -> Path:
    """The frame as a legacy binary VTK unstructured grid of vertex cells, one
    per particle (big-endian): ``radius``, ``kind``, ``id`` scalars;
    ``velocity``, ``angular_velocity``, ``image`` vectors. Written atomically.
    An unstructured grid rather than the snapshots' poly data: ParaView reads
    both, and so do readers that take no poly data (meshio)."""
    n = len(frame)

    def block(a, dtype):
        return np.ascontiguousarray(a, dtype=dtype).tobytes()

    def vtk(f):
        f.write((f"# vtk DataFile Version 3.0\nbladeseg trajectory step {int(frame.step)} "
                 f"t={float(frame.time):.9g} s\nBINARY\nDATASET UNSTRUCTURED_GRID\nPOINTS {n} double\n")
                .encode("ascii"))
        f.write(block(frame.position, ">f8"))
        f.write(f"\nCELLS {n} {2 * n}\n".encode("ascii"))
        f.write(block(np.column_stack([np.ones(n, dtype=np.int64), np.arange(n)]), ">i4"))
        f.write(f"\nCELL_TYPES {n}\n".encode("ascii"))
        f.write(block(np.full(n, VTK_VERTEX), ">i4"))
        f.write(f"\nPOINT_DATA {n}\nSCALARS radius double 1\nLOOKUP_TABLE default\n".encode("ascii"))
        f.write(block(frame.radius, ">f8"))
        f.write(b"\nSCALARS kind int 1\nLOOKUP_TABLE default\n")
        f.write(block(frame.kind, ">i4"))
        f.write(b"\nSCALARS id int 1\nLOOKUP_TABLE default\n")
        f.write(block(np.arange(1, n + 1), ">i4"))
        f.write(b"\nVECTORS velocity double\n")
        f.write(block(frame.velocity, ">f8"))
        f.write(b"\nVECTORS angular_velocity double\n")
        f.write(block(frame.angular_velocity, ">f8"))
        f.write(b"\nVECTORS image int\n")
        f.write(block(frame.image, ">i4"))
        f.write(b"\n")

    return atomic_write(path, vtk)


def write_series(path: Union[str, Path], entries: list) -> Path:
    """ParaView's series file listing ``entries`` (``{"name": relative path,
    "time": seconds}``, in order), replaced atomically."""
    doc = {"file-series-version": "1.0",
           "files": [{"name": str(e["name"]), "time": float(e["time"])} for e in entries]}
    return atomic_text(path, json.dumps(doc, indent=1) + "\n")


def read_series(path: Union[str, Path]) -> list:
    """The entries of a series file written by :func:`write_series`;
    :class:`~bladeseg.errors.DamagedFileError` naming the file when it is not one."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
        files = doc["files"]
        return [{"name": str(e["name"]), "time": float(e["time"])} for e in files]
    except FileNotFoundError:
        raise damaged_file(path, "it is missing", REMEDY) from None
    except OSError as err:
        raise damaged_file(path, f"it cannot be read ({err.strerror or err})", REMEDY) from None
    except (ValueError, KeyError, TypeError) as err:
        raise damaged_file(path, f"it is not a series file bladeseg writes ({err})", REMEDY) from None
