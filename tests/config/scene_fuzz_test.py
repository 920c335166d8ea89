"""Fuzzed scene files (hypothesis) through ``bladeseg run SCENE.toml --passes 0``,
in process (``bladeseg.cli.main``): each file either runs or is refused with
one line, ``bladeseg: error: ...`` and exit code 2, naming the file; never a
traceback, never a hang (a time limit per example).

A file starts as the ``tiny`` preset's resolved scene (so a valid file is a
tiny one) and gets one to four mutations: a declared key set to a random
value of a random type (out of range, non-finite, a string, an array, a
table, a number near its value...), a key removed (it takes its default), an
unknown key or section, a section that is not a table; then, sometimes, its
text is broken: truncated, a stray character, a duplicated line, invalid
UTF-8, a NUL, or the file is empty or holds only comments.

Two tests: every file up to the engine (there a stand-in stops the run: the
files that pass every check would otherwise each compile and settle an
engine), and a few valid files (cheap mutations only) run for real through
their settling to the record of pass 0 (slow: each compiles its own engine,
about a minute on 2 shared cores).
"""
import math
import signal
import string
import tempfile
import typing
from contextlib import contextmanager
from pathlib import Path

import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from bladeseg import cli
from bladeseg import config as S
from bladeseg.config.params import declared_fields
from bladeseg.config.sections import SECTIONS
from bladeseg.config.tomlio import TOP_LEVEL_KEYS, scene_to_dict
from bladeseg.io.metrics import read_metrics
from strategies import examples

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

RUNTIME_KEYS = ("arch", "precision", "threads")
"""numerics keys that choose the Taichi runtime: one per process, so a valid
other value is refused in this (test) process; they get invalid values only."""


class Accepted(BaseException):
    """Raised where the engine would be built: the file passed every check."""


class Hang(BaseException):
    """An example ran past its time limit."""


@contextmanager
def time_limit(seconds: float):
    def expire(signum, frame):
        raise Hang(f"no answer within {seconds:g} s")
    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def declared():
    """(section or None, key, type hint) of every scene parameter."""
    out = [(None, k, typing.get_type_hints(S.Scene)[k]) for k in TOP_LEVEL_KEYS]
    for section, cls in SECTIONS.items():
        hints = typing.get_type_hints(cls)
        out += [(section, f.name, hints[f.name]) for f in declared_fields(cls)]
    return out


DECLARED = declared()


