"""Command-line conventions: every positional has help, every help lists the
exit codes and its examples parse, a command group alone prints its help,
``bladeseg scene`` writes a file ``bladeseg run`` reads back to the same
scene, and a run estimated over an hour starts only when asked for."""
import argparse
import shlex
import signal
import sys
import tomllib
from pathlib import Path

import pytest

from bladeseg import cli
from bladeseg import config as S
from bladeseg.cli import common as C
from bladeseg.cli import estimate as E
from bladeseg.config.resources import duration, estimated_rate
from bladeseg.errors import RunInterrupted, SimulationError, UsageError
from bladeseg.sim import run as R

pytestmark = pytest.mark.filterwarnings("ignore:.*measured settled depth:UserWarning")


@pytest.fixture(autouse=True)
def bed_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("BLADESEG_CACHE", str(tmp_path / "bed-cache"))


def parsers(parser=None, prog="bladeseg"):
    """(prog, parser) of the whole tree, the top level first."""
    parser = parser or cli.build_parser()
    yield prog, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from parsers(sub, f"{prog} {name}")


def test_the_tree_holds_every_command_module():
    progs = {prog for prog, _ in parsers()}
    assert {"bladeseg scene", "bladeseg run", "bladeseg resume", "bladeseg study accuracy",
            "bladeseg study stability", "bladeseg bench engine"} <= progs
    assert {f"bladeseg {name}" for name in cli.COMMAND_MODULES} <= progs


def test_every_positional_argument_has_help():
    missing = [f"{prog}: {action.dest}" for prog, p in parsers() for action in p._actions
               if not action.option_strings and not (action.help or "").strip()]
    assert not missing, missing


def test_every_help_lists_every_exit_code():
    for prog, p in parsers():
        text = p.format_help()
        block = text[text.index("exit status:"):]
        lines = block.splitlines()[1:]
        for code, meaning in C.EXIT_CODES:
            line = next((x for x in lines if x.split()[:1] == [str(code)]), None)
            assert line is not None, f"{prog} --help does not list exit status {code}"
            if code not in p.exit_notes:  # the table's own words, wrapped
                assert " ".join(block.split()).count(" ".join(meaning.split())) == 1, (prog, code)


def test_the_exit_code_table_is_what_main_returns(monkeypatch, capsys):
    # 128 + the signal's number for a run stopped after its checkpoint; the table names each
    assert (C.EXIT_HANGUP, C.EXIT_INTERRUPTED, C.EXIT_TERMINATED, C.EXIT_BROKEN_PIPE) == (
        128 + signal.SIGHUP, 128 + signal.SIGINT, 128 + signal.SIGTERM, 128 + signal.SIGPIPE)
    table = {code for code, _ in C.EXIT_CODES}
    for raised, expect in ((RunInterrupted("stopped", signum=signal.SIGHUP), C.EXIT_HANGUP),
                           (RunInterrupted("stopped", signum=signal.SIGTERM), C.EXIT_TERMINATED),
                           (KeyboardInterrupt(), C.EXIT_INTERRUPTED),
                           (SimulationError("a particle left the box"), C.EXIT_FAILED),
                           (UsageError("no"), C.EXIT_USAGE)):
        def dispatch(argv, raised=raised):
            raise raised
        monkeypatch.setattr(cli, "dispatch", dispatch)
        assert cli.main(["run"]) == expect and expect in table
    capsys.readouterr()


def example_commands():
    return [(prog, command) for prog, p in parsers() for command, _ in p.examples]


def test_the_help_shows_the_common_tasks_and_every_example_parses(tmp_path):
    top = cli.build_parser().format_help()
    for task in ("bladeseg run --preset demo", "bladeseg resume ", "bladeseg scene --preset demo > ",
                 "bladeseg sweep --study shallow", "bladeseg collect ", "bladeseg movie "):
        assert task in top, task
    examples = example_commands()
    assert {prog for prog, _ in examples} >= {"bladeseg", "bladeseg run", "bladeseg resume", "bladeseg scene",
                                             "bladeseg collect", "bladeseg movie", "bladeseg render"}
    for prog, command in examples:
        words = shlex.split(command.split(" > ")[0])
        assert words[0] == "bladeseg", command
        args = cli.build_parser().parse_args(words[1:])  # UsageError if an example has rotted
        assert getattr(args, "handler", None) is not None, command


@pytest.mark.parametrize("group, subcommands", [("study", ("accuracy", "stability")), ("bench", ("engine",)),
                                                (None, ("run", "scene", "sweep"))])
def test_a_group_without_its_subcommand_prints_its_help(group, subcommands, capsys):
    assert cli.main([group] if group else []) == C.EXIT_USAGE
    out, err = capsys.readouterr()
    assert out.startswith(f"usage: bladeseg{' ' + group if group else ''} "), out
    assert all(name in out for name in subcommands) and "exit status:" in out
    assert err == ""


# ---------------------------------------------------------------- bladeseg scene


def printed_scene(capsys, *argv) -> str:
    assert cli.main(["scene", *argv]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    return out


@pytest.mark.parametrize("name", ["demo", "h16.3-r10"])
def test_the_scene_file_parses_comments_every_key_and_reads_back_to_the_preset(name, capsys):
    text = printed_scene(capsys, "--preset", name)
    tomllib.loads(text)
    key_lines = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith(("#", "["))]
    assert len(key_lines) == len(S.VALID_KEYS) - text.count("= <unset>")
    assert all(" # " in line for line in key_lines), [x for x in key_lines if " # " not in x]
    assert S.Scene.from_toml_string(text) == S.preset(name)
    assert "bladeseg run " in text.splitlines()[1]  # the header says how to run it
    estimate = E.run_estimate(S.preset(name))
    header = " ".join(line[2:] for line in text[:text.index("# bladeseg scene, resolved")].splitlines())
    assert f"estimated {duration(estimate.total)}" in " ".join(header.split())


