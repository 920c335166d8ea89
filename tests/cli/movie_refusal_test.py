"""A movie is replaced only by a whole one: an unreadable frame stops
``bladeseg movie`` with one line naming it and the movie already there stays
byte for byte; a write that fails half way (a full disk) leaves it too."""
import errno
import os

import numpy as np
import pytest
from PIL import Image

from bladeseg import cli
from bladeseg.viz import movie as M


def frames_dir(run_dir, count=6):
    d = run_dir / "frames"
    d.mkdir(parents=True)
    for k in range(count):
        image = np.zeros((32, 48, 3), dtype=np.uint8)
        image[:, : 8 * k] = 200
        Image.fromarray(image).save(d / f"frame_{k:06d}.png")
    return d


def leftovers(run_dir):
    return sorted(p.name for p in run_dir.rglob("*") if ".tmp" in p.name)


def test_an_unreadable_frame_refuses_the_movie_and_keeps_the_old_one(tmp_path, capsys):
    frames = frames_dir(tmp_path)
    assert cli.main(["movie", str(tmp_path), "--from", "frames"]) == 0
    good = (tmp_path / "movie.mp4").read_bytes()
    capsys.readouterr()
    (frames / "frame_000003.png").write_bytes(b"\x89PNG\r\n\x1a\n but the rest is lost")
    assert cli.main(["movie", str(tmp_path), "--from", "frames"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("bladeseg: error: frame "), err
    assert str(frames / "frame_000003.png") in err and "the one there is kept" in err, err
    assert (tmp_path / "movie.mp4").read_bytes() == good  # before: a shorter movie replaced it, exit 0
    assert leftovers(tmp_path) == []


def test_a_movie_write_that_fails_half_way_leaves_the_old_movie(tmp_path, monkeypatch):
    frames_dir(tmp_path)
    (tmp_path / "movie.gif").write_bytes(b"an earlier movie")
    real = M._write_gif

    def full_disk(frames, path, fps, loop):
        real(frames, path, fps, loop)  # the whole file written, then the disk is full at its fsync
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(M, "_write_gif", full_disk)
    with pytest.raises(OSError) as info:
        M.write_movie(frames_dir(tmp_path / "other"), tmp_path / "movie.gif")
    assert info.value.filename == str(tmp_path / "movie.gif")  # the message names the movie, not a temporary
    assert (tmp_path / "movie.gif").read_bytes() == b"an earlier movie"
    assert leftovers(tmp_path) == []
