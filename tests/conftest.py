"""One Taichi runtime for the whole test session, on the backend and precision
given on the command line (default cpu, f64, 2 threads)::

    python3 -m pytest -q -n 2 -m "not long"                             # CI's set, f64, two workers
    python3 -m pytest -q -n 2 -m "physics and not long" --precision f32  # the physics checks in f32
    python3 -m pytest -q -n 2 -m long                                   # the cases beyond CI's time budget
    python3 -m pytest -q -m "not slow"                    # skip the long cases

CI (``.ci/run``) runs the first command, then the second. With ``-n`` (pytest-xdist)
every worker is its own process with its own runtime, so the options apply to each. Tests that need
another precision than the session's run it in a subprocess.
``tests/support.py`` holds the helpers the modules share.
"""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests/support.py


def pytest_addoption(parser):
    group = parser.getgroup("bladeseg")
    group.addoption("--precision", default="f64", choices=("f64", "f32"),
                    help="precision of the session's Taichi runtime (default f64)")
    group.addoption("--arch", default="cpu", help="Taichi backend of the session (default cpu)")
    group.addoption("--threads", type=int, default=2, help="CPU threads of the session (default 2)")


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: long cases (whole runs, subprocesses); CI runs them too")
    config.addinivalue_line("markers", "long: beyond CI's time budget (the hard-case matrix's longest cases, many "
                                       "random kills, fuzzed scenes run for real); run them with -m long")
    config.addinivalue_line("markers", "physics: checks against analytic results or conservation laws, "
                                       "run in f64 and in f32")
    from bladeseg import runtime
    runtime.init(arch=config.getoption("--arch"), precision=config.getoption("--precision"),
                 threads=config.getoption("--threads"))


@pytest.fixture(scope="session")
def precision(pytestconfig):
    """The session's precision, ``"f64"`` or ``"f32"``."""
    return pytestconfig.getoption("--precision")


@pytest.fixture(scope="session")
def tolerance(precision):
    """``tolerance(f64=..., f32=...)``: the one that applies to this session."""
    def pick(f64, f32):
        return f64 if precision == "f64" else f32
    return pick


@pytest.fixture(scope="module", autouse=True)
def bed_cache(tmp_path_factory):
    """Each test module settles into its own cache: the user's settled-bed
    cache stays untouched and modules do not see each other's beds."""
    path = tmp_path_factory.mktemp("bed-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("BLADESEG_CACHE", str(path))
        yield path
