"""Parameter validation at the edge (construction, scene load, CLI).

Traced code carries no checks: every check here runs on concrete values only and is skipped
for JAX tracers, so validated pytrees can still be passed through ``jit``/``vmap``/``grad``.
"""

from __future__ import annotations

import math

import jax
import numpy as np


class ParameterError(ValueError):
    """A physical or numerical parameter outside its allowed range.

    The message names the parameter and its allowed range; the CLI prints it as one line
    and exits with status 2.
    """


def _concrete(value):
    """Return a numpy array of ``value``, or None if it is a tracer (nothing to check)."""
    if isinstance(value, jax.core.Tracer):
        return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"not a number: {value!r}") from exc


def check_range(
    name: str,
    value,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
    allow_inf: bool = False,
):
    """Raise ParameterError unless every element of ``value`` lies in the interval.

    ``allow_inf`` admits +inf (e.g. friction = inf, the mu -> infinity limit) even when the
    upper bound is open; NaN is never allowed.
    """
    arr = _concrete(value)
    if arr is None:
        return value
    lo_b = "(" if low_open else "["
    hi_b = ")" if high_open else "]"
    interval = f"{lo_b}{low:g}, {high:g}{hi_b}"
    if allow_inf:
        interval += " (inf allowed)"
    if np.any(np.isnan(arr)):
        raise ParameterError(f"{name} is NaN; allowed range {interval}")
    finite = np.isfinite(arr)
    if np.any(~finite & ~(allow_inf & (arr > 0))):
        raise ParameterError(f"{name} = {_show(arr)} is not finite; allowed range {interval}")
    a = arr[finite]
    bad = (a < low) | (a > high)
    if low_open:
        bad |= a == low
    if high_open:
        bad |= a == high
    if np.any(bad):
        raise ParameterError(f"{name} = {_show(a[bad])} is outside the allowed range {interval}")
    return value


def _show(arr: np.ndarray) -> str:
    arr = np.ravel(arr)
    if arr.size == 1:
        return f"{arr[0]:g}"
    return f"{arr[0]:g} (and {arr.size - 1} more)"
