"""The settled-bed cache is an optimisation, never a failure: a damaged,
foreign or unreadable entry, or a cache folder that cannot be written, gives
one warning naming the file, and the run goes on (settling again, replacing
the entry, or not caching)."""
import errno
import json
import os
import warnings

import numpy as np
import pytest

from bladeseg.errors import DamagedFileError
from bladeseg.sim import settle as prepare
from tests.support import tiny_scene

# a short settle (100 steps): the cache's behaviour, not the bed, is under test
SCENE_OVERRIDES = ("preparation.blade_start_time=0.02",)


def scene(*more):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the short settle's own "not settled" note
        return tiny_scene(*SCENE_OVERRIDES, *more)


@pytest.fixture(scope="module")
def good_entry(tmp_path_factory):
    """A cache entry written by a first run, and its arrays."""
    root = tmp_path_factory.mktemp("cache")
    old = os.environ.get("BLADESEG_CACHE")
    os.environ["BLADESEG_CACHE"] = str(root)
    try:
        sc = scene()
        engine, report = prepare.settled_engine(sc, log=None)
        path = entry_path(sc)
        assert path.exists() and not report.cached
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
        return path.read_bytes(), arrays, engine.state_dict()
    finally:
        if old is None:
            os.environ.pop("BLADESEG_CACHE")
        else:
            os.environ["BLADESEG_CACHE"] = old


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("BLADESEG_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def entry_path(sc):
    """Where the cache keeps the scene's settled bed."""
    return prepare.cache_dir() / f"{prepare.S.settle_cache_key(sc)}.npz"


def run_settle(sc):
    """settled_engine's (engine, report), the warnings it gave and its log lines."""
    lines = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        engine, report = prepare.settled_engine(sc, log=lines.append)
    ours = [str(w.message) for w in caught if "settled bed" in str(w.message)]
    return engine, report, ours, [line for line in lines if line.startswith("WARNING")]


def write_entry(path, arrays):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def edited(arrays, **changes):
    out = dict(arrays)
    for key, value in changes.items():
        if value is None:
            out.pop(key)
        else:
            out[key] = value
    return out


def with_meta(arrays, **meta):
    old = json.loads(str(arrays["cache_meta"]))
    return edited(arrays, cache_meta=np.array(json.dumps(old | meta)))


def test_a_good_entry_is_used_without_a_warning(cache, good_entry):
    data, _, state = good_entry
    sc = scene()
    path = entry_path(sc)
    path.parent.mkdir(parents=True)
    path.write_bytes(data)
    engine, report, warned, logged = run_settle(sc)
    assert report.cached and warned == [] and logged == []
    np.testing.assert_array_equal(engine.state_dict()["state.position"], state["state.position"])


def _nan_positions(a):
    p = a["state.position"].copy()
    p[3, 1] = np.nan
    return edited(a, **{"state.position": p})


def _shuffled_bed(a):
    # a valid-looking state of other particles under this key: two kinds swapped
    kind = a["state.kind"].copy()
    i, j = 0, int(np.flatnonzero(kind != kind[0])[0])
    kind[[i, j]] = kind[[j, i]]
    return edited(a, **{"state.kind": kind})


DAMAGES = {
    "truncated": lambda data, a: data[: len(data) // 2],
    "empty": lambda data, a: b"",
    "not an archive": lambda data, a: b"\x00garbage" * 100,
    "a bare .npy": lambda data, a: _npy_bytes(a["state.position"]),
    "lacks rows.index": lambda data, a: edited(a, **{"rows.index": None}),
    "lacks its metadata": lambda data, a: edited(a, cache_meta=None),
    "wrong shape": lambda data, a: edited(a, **{"state.position": a["state.position"][:-1]}),
    "NaN position": lambda data, a: _nan_positions(a),
    "rows out of range": lambda data, a: edited(a, **{"rows.index": a["rows.index"] + 10 ** 6}),
    "report not JSON": lambda data, a: edited(a, report=np.array("{not json")),
    "other key": lambda data, a: with_meta(a, key="0" * 64),
    "other builder version": lambda data, a: with_meta(a, builder_version=-1),
    "other format": lambda data, a: with_meta(a, format=99),
    "other dt": lambda data, a: edited(a, dt=np.float64(a["dt"] * 2)),
    "other bed": lambda data, a: _shuffled_bed(a),
}


def _npy_bytes(array):
    import io
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def damage_entry(path, good_entry, damage):
    data, arrays, _ = good_entry
    bad = DAMAGES[damage](data, arrays)
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(bad, bytes):
        path.write_bytes(bad)
    else:
        write_entry(path, bad)


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_each_damaged_or_foreign_entry_is_refused_naming_the_file(tmp_path, good_entry, damage):
    sc = scene()
    path = tmp_path / "entry.npz"
    damage_entry(path, good_entry, damage)
    with pytest.raises(DamagedFileError) as err:
        prepare.read_cached_bed(path, sc, prepare.S.build_particles(sc))
    assert str(err.value).startswith(f"{path} is damaged: ") and "\n" not in str(err.value)


@pytest.mark.parametrize("damage", [pytest.param("truncated", marks=pytest.mark.long), "NaN position",
                                    pytest.param("other key", marks=pytest.mark.long)])
def test_a_damaged_entry_warns_once_resettles_and_is_replaced(cache, good_entry, damage):
    _, _, state = good_entry
    sc = scene()
    path = entry_path(sc)
    damage_entry(path, good_entry, damage)
    engine, report, warned, logged = run_settle(sc)
    assert not report.cached
    assert len(warned) == 1 and str(path) in warned[0], warned
    assert len(logged) == 1 and str(path) in logged[0], logged
    # settled again to the same bed, and the entry replaced by a good one
    np.testing.assert_array_equal(engine.state_dict()["state.position"], state["state.position"])
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]
    _, report, warned, _ = run_settle(sc)
    assert report.cached and warned == []


def test_an_entry_that_is_a_folder_warns_and_the_run_goes_on(cache):
    sc = scene()
    path = entry_path(sc)
    path.mkdir(parents=True)
    engine, report, warned, _ = run_settle(sc)
    assert not report.cached and engine.step_count > 0
    # one warning for reading it, one for not being able to replace it
    assert len(warned) == 2 and all(str(path) in w for w in warned), warned


def test_a_cache_folder_that_cannot_be_created_warns_once(tmp_path, monkeypatch):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a file where the cache folder should be")
    monkeypatch.setenv("BLADESEG_CACHE", str(blocker))
    engine, report, warned, logged = run_settle(scene())
    assert not report.cached and engine.step_count > 0
    assert len(warned) == 1 and str(blocker) in warned[0] and "without the cache" in warned[0]
    assert len(logged) == 1
    assert blocker.read_text() == "a file where the cache folder should be"


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes read-only folders")
def test_a_read_only_cache_folder_warns_once(cache):
    (cache / "beds").mkdir(parents=True)
    os.chmod(cache / "beds", 0o500)
    try:
        engine, report, warned, _ = run_settle(scene())
    finally:
        os.chmod(cache / "beds", 0o700)
    assert not report.cached and len(warned) == 1 and str(cache / "beds") in warned[0]


def test_a_full_disk_warns_once_and_leaves_no_partial_file(cache, monkeypatch):
    from bladeseg.io import atomic

    def full_disk(path, arrays):
        def write(f):
            f.write(b"PK\x03\x04 half an archive")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return atomic.atomic_write(path, write)

    monkeypatch.setattr(prepare, "atomic_savez", full_disk)
    sc = scene()
    engine, report, warned, _ = run_settle(sc)
    assert not report.cached and engine.step_count > 0
    assert len(warned) == 1 and "No space left on device" in warned[0]
    assert list((cache / "beds").iterdir()) == []


def test_an_unreadable_entry_warns_once(cache, good_entry):
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        pytest.skip("root reads any file")
    data, _, _ = good_entry
    sc = scene()
    path = entry_path(sc)
    path.parent.mkdir(parents=True)
    path.write_bytes(data)
    os.chmod(path, 0)
    _, report, warned, _ = run_settle(sc)
    assert not report.cached and len(warned) == 1 and str(path) in warned[0]