def toml_value(v) -> str:
    """Any generated value as TOML text (tables inline)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_value(str(k))} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def toml_text(data: dict) -> str:
    top = [f"{k} = {toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    tables = [f"\n[{k}]\n" + "".join(f"{toml_value(str(kk))} = {toml_value(vv)}\n" for kk, vv in v.items())
              for k, v in data.items() if isinstance(v, dict)]
    return "\n".join(top) + "\n" + "".join(tables)


def base_scene(precision: str) -> dict:
    data = scene_to_dict(S.preset("tiny"))
    data["numerics"]["precision"] = precision
    return data


scalars = st.one_of(
    st.booleans(), st.integers(-10 ** 20, 10 ** 20), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 0.0, -0.0, 1e-300, 1e300, 2 ** 63, -(2 ** 63), 5e-324]),
    st.text(max_size=8), st.sampled_from(["f32", "f64", "cpu", "cuda", "rest", "time", "square", "sphere", ""]))
values = st.one_of(scalars, st.lists(scalars, max_size=3), st.lists(st.lists(st.floats(-2, 2), max_size=3), max_size=3),
                   st.dictionaries(st.text(string.ascii_lowercase, min_size=1, max_size=4), scalars, max_size=2))
names = st.text(string.ascii_lowercase + "_", min_size=1, max_size=10)


@st.composite
def value_for(draw, section, key, hint, current):
    """A random value for a declared key: anything, or near its value."""
    if section == "numerics" and key in RUNTIME_KEYS:
        return draw(st.one_of(st.sampled_from(["f16", "tpu", 0, -1, 1.5, True]), st.text(max_size=4)))
    if isinstance(current, float) and draw(st.integers(0, 2)):
        return current * draw(st.floats(0.5, 2.0))  # near the tiny value: often still valid
    if isinstance(current, int) and not isinstance(current, bool) and draw(st.booleans()):
        return current + draw(st.integers(-2, 2))
    return draw(values)


@st.composite
def mutated(draw, data):
    """``data`` with one to four mutations."""
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for _ in range(draw(st.integers(1, 4))):
        what = draw(st.sampled_from(["set"] * 6 + ["remove", "unknown", "unknown_section", "not_a_table"]))
        section, key, hint = draw(st.sampled_from(DECLARED))
        table = data if section is None else data.setdefault(section, {})
        if not isinstance(table, dict):
            continue
        if what == "set":
            table[key] = draw(value_for(section, key, hint, table.get(key)))
        elif what == "remove":
            table.pop(key, None)
        elif what == "unknown":
            table[draw(names)] = draw(values)
        elif what == "unknown_section":
            data[draw(names)] = {draw(names): draw(values)}
        elif section is not None:
            data[section] = draw(scalars)
    return data


@st.composite
def scene_files(draw, precision):
    """(bytes of a scene file, what was done to it)."""
    data = draw(mutated(base_scene(precision)))
    text = toml_text(data)
    damage = draw(st.sampled_from(["none"] * 6 + ["truncate", "stray", "duplicate", "utf8", "nul", "empty",
                                                  "comments"]))
    if damage == "truncate":
        text = text[:draw(st.integers(0, len(text)))]
    elif damage == "stray":
        at = draw(st.integers(0, len(text)))
        text = text[:at] + draw(st.sampled_from(list('[]{}="\'#,.=\n\\'))) + text[at:]
    elif damage == "duplicate":
        lines = text.splitlines(keepends=True)
        at = draw(st.integers(0, len(lines) - 1))
        text = "".join(lines[:at + 1] + [lines[at]] + lines[at + 1:])
    elif damage == "empty":
        text = draw(st.sampled_from(["", "\n", "   \n\t\n"]))
    elif damage == "comments":
        text = "# a scene\n# nothing else\n"
    raw = text.encode("utf-8")
    if damage == "utf8":
        at = draw(st.integers(0, len(raw)))
        raw = raw[:at] + b"\xff\xfe" + raw[at:]
    elif damage == "nul":
        at = draw(st.integers(0, len(raw)))
        raw = raw[:at] + b"\x00" + raw[at:]
    return raw, (damage, data)


def fresh_folder(root) -> Path:
    """A new folder per example (hypothesis runs many in one test call)."""
    return Path(tempfile.mkdtemp(dir=root))


def run_file(raw: bytes, folder, limit: float):
    """Write ``raw`` as scene.toml in ``folder``, run ``bladeseg run`` on it
    for 0 passes; returns (exit code or "accepted", scene path, out dir)."""
    scene = folder / "scene.toml"
    scene.write_bytes(raw)
    out = folder / "run"
    argv = ["run", str(scene), "--passes", "0", "--out", str(out), "--no-progress", "--no-movie"]
    with time_limit(limit):
        try:
            return cli.main(argv), scene, out
        except Accepted:
            return "accepted", scene, out


def assert_one_line_refusal(err: str, scene):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("bladeseg: error: "), err
    assert str(scene) in lines[0], f"the refusal does not name the file: {lines[0]}"


@settings(max_examples=examples(100))
@given(data=st.data())
def test_fuzzed_scene_files_pass_every_check_or_are_refused_in_one_line(tmp_path, monkeypatch, capsys,
                                                                        precision, data):
    """Up to the engine: the file is read, validated, its run directory made
    and its particles built; where the engine would be built the run stops
    (:class:`Accepted`). Anything else must be one line naming the file, rc 2."""
    from bladeseg.sim import settle

    def stop_here(scene, particles=None, state=None, blade_moving=False):
        raise Accepted()

    monkeypatch.setattr(settle, "make_engine", stop_here)
    raw, what = data.draw(scene_files(precision))
    code, scene, _ = run_file(raw, fresh_folder(tmp_path), limit=30.0)
    err = capsys.readouterr().err
    event(f"{what[0]}: {'accepted' if code == 'accepted' else 'refused'}")  # --hypothesis-show-statistics
    if code != "accepted":
        assert code == 2, (code, err, what[0])
        assert_one_line_refusal(err, scene)


# ---------------------------------------------------------------- a few valid files, run for real

CHEAP = {
    # (section, key): values that keep the scene valid and about as cheap as tiny
    (None, "seed"): st.integers(0, 2 ** 63 - 1),
    ("bed", "large_fraction"): st.floats(0.3, 0.7),
    ("bed", "polydispersity"): st.floats(0.0, 0.3),
    ("contact", "restitution"): st.floats(0.3, 1.0),
    ("contact", "friction"): st.floats(0.0, 1.0),
    ("contact", "normal_clamp"): st.booleans(),
    ("contact", "kinematic_mass"): st.sampled_from(["infinite", "sphere"]),
    ("wall", "lattice"): st.sampled_from(["triangular", "square"]),
    ("effects", "rotation"): st.booleans(),
    ("effects", "friction"): st.booleans(),
    ("effects", "polydispersity"): st.booleans(),
    ("record", "bump"): st.booleans(),
    ("record", "mean_speed"): st.booleans(),
}


@st.composite
def valid_scene_files(draw, precision):
    data = base_scene(precision)
    # a short settle: the blade starts after 100 steps
    data["preparation"].update(start="time", blade_start_time=100 * S.preset("tiny").dt)
    for section, key in draw(st.lists(st.sampled_from(sorted(CHEAP, key=str)), max_size=3, unique=True)):
        (data if section is None else data[section])[key] = draw(CHEAP[section, key])
    return toml_text(data).encode("utf-8"), data


@pytest.mark.long
@settings(max_examples=examples(3))
@given(data=st.data())
def test_valid_fuzzed_scene_files_run_to_their_first_record(tmp_path, capsys, precision, data):
    """Valid files settle and record pass 0 (exit 0, metrics.csv with that
    row), or a valid scene the checks cannot judge fails in one line."""
    raw, scene_data = data.draw(valid_scene_files(precision))
    code, scene, out = run_file(raw, fresh_folder(tmp_path), limit=300.0)
    err = capsys.readouterr().err
    if code == 0:
        assert [r["pass"] for r in read_metrics(out)] == [0], err
        assert (out / "checkpoint.npz").is_file()
    else:
        lines = err.strip().splitlines()
        assert code in (1, 2) and len(lines) == 1 and lines[0].startswith("bladeseg: "), (code, err, scene_data)
