"""Declared parameters: each scene parameter carries its unit, its meaning and
its check beside its default (HOOMD-blue's ``ParameterDict`` idea), so that
validation is one loop over the declarations and the TOML comments, the
documentation and the error messages come from the same place.

A check is a small object, ``check(key, value) -> message or None``; the
message always starts with the dotted key to change. Checks never run on an
unset optional value (``None``): whether a field may be unset is part of its
type, checked by :func:`type_error`.
"""
from __future__ import annotations

import math
import numbers
import typing
from dataclasses import Field, field, fields
from typing import Callable, Iterable, Optional, Union

import numpy as np


class Check:
    """A test on one value and the message it gives when the test fails.

    ``message`` is a ``str.format`` template with ``{key}`` (the dotted key)
    and ``{value}`` (the refused value), e.g. ``"{key} must be >= 1, got {value!r}"``."""

    def __init__(self, test: Callable[[object], bool], message: str):
        self.test = test
        self.message = message

    def __call__(self, key: str, value) -> Optional[str]:
        if self.test(value):
            return None
        return self.message.format(key=key, value=value)

    def __repr__(self) -> str:
        return f"Check({self.message!r})"


def positive(what: str = "a positive number") -> Check:
    """``value > 0``; the message says ``<key> must be <what>, got <value>``."""
    return Check(lambda v: v > 0, "{key} must be " + what + ", got {value!r}")


def at_least(low: float, what: str) -> Check:
    """``value >= low``."""
    return Check(lambda v: v >= low, "{key} must be " + what + ", got {value!r}")


def one_of(options: Iterable[str]) -> Check:
    """``value`` is one of ``options``."""
    options = tuple(options)
    return Check(lambda v: v in options, "{key} must be one of " + ", ".join(options) + "; got {value!r}")


def param(default, unit: str, doc: str, check: Optional[Check] = None):
    """A dataclass field declaring its default, unit (``"-"``: dimensionless or
    a name), one-line meaning (written as a comment into TOML files) and check."""
    return field(default=default, metadata={"unit": unit, "doc": doc, "check": check})


def section(spec_cls: type):
    """A field holding one parameter group (one TOML table), default-constructed."""
    return field(default_factory=spec_cls, metadata={"section": True})


def declared_fields(cls: type) -> list[Field]:
    """The declared parameters of a dataclass (not its sections)."""
    return [f for f in fields(cls) if "unit" in f.metadata]


def declared_field(cls: type, name: str) -> Field:
    """The declared parameter ``name`` of ``cls``."""
    for f in declared_fields(cls):
        if f.name == name:
            return f
    raise KeyError(f"{cls.__name__} declares no parameter {name!r}")


def coerce(key: str, value, hint):
    """Check ``value`` against a field's type and return it normalised
    (ints accepted for floats; bools never taken for numbers)."""
    optional = False
    if typing.get_origin(hint) is Union:
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        optional, hint = True, args[0]
    if value is None:
        if optional:
            return None
        raise ValueError(f"{key} cannot be unset; it needs a {getattr(hint, '__name__', hint)}")
    if typing.get_origin(hint) is tuple:
        return coerce_tuple(key, value, typing.get_args(hint))
    if hint is bool:
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        raise ValueError(f"{key} must be true or false, got {value!r}")
    if hint is int:
        if isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_)):
            return int(value)
        raise ValueError(f"{key} must be an integer, got {value!r}")
    if hint is float:
        if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
            return float(value)
        raise ValueError(f"{key} must be a number, got {value!r}")
    if hint is str:
        if isinstance(value, str):
            return value
        raise ValueError(f"{key} must be a string, got {value!r}")
    raise TypeError(f"no coercion for {key} of type {hint!r}")  # a bug in the declarations


def coerce_tuple(key: str, value, args: tuple) -> tuple:
    """A TOML array (list or tuple) as a tuple of ``args`` (``(int, ...)``: any
    length; ``(float, float)``: exactly two), each element coerced."""
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{key} must be an array, e.g. [1, 2], got {value!r}")
    if len(args) == 2 and args[1] is Ellipsis:
        kinds = [args[0]] * len(value)
    else:
        kinds = list(args)
        if len(value) != len(kinds):
            raise ValueError(f"{key} must be an array of {len(kinds)} values, got {value!r}")
    return tuple(coerce(f"{key}[{i}]", v, k) for i, (v, k) in enumerate(zip(value, kinds)))


def _finite(value) -> bool:
    if isinstance(value, tuple):
        return all(_finite(v) for v in value)
    return not isinstance(value, float) or math.isfinite(value)


def type_error(key: str, value, hint) -> Optional[str]:
    """Why ``value`` does not fit the field type ``hint`` (a float must also be
    finite), or None."""
    try:
        value = coerce(key, value, hint)
    except ValueError as exc:
        return str(exc)
    if isinstance(value, float) and not math.isfinite(value):
        return f"{key} must be a finite number, got {value!r}"
    if not _finite(value):
        return f"{key} must hold finite numbers, got {value!r}"
    return None


def value_error(f: Field, key: str, value) -> Optional[str]:
    """Why ``value`` fails the declared check of ``f`` (None if it passes, has
    no check, or is unset)."""
    check = f.metadata.get("check")
    if check is None or value is None:
        return None
    return check(key, value)


def check_value(cls: type, name: str, value, key: Optional[str] = None) -> Optional[str]:
    """The one check of a declared parameter: its type (finite for a float),
    then its declared check. ``key`` names the value in the message
    (default: ``name``). Returns the message, or None if ``value`` is valid."""
    key = key or name
    f = declared_field(cls, name)
    hint = typing.get_type_hints(cls)[name]
    return type_error(key, value, hint) or value_error(f, key, coerce(key, value, hint))
