"""The run directory's writer lock: a second writer is refused with one line
naming the holder; a dead holder blocks nobody; the commands that write a run
directory take it."""
import json
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from bladeseg import cli
from bladeseg.errors import RunError
from bladeseg.io.lock import LOCK_FILE, RunLock, holding, holding_for, lock_run_dir

from support import fake_run_dir

HOLDER = textwrap.dedent("""
    import sys, time
    from bladeseg.io.lock import lock_run_dir, set_command
    set_command("bladeseg resume")
    lock = lock_run_dir(sys.argv[1])
    print("held", flush=True)
    time.sleep(60)
""")


def start_holder(run_dir):
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(run_dir)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_second_writer_is_refused_with_the_holder_and_admitted_after_release(tmp_path):
    first = lock_run_dir(tmp_path / "run", create=True)
    holder = json.loads((tmp_path / "run" / LOCK_FILE).read_text())
    assert holder["pid"] == os.getpid() and {"host", "command", "started"} <= set(holder)
    with pytest.raises(RunError) as info:
        RunLock(tmp_path / "run").acquire()  # flock belongs to the open file: refused in-process too
    message = str(info.value)
    assert message.startswith(f"{tmp_path / 'run'} is being written by pid {os.getpid()} (")
    assert message.endswith("wait for it or stop it") and "\n" not in message
    first.release()
    again = lock_run_dir(tmp_path / "run")
    assert again.held
    again.release()


def test_another_process_holding_the_lock_is_named_and_its_death_frees_it(tmp_path):
    proc = start_holder(tmp_path)
    try:
        with pytest.raises(RunError, match=rf"being written by pid {proc.pid} \(bladeseg resume, started "):
            lock_run_dir(tmp_path)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    # the lock file of the killed holder is still there, with its description: it blocks nobody
    assert json.loads((tmp_path / LOCK_FILE).read_text())["pid"] == proc.pid
    with holding(tmp_path) as locks:
        assert locks[0].held and json.loads((tmp_path / LOCK_FILE).read_text())["pid"] == os.getpid()


def test_holding_takes_every_lock_or_none(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    proc = start_holder(b)
    try:
        with pytest.raises(RunError, match="being written"):
            with holding(a, b):
                pass
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    lock_run_dir(a).release()  # a was released when b was refused
    with holding(tmp_path / "missing") as locks:
        assert not locks[0].held and not (tmp_path / "missing").exists()  # nothing made, nothing to lock
    with holding_for(a, tmp_path / "elsewhere.mp4") as locks:
        assert locks == []  # output outside the run directory: nothing to lock
        with holding_for(a, a / "movie.mp4") as inner:
            assert inner[0].held


COMMANDS = (["fit", "{d}"], ["figures", "{d}"], ["regions", "{d}", "--json"], ["movie", "{d}", "--from", "frames"],
            ["render", "{d}"])


def test_writing_commands_refuse_a_run_directory_another_process_writes(tmp_path, capsys):
    fake_run_dir(tmp_path, passes=3, flow=False)
    (tmp_path / "frames").mkdir()
    before = {p.name: p.stat().st_mtime_ns for p in tmp_path.iterdir() if p.is_file()}
    proc = start_holder(tmp_path)
    try:
        for argv in COMMANDS:
            assert cli.main([a.format(d=tmp_path) for a in argv]) == 2, argv  # before: 0, the files rewritten
            err = capsys.readouterr().err
            assert err.startswith(f"bladeseg: error: {tmp_path} is being written by pid {proc.pid} "
                                  f"(bladeseg resume, started "), err
            assert len(err.strip().splitlines()) == 1
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    after = {p.name: p.stat().st_mtime_ns for p in tmp_path.iterdir() if p.is_file()}
    assert {k: v for k, v in after.items() if k != LOCK_FILE} == {k: v for k, v in before.items() if k != LOCK_FILE}
    assert not (tmp_path / "figures").exists() and not (tmp_path / "regions.json").exists()


def test_a_process_is_not_locked_out_of_a_directory_it_holds(tmp_path, capsys):
    # a notebook that keeps its run open draws its figures; a second Run of it is still refused
    fake_run_dir(tmp_path, passes=3, flow=False)
    lock = lock_run_dir(tmp_path)
    try:
        assert cli.main(["fit", str(tmp_path)]) == 0
        assert (tmp_path / "ycm.png").is_file()
        with pytest.raises(RunError, match="being written"):
            lock_run_dir(tmp_path)
        assert lock.held
    finally:
        lock.release()


def test_a_file_system_without_flock_is_refused_unless_allowed(tmp_path, monkeypatch):
    """Where flock fails (ENOLCK: some network mounts) the lock refuses, since a warning in a
    sweep worker's log protects nothing; BLADESEG_ALLOW_UNLOCKED=1 runs unlocked with a warning."""
    import errno
    import fcntl as real_fcntl
    from bladeseg.io import lock as lock_module

    def no_flock(fd, op):
        if op & real_fcntl.LOCK_EX:
            raise OSError(errno.ENOLCK, "No locks available")
        return real_fcntl.flock(fd, op)

    monkeypatch.setattr(lock_module.fcntl, "flock", no_flock)
    monkeypatch.delenv(lock_module.ALLOW_UNLOCKED_ENV, raising=False)
    with pytest.raises(RunError, match="does not support flock.*BLADESEG_ALLOW_UNLOCKED=1"):
        RunLock(tmp_path / "run", create=True).acquire()
    monkeypatch.setenv(lock_module.ALLOW_UNLOCKED_ENV, "1")
    with pytest.warns(RuntimeWarning, match="cannot lock"):
        RunLock(tmp_path / "run2", create=True).acquire()
