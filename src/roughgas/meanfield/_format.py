"""Readable ``repr`` of the meanfield modules: field values, not ``weak_f64[]`` placeholders.

Equinox's default repr shows an array leaf by dtype and shape only, so ``print(params)``
says nothing about the parameters. Here a concrete scalar prints as its shortest round-trip
float (0.95, not 0.94999999999999996), a concrete array as its values (numpy's summarised
form beyond 20 elements), and a tracer (inside jit/vmap) as equinox would print it.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import numpy as np


def _value(x) -> str:
    if isinstance(x, jax.core.Tracer):
        return eqx.tree_pformat(x)
    a = np.asarray(x)
    if a.ndim == 0:
        return repr(a.item())
    return np.array2string(a, separator=", ", threshold=20)


def values_repr(module) -> str:
    """``Name(field=value, ...)`` on one line, or one field per line when longer than 88."""
    items = [f"{f.name}={_value(getattr(module, f.name))}" for f in dataclasses.fields(module)]
    one_line = f"{type(module).__name__}({', '.join(items)})"
    if len(one_line) <= 88 and "\n" not in one_line:
        return one_line
    body = ",\n".join("  " + item.replace("\n", "\n  ") for item in items)
    return f"{type(module).__name__}(\n{body}\n)"
