"""Lazy package attributes (PEP 562): ``import bladeseg`` or ``bladeseg.viz``
starts no Taichi; a name is imported from its module on first use."""
import importlib

__all__ = ["lazy_attributes"]


def lazy_attributes(package: str, names: dict, namespace: dict):
    """``(__getattr__, __dir__)`` for ``package`` whose ``names`` map an
    attribute to the sub-module (relative to ``package``) that defines it;
    ``namespace`` is the package's ``globals()`` (each name is cached there)."""

    def __getattr__(name):
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        namespace[name] = value
        return value

    def __dir__():
        return sorted(set(namespace) | set(names))

    return __getattr__, __dir__
