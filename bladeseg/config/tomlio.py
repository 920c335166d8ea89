"""Scenes as nested dicts and TOML text: reading (with type coercion and
suggestions for unknown keys), writing (every parameter, with its unit and
meaning as a comment) and ``key=value`` overrides (the CLI's ``--set``)."""
from __future__ import annotations

import difflib
import json
import numbers
import sys
import typing
from dataclasses import fields
from pathlib import Path
from typing import Iterable, Mapping, Union

from bladeseg.config.params import coerce, declared_fields
from bladeseg.errors import DamagedFileError
from bladeseg.config.sections import SECTIONS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python < 3.11 only
    import tomli as tomllib


TOP_LEVEL_KEYS = ("name", "seed")
"""Scene keys outside any section."""
VALID_KEYS: tuple[str, ...] = TOP_LEVEL_KEYS + tuple(
    f"{section}.{f.name}" for section, cls in SECTIONS.items() for f in declared_fields(cls))
"""Every settable dotted key."""


def unknown_key_message(key: str) -> str:
    """Refusal of an unknown key, suggesting the nearest valid one."""
    leaf = key.split(".")[-1]
    same_leaf = [k for k in VALID_KEYS if k.split(".")[-1] == leaf and k != key]
    guesses = same_leaf or difflib.get_close_matches(key, VALID_KEYS, n=1, cutoff=0.5)
    if not guesses:
        section = key.split(".")[0]
        if section in SECTIONS:
            guesses = difflib.get_close_matches(
                key, [k for k in VALID_KEYS if k.startswith(section + ".")], n=1, cutoff=0.0)
    hint = f"; did you mean {guesses[0]!r}?" if guesses else ""
    return f"unknown scene key {key!r}{hint} (valid keys: name, seed, and <section>.<field> for sections " \
           f"{', '.join(SECTIONS)})"


def parse_scalar(raw: str):
    """A command-line value: a TOML scalar, ``none`` for unset, else the bare string."""
    if raw.lower() in ("none", "null", "unset"):
        return None
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def toml_scalar(value) -> str:
    """``value`` (a scalar, or a list/tuple of them: a TOML array) as TOML text
    that reads back to exactly the same value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        text = repr(float(value))  # shortest text that reads back to the same double
        return {"inf": "inf", "-inf": "-inf", "nan": "nan"}.get(text, text)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_scalar(v) for v in value) + "]"
    if isinstance(value, str):
        # JSON string escapes are valid TOML basic-string escapes; TOML also wants DEL escaped.
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    raise TypeError(f"cannot write {value!r} as a TOML value")


def scene_to_dict(scene) -> dict:
    """Nested plain dict (TOML layout); unset optional fields are left out."""
    out: dict = {key: getattr(scene, key) for key in TOP_LEVEL_KEYS}
    for section in SECTIONS:
        spec = getattr(scene, section)
        out[section] = {f.name: _plain(getattr(spec, f.name)) for f in fields(spec)
                        if getattr(spec, f.name) is not None}
    return out


def _plain(value):
    """Tuples (array parameters) as lists, as TOML and JSON read them back."""
    return [_plain(v) for v in value] if isinstance(value, tuple) else value


def scene_from_dict(scene_cls: type, data: Mapping):
    """An unvalidated scene of ``scene_cls`` from a nested dict; missing keys
    take the defaults. Unknown keys and wrong types raise ``ValueError``."""
    if not isinstance(data, Mapping):
        raise ValueError(f"a scene must be a table/dict, got {type(data).__name__}")
    for key in data:
        if key not in TOP_LEVEL_KEYS and key not in SECTIONS:
            raise ValueError(unknown_key_message(str(key)))
    hints = typing.get_type_hints(scene_cls)
    top = {key: coerce(key, data[key], hints[key]) for key in TOP_LEVEL_KEYS if key in data}
    specs = {}
    for section, spec_cls in SECTIONS.items():
        table = data.get(section, {})
        if not isinstance(table, Mapping):
            raise ValueError(f"{section} must be a table of keys (e.g. {section}.{fields(spec_cls)[0].name}), "
                             f"got {table!r}")
        spec_hints = typing.get_type_hints(spec_cls)
        known = {f.name for f in fields(spec_cls)}
        kwargs = {}
        for key, value in table.items():
            if key not in known:
                raise ValueError(unknown_key_message(f"{section}.{key}"))
            kwargs[key] = coerce(f"{section}.{key}", value, spec_hints[key])
        specs[section] = spec_cls(**kwargs)
    return scene_cls(**top, **specs)


def scene_toml_text(scene) -> str:
    """The resolved scene as TOML text (every field; unset ones as comments)."""
    top = {f.name: f.metadata["doc"] for f in declared_fields(type(scene))}
    lines = ["# bladeseg scene, resolved: every parameter is written. SI units.",
             *(f"{key} = {toml_scalar(getattr(scene, key))}  # {top[key]}" for key in TOP_LEVEL_KEYS)]
    for section in SECTIONS:
        spec = getattr(scene, section)
        lines += ["", f"[{section}]"]
        rows = []
        for f in declared_fields(type(spec)):
            value = getattr(spec, f.name)
            unit, note = f.metadata["unit"], f.metadata["doc"]
            comment = f"# [{unit}] {note}" if unit != "-" else f"# {note}"
            if value is None:
                rows.append((f"# {f.name} = <unset>", comment))
            else:
                rows.append((f"{f.name} = {toml_scalar(value)}", comment))
        width = max(len(r[0]) for r in rows)
        lines += [f"{a.ljust(width)}  {b}" for a, b in rows]
    return "\n".join(lines) + "\n"


def parse_toml(text: str, where: str = "") -> dict:
    """TOML text as a dict; ``where`` (a path) prefixes the error message."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        prefix = f"{where}: " if where else ""
        raise ValueError(f"{prefix}not valid TOML: {exc}") from None


