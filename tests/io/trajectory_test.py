"""Trajectory files read back by readers of their own: a LAMMPS dump parser
written for the tests from the dump format's description
(``tests/lammps_dump.py``), meshio for the legacy VTK frames, json for ParaView's series
file. No engine: frames of known content."""
import json

import numpy as np
import pytest

from bladeseg.errors import DamagedFileError, RunError
from bladeseg.io import trajectory as T
from lammps_dump import parse_lammps_dump


def known_frame(step, n=5, seed=0):
    rng = np.random.default_rng(seed + step)
    return T.TrajectoryFrame(step=step, time=step * 1e-4, box=np.array([0.02, 0.05, 0.08]),
                             position=rng.uniform(0, 0.02, (n, 3)), image=rng.integers(-3, 4, (n, 3)) * [1, 0, 1],
                             velocity=rng.normal(0, 0.1, (n, 3)), angular_velocity=rng.normal(0, 10, (n, 3)),
                             radius=rng.uniform(1e-3, 4e-3, n), kind=np.arange(n) % 4)


def test_the_dump_is_one_lammps_frame_after_another(tmp_path):
    path = tmp_path / T.DUMP_FILE
    frames = [known_frame(s) for s in (100, 200, 300)]
    size = 0
    for f in frames:
        size = T.append_dump(path, f, size)
    assert size == path.stat().st_size
    got = parse_lammps_dump(path.read_text())
    assert [g["timestep"] for g in got] == [100, 200, 300]
    assert [g["time"] for g in got] == [f.time for f in frames]
    for g, f in zip(got, frames):
        assert g["columns"] == ["id", "type", "radius", "x", "y", "z", "ix", "iy", "iz", "vx", "vy", "vz",
                                "omegax", "omegay", "omegaz"]
        assert g["boundary"] == ["pp", "ff", "pp"]
        np.testing.assert_array_equal(g["box"], [[0, 0.02], [0, 0.05], [0, 0.08]])
        np.testing.assert_array_equal(g["id"], np.arange(1, 6))
        np.testing.assert_array_equal(g["type"], f.kind + 1)
        # printed with 9 significant digits: equal to half a unit in the 9th digit
        for cols, value in ((("x", "y", "z"), f.position), (("vx", "vy", "vz"), f.velocity),
                            (("omegax", "omegay", "omegaz"), f.angular_velocity)):
            np.testing.assert_allclose(np.column_stack([g[c] for c in cols]), value, rtol=5e-9, atol=0)
        np.testing.assert_array_equal(np.column_stack([g[c] for c in ("ix", "iy", "iz")]), f.image)


def test_an_append_cuts_off_a_frame_left_half_written(tmp_path):
    path = tmp_path / T.DUMP_FILE
    size = T.append_dump(path, known_frame(1), 0)
    with open(path, "ab") as f:
        f.write(b"ITEM: TIME\n0.5\nITEM: TIMESTEP\n")  # a write cut short
    size = T.append_dump(path, known_frame(2), size)
    got = parse_lammps_dump(path.read_text())
    assert [g["timestep"] for g in got] == [1, 2] and path.stat().st_size == size


def test_a_dump_shorter_than_recorded_is_refused_not_padded(tmp_path):
    path = tmp_path / T.DUMP_FILE
    size = T.append_dump(path, known_frame(1), 0)
    with pytest.raises(RunError, match="fewer than"):
        T.append_dump(path, known_frame(2), size + 10)
    with pytest.raises(ValueError, match="fewer than"):
        T.truncate_dump(path, size + 10)
    assert path.stat().st_size == size
    assert T.truncate_dump(path, 0) == size and path.stat().st_size == 0


def test_vtk_frames_read_back_with_meshio(tmp_path):
    meshio = pytest.importorskip("meshio", reason="meshio reads the legacy VTK frames independently")
    f = known_frame(7, n=6)
    path = T.write_vtk_frame(tmp_path / T.vtk_frame_name(3), f)
    assert path.name == "frame_000003.vtk" and T.vtk_frame_number(path.name) == 3
    mesh = meshio.read(path)
    np.testing.assert_array_equal(mesh.points, f.position)
    data = mesh.point_data
    np.testing.assert_array_equal(data["radius"].ravel(), f.radius)
    np.testing.assert_array_equal(data["kind"].ravel(), f.kind)
    np.testing.assert_array_equal(data["id"].ravel(), np.arange(1, 7))
    np.testing.assert_array_equal(data["velocity"], f.velocity)
    np.testing.assert_array_equal(data["angular_velocity"], f.angular_velocity)
    np.testing.assert_array_equal(data["image"], f.image)
    assert sum(len(c.data) for c in mesh.cells if c.type == "vertex") == 6


def test_the_series_file_is_paraviews_json(tmp_path):
    path = tmp_path / T.SERIES_FILE
    entries = [{"name": "trajectory/frame_000000.vtk", "time": 0.6},
               {"name": "trajectory/frame_000001.vtk", "time": 0.605}]
    T.write_series(path, entries)
    doc = json.loads(path.read_text())
    assert doc == {"file-series-version": "1.0", "files": entries}
    assert T.read_series(path) == entries
    path.write_text('{"files": [{"name": 3}')
    with pytest.raises(DamagedFileError, match="trajectory.vtk.series is damaged"):
        T.read_series(path)
