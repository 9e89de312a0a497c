"""Engines by name: ``register_engine`` (a class decorator), ``get_engine``, ``engine_names``.

The CLI (``--engine``) and ``roughgas.sweep.simulate_batch`` find engines here; the built-in
ones are registered when ``roughgas.engines`` is imported.
"""

from __future__ import annotations

import difflib

from .._validate import ParameterError
from ._base import Engine

_ENGINES: dict = {}


def register_engine(cls):
    """Register an ``Engine`` subclass under ``cls.name`` (returns ``cls``: use as a decorator)."""
    if not (isinstance(cls, type) and issubclass(cls, Engine)):
        raise TypeError(f"register_engine needs an Engine subclass, got {cls!r}")
    _ENGINES[cls.name] = cls
    return cls


def engine_names() -> list:
    """Names of the registered engines, sorted."""
    return sorted(_ENGINES)


def get_engine(name: str, **knobs) -> Engine:
    """An engine instance by name with its knobs (ParameterError for an unknown name)."""
    if isinstance(name, Engine):
        return name
    if name not in _ENGINES:
        close = difflib.get_close_matches(str(name), list(_ENGINES), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ParameterError(f"engine = {name!r}{hint}; allowed: {', '.join(engine_names())}")
    return _ENGINES[name](**knobs)
