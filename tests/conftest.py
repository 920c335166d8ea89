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
import shutil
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


@pytest.fixture(scope="session")
def shared_beds(tmp_path_factory):
    """This worker's settled beds, handed from module to module (see :func:`bed_cache`)."""
    return tmp_path_factory.mktemp("shared-beds")


def _is_cache_entry(path: Path) -> bool:
    """A readable cached bed (an ``.npz`` holding the cache's metadata record)."""
    import numpy as np
    try:
        with np.load(path) as z:
            return "cache_meta" in z.files
    except Exception:
        return False


@pytest.fixture(scope="module", autouse=True)
def bed_cache(tmp_path_factory, shared_beds):
    """Each test module works in its own settled-bed cache: the user's cache
    stays untouched and nothing one module writes or damages there reaches
    another. The folder starts with the beds this worker's earlier modules
    settled (entries are named by the scene's key, so a copy is the bed the
    module would settle itself: settling is deterministic), handed on by
    :func:`hand_on_beds`: the study's tiny bed is settled once per worker,
    not once per module."""
    path = tmp_path_factory.mktemp("bed-cache")
    (path / "beds").mkdir()
    for f in shared_beds.glob("*.npz"):
        shutil.copyfile(f, path / "beds" / f.name)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("BLADESEG_CACHE", str(path))
        yield path


@pytest.fixture(autouse=True)
def hand_on_beds(bed_cache, shared_beds):
    """After each test, the module's new readable beds go to the worker's
    shared folder, for the modules that start later."""
    yield
    if not isinstance(bed_cache, Path):
        return  # a module whose own bed_cache fixture gives each test a fresh cache
    for f in (bed_cache / "beds").glob("*.npz"):
        if not (shared_beds / f.name).exists() and _is_cache_entry(f):
            tmp = shared_beds / (f.name + ".part")
            shutil.copyfile(f, tmp)
            tmp.rename(shared_beds / f.name)
