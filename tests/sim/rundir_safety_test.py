"""Run directories never lose data: a resume that cannot continue exactly
refuses and changes nothing; --overwrite removes only bladeseg's own files;
a resume removes only bladeseg's own temporaries; a run stopped while
settling is started by resume, keeping its scene and log.

One finished tiny run (two passes) is made per module; every test works on a
copy of it."""
import hashlib
import json
import os
import shutil

import numpy as np
import pytest

from bladeseg.errors import RunError
from bladeseg.io.checkpoint import read_checkpoint, write_checkpoint
from bladeseg.sim import run as R

from support import tiny_scene

# xdist_group: every test of the module on one worker, so its module fixture (real runs) is computed once
pytestmark = [pytest.mark.filterwarnings("ignore:.*measured settled depth:UserWarning"),
              pytest.mark.xdist_group("rundir_safety")]


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "run"
    run = R.Run.create(tiny_scene(), out, passes=2, console=False, frames=False)
    run.run()
    run.close()
    return out


def contents(directory):
    """Every file under ``directory`` (the lock file aside) with its SHA-256."""
    return {str(p.relative_to(directory)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(directory.rglob("*")) if p.is_file() and p.name != ".lock"}


@pytest.fixture
def copy(finished, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    return out


def assert_refused_unchanged(out, *patterns):
    before = contents(out)
    with pytest.raises(RunError) as info:
        R.Run.resume(out, console=False, frames=False)
    message = str(info.value)
    assert "\n" not in message and "nothing was changed" in message, message
    assert f"bladeseg run {out / 'scene.toml'} --out {out} --overwrite" in message, message
    for pattern in patterns:
        assert pattern in message, message
    assert contents(out) == before
    return message


def test_resume_without_checkpoint_refuses_and_keeps_the_finished_run(copy):
    # before: exit 0 after deleting metrics, snapshots and log, and a new run from pass 0
    (copy / "checkpoint.npz").unlink()
    assert_refused_unchanged(copy, "checkpoint.npz is missing", f"restore {copy / 'checkpoint.npz'}")


@pytest.mark.parametrize("damage", ["truncated", "garbage", "no run_meta", "no engine rows"])
def test_resume_refuses_a_damaged_checkpoint(copy, damage):
    path = copy / "checkpoint.npz"
    if damage == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    elif damage == "garbage":
        path.write_bytes(b"not a zip file at all")
    else:
        meta, state = read_checkpoint(path)
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        if damage == "no run_meta":
            arrays.pop("run_meta")
            np.savez(path, **arrays)
        else:
            state.pop("rows.index")
            write_checkpoint(path, state, meta)
    assert_refused_unchanged(copy, "checkpoint.npz", f"restore {path}")


def test_resume_refuses_metrics_shorter_than_the_checkpoint(copy):
    lines = (copy / "metrics.csv").read_bytes().splitlines(keepends=True)
    (copy / "metrics.csv").write_bytes(b"".join(lines[:-1]))  # the last record (pass 2) lost
    assert_refused_unchanged(copy, "metrics.csv is shorter", f"restore {copy / 'metrics.csv'}")


def test_resume_refuses_metrics_that_do_not_match_the_checkpoint(copy):
    # the same length as at the checkpoint, but the last record says pass 1: before, fit.json was
    # rewritten from it and the refusal came after the rollback
    lines = (copy / "metrics.csv").read_bytes().splitlines(keepends=True)
    assert lines[-1].startswith(b"2,")
    lines[-1] = b"1," + lines[-1][2:]
    (copy / "metrics.csv").write_bytes(b"".join(lines))
    assert_refused_unchanged(copy, "ending at pass 1", "the checkpoint expects 3 ending at pass 2")


def test_resume_refuses_an_edited_scene_with_the_options(copy):
    text = (copy / "scene.toml").read_text()
    (copy / "scene.toml").write_text(text.replace("friction = 0.4", "friction = 0.5"))
    assert_refused_unchanged(copy, "contact.friction", f"restore {copy / 'scene.toml'}")


def test_overwrite_removes_only_bladeseg_files(copy):
    foreign = {"notes.txt": "mine", "snapshots/pass_notes.txt": "mine", "flow/my_analysis.csv": "a,b\n",
               "frames/frame_custom.png": "not ours", "figures/poster.png": "mine", ".hidden.tmp": "mine"}
    for name, text in foreign.items():
        (copy / name).parent.mkdir(parents=True, exist_ok=True)
        (copy / name).write_text(text)
    (copy / "snapshots" / "pass_0007.npz").write_bytes(b"an old run's snapshot")
    run = R.Run.create(tiny_scene(), copy, passes=0, console=False, frames=False, overwrite=True)
    run.close()
    for name, text in foreign.items():  # before: the snapshots' and flow's foreign files were deleted
        assert (copy / name).read_text() == text, name
    assert not (copy / "snapshots" / "pass_0007.npz").exists()  # a file of the earlier run: replaced
    assert [r["pass"] for r in R.read_metrics(copy)] == [0]
    assert not (copy / "snapshots" / "pass_0002.npz").exists()


def test_a_new_run_refuses_a_directory_with_outputs_of_a_run(finished, tmp_path):
    # no scene.toml or metrics.csv, but snapshots and flow files: before, they were deleted silently
    out = tmp_path / "leftovers"
    shutil.copytree(finished / "snapshots", out / "snapshots")
    shutil.copytree(finished / "flow", out / "flow")
    before = contents(out)
    with pytest.raises(RunError, match="already holds a run .*snapshots/pass_0000"):
        R.Run.create(tiny_scene(), out, passes=0, console=False, frames=False)
    assert contents(out) == before


def test_resume_starts_a_run_stopped_while_settling_and_keeps_its_log(tmp_path):
    # the choice: scene.toml and run.log only (no record, no checkpoint): nothing to lose, so it starts
    out = tmp_path / "unsettled"
    out.mkdir()
    tiny_scene("run.passes=0").to_toml(out / "scene.toml")
    (out / "run.log").write_text("2026-12-17 00:00:00 interrupted while settling: nothing recorded yet\n")
    (out / "my_notes.txt").write_text("mine")
    run = R.Run.resume(out, console=False, frames=False)
    assert run.passes_done == 0 and len(run.metrics) == 1
    run.close()
    log = (out / "run.log").read_text()
    assert log.startswith("2026-12-17 00:00:00 interrupted while settling") and "started from the settled bed" in log
    assert (out / "my_notes.txt").read_text() == "mine"
    meta, _ = read_checkpoint(out / "checkpoint.npz")
    assert meta["passes_done"] == 0


def test_a_resume_removes_only_its_own_temporaries_and_holds_the_directory_until_closed(copy):
    ours = [copy / ".checkpoint.npz.4242.tmp", copy / ".metrics.csv.tmp", copy / "snapshots" / ".pass_0002.npz.7.tmp"]
    foreign = [copy / ".notes.tmp", copy / ".backup.tmp", copy / "snapshots" / ".mine.tmp",
               copy / "snapshots" / "pass_notes.txt", copy / "snapshots" / "pass_0003_mine.npz"]
    for f in ours + foreign:
        f.write_text("x")
    run = R.Run.resume(copy, console=False, frames=False)
    assert [f.name for f in ours if f.exists()] == []
    # before: .notes.tmp, .backup.tmp, .mine.tmp and pass_0003_mine.npz (as a snapshot after pass 2) deleted
    assert [f.name for f in foreign if not f.exists()] == []
    # a second resume while this one is open: refused before it reads anything (before: both ran)
    with pytest.raises(RunError, match=rf"{copy} is being written by pid {os.getpid()} "):
        R.Run.resume(copy, console=False, frames=False)
    assert json.loads((copy / ".lock").read_text())["pid"] == os.getpid()
    run.close()
    from bladeseg.io.lock import lock_run_dir
    lock_run_dir(copy).release()  # free again