def read_toml_file(path: Union[str, Path]) -> dict:
    """The TOML file at ``path`` as a dict; :class:`~bladeseg.errors.DamagedFileError`
    naming the file (and the line) when it is not UTF-8 text or not TOML."""
    path = Path(path)
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        line = raw[:err.start].count(b"\n") + 1
        raise DamagedFileError(f"{path}: line {line} is not UTF-8 text ({err.reason}); a TOML file is UTF-8 "
                               f"text: save it as UTF-8 or remove that byte") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DamagedFileError(f"{path}: not valid TOML: {exc}; fix that line (key = value lines under "
                               f"[section] headers, strings in quotes)") from None


def overridden_dict(scene, assignments: Union[Iterable[str], Mapping[str, object]]) -> dict:
    """The scene's dict with ``key=value`` overrides applied (see
    :meth:`bladeseg.config.Scene.with_overrides`)."""
    data = scene_to_dict(scene)
    if isinstance(assignments, Mapping):
        items = list(assignments.items())
    else:
        items = []
        for text in assignments:
            if "=" not in text:
                raise ValueError(f"override {text!r} is not key=value (e.g. blade.height_ratio=5)")
            key, raw = text.split("=", 1)
            items.append((key.strip(), parse_scalar(raw.strip())))
    for key, value in items:
        parts = key.split(".")
        if len(parts) == 1 and key in TOP_LEVEL_KEYS:
            data[key] = value
        elif len(parts) == 1 and key in SECTIONS:
            raise ValueError(f"{key!r} is a section; set one of its keys, e.g. "
                             f"{key}.{fields(SECTIONS[key])[0].name}=...")
        elif (len(parts) == 2 and parts[0] in SECTIONS
              and parts[1] in {f.name for f in fields(SECTIONS[parts[0]])}):
            data[parts[0]][parts[1]] = value
        else:
            raise ValueError(unknown_key_message(key))
    return data