def test_set_and_a_scene_file_are_what_run_would_resolve(tmp_path, capsys):
    text = printed_scene(capsys, "--preset", "tiny", "--set", "blade.speed=0.3", "--set", "seed=7")
    expected = S.preset("tiny").with_overrides(["blade.speed=0.3", "seed=7"])
    assert S.Scene.from_toml_string(text) == expected
    path = tmp_path / "mine.toml"
    path.write_text(text)
    again = printed_scene(capsys, str(path))
    assert S.Scene.from_toml_string(again) == expected
    keys = "# bladeseg scene, resolved"
    assert again[again.index(keys):] == text[text.index(keys):]  # the same keys; only the header's source differs


def test_the_printed_tiny_scene_runs_unchanged_and_resume_states_its_estimate(tmp_path, capsys):
    path = tmp_path / "tiny.toml"
    path.write_text(printed_scene(capsys, "--preset", "tiny"))
    out = tmp_path / "run"
    assert cli.main(["run", str(path), "--passes", "1", "--out", str(out), "--no-progress", "--no-movie"]) == 0
    stdout = capsys.readouterr().out
    assert stdout.splitlines()[0].startswith("bladeseg run tiny: estimated ")
    assert "(1 pass x " in stdout.splitlines()[0]
    assert S.Scene.from_toml(out / "scene.toml") == S.preset("tiny").with_overrides(["run.passes=1"])
    assert [r["pass"] for r in R.read_metrics(out)] == [0, 1]
    assert cli.main(["resume", str(out), "--passes", "3", "--no-progress", "--no-movie"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("bladeseg resume tiny:"))
    assert "(2 passes x " in line and "settled already" in line  # the passes left, no settling
    assert "bladeseg resume tiny: estimated" in (out / "run.log").read_text()


# ---------------------------------------------------------------- the estimate and the refusal


def test_the_estimate_is_passes_times_the_measured_rate_plus_settling():
    scene = S.preset("h5.7-r2.5")
    n = S.estimate_counts(scene).total
    rate = estimated_rate(n)
    settle = scene.preparation.blade_start_time / scene.dt * n / rate      # start = "time": the whole 3 s
    est = E.run_estimate(scene)
    assert est.per_pass == pytest.approx(n * scene.steps_per_pass / rate, rel=1e-12)
    assert est.settle == pytest.approx(settle, rel=1e-12)
    assert est.total == pytest.approx(scene.run.passes * est.per_pass + settle, rel=1e-12)
    assert E.run_estimate(scene, settled="cached").total == pytest.approx(scene.run.passes * est.per_pass)


def test_the_decision_over_an_hour_without_passes_or_yes():
    hour = E.CONFIRM_ABOVE_SECONDS
    assert hour == 3600.0
    just_under = E.RunEstimate(1, hour - 1.0, 0.0, False)
    just_over = E.RunEstimate(1, hour - 1.0, 2.0, False)        # settling counts
    assert E.confirmation_refusal(just_under, passes_given=False, confirmed=False) is None
    why = E.confirmation_refusal(just_over, passes_given=False, confirmed=False)
    assert why and "--passes N" in why and "--yes" in why and duration(just_over.total) in why
    assert E.confirmation_refusal(just_over, passes_given=True, confirmed=False) is None
    assert E.confirmation_refusal(just_over, passes_given=False, confirmed=True) is None
    study = S.preset("h11-r5")                                   # 10 passes of about 1.9 h
    assert E.confirmation_refusal(E.run_estimate(study), False, False)
    assert E.confirmation_refusal(E.run_estimate(study), passes_given=True, confirmed=False) is None


def test_a_run_over_an_hour_is_refused_in_one_line_creating_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["run", "--preset", "h11-r5", "--out", str(out)]) == C.EXIT_USAGE
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bladeseg: error: h11-r5: estimated "), captured.err
    total = E.run_estimate(S.preset("h11-r5")).total
    assert duration(total) in lines[0] and "--passes N" in lines[0] and "--yes" in lines[0]
    assert captured.out == ""
    assert not out.exists() and not (tmp_path / "bed-cache").exists()


def test_a_sweep_task_states_its_passes_so_it_is_never_asked(tmp_path):
    from bladeseg.studies.sweep_layout import run_cmd
    from bladeseg.sweep.task import command
    spec = {"sweep_dir": str(tmp_path), "id": "h11-r5_s0", "dir": "runs/h11-r5_s0", "scene": "scenes/h11-r5.toml",
            "passes": 10, "threads": 1, "arch": None, "precision": None}
    layout = run_cmd(Path("scene.toml"), tmp_path / "out", 1)
    for cmd in (command(spec, tmp_path / "runs" / "h11-r5_s0"), layout):
        assert cmd[:3] == [sys.executable, "-m", "bladeseg"] and cmd[3] == "run"
        args = cli.build_parser().parse_args(cmd[3:])
        assert args.passes is not None or args.yes, cmd
        assert E.confirmation_refusal(E.run_estimate(S.preset("h11-r5")), args.passes is not None, args.yes) is None
