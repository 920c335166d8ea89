"""A disk that fills up during a run: one line, exit 2, the last checkpoint
intact, no temporary file left, and the run resumes from that checkpoint.

The full disk is a write that puts part of its bytes down and then raises
OSError(ENOSPC), at a chosen moment: while the checkpoint after pass 1 is
written (the one after N = 0 must survive), and in the middle of the
metrics.csv line of pass 2 (the command line's exit status and message)."""
import errno
import os

import pytest

from bladeseg import cli
from bladeseg.errors import RunError
from bladeseg.io import checkpoint as C
from bladeseg.io.atomic import atomic_write
from bladeseg.io.metrics import MetricsFile
from bladeseg.sim import run as R

from support import tiny_scene

pytestmark = pytest.mark.filterwarnings("ignore:.*measured settled depth:UserWarning")



def disk_full():
    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def temporaries(directory):
    return sorted(str(p.relative_to(directory)) for p in directory.rglob("*") if ".tmp" in p.name)


def test_disk_full_while_checkpointing_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    out = tmp_path / "run"
    run = R.Run.create(tiny_scene(), out, passes=2, console=False, frames=False)  # checkpoint every pass
    before = (out / "checkpoint.npz").read_bytes()  # after N = 0

    def half_then_full(path, arrays):
        def write(f):
            f.write(before[: len(before) // 2])
            raise disk_full()
        return atomic_write(path, write)

    monkeypatch.setattr(C, "atomic_savez", half_then_full)
    with pytest.raises(RunError) as info:
        run.run()
    message = str(info.value)
    assert "\n" not in message and "disk is full" in message and str(out / "checkpoint.npz") in message
    assert "the last checkpoint (pass 0) is kept" in message and f"bladeseg resume {out}" in message
    run.close()
    assert (out / "checkpoint.npz").read_bytes() == before
    assert temporaries(out) == []
    monkeypatch.undo()
    resumed = R.Run.resume(out, console=False, frames=False)
    assert resumed.passes_done == 0 and [r["pass"] for r in R.read_metrics(out)] == [0]
    resumed.close()


def test_disk_full_in_a_metrics_line_ends_the_command_in_one_line(tmp_path, monkeypatch, capsys):
    out = tmp_path / "cli"
    append = MetricsFile.append

    def full_at_pass_2(self, row):
        if row["pass"] < 2:
            return append(self, row)
        with open(self.path, "a", encoding="utf-8") as f:
            f.write("2,123")  # part of the line reached the disk
        raise disk_full()

    monkeypatch.setattr(MetricsFile, "append", full_at_pass_2)
    argv = ["run", "--preset", "tiny", "--passes", "2", "--out", str(out), "--threads", "2", "--no-progress",
            "--no-frames", "--no-movie"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err  # before: a traceback ending in OSError
    assert err.startswith("bladeseg: error: could not write the output of the 'metrics' writer") and \
        "disk is full" in err and "the last checkpoint (pass 1) is kept" in err, err
    assert temporaries(out) == []
    monkeypatch.undo()
    resumed = R.Run.resume(out, console=False, frames=False)  # the cut line is rolled back
    assert resumed.passes_done == 1 and [r["pass"] for r in R.read_metrics(out)] == [0, 1]
    resumed.close()
