"""Atomic writes: the old file survives a failed write; no temporary file is left."""
import pytest

from bladeseg.io.atomic import atomic_text, atomic_write, temporary_path


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "fit.json"
    atomic_text(path, "old")

    def broken(f):
        f.write(b"half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(path, broken)
    assert path.read_text() == "old"
    assert not temporary_path(path).exists()
    atomic_text(path, "new")
    assert path.read_text() == "new"
