"""The one subprocess-worker helper of bench and the accuracy study."""
import pytest

from bladeseg.studies import worker


def test_a_failing_worker_names_its_command():
    # the bench worker refuses a step count that is no number while parsing, before any runtime starts
    with pytest.raises(RuntimeError, match=r"python -m bladeseg.studies.bench worker --steps many.*exit 2"):
        worker.run_worker("bladeseg.studies.bench", ["--steps", "many", "--settle-only"])


def test_serve_runs_only_as_a_worker(capsys):
    assert worker.serve(["--quick"], lambda argv: {}, "bladeseg study accuracy") == 2
    assert "bladeseg study accuracy" in capsys.readouterr().err
    assert worker.serve(["worker", "a", "b"], lambda argv: {"args": list(argv), "x": 1.5}, "-") == 0
    assert capsys.readouterr().out == '{"args": ["a", "b"], "x": 1.5}\n'
