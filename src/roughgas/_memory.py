"""Memory guards: estimate what a computation needs before allocating, refuse in one line.

``available_memory()`` is the memory the kernel can give without swapping (MemAvailable, read
by the engines' driver, which guards the simulations' size the same way); ``check_memory`` raises
ParameterError naming what was asked, the bytes needed and available, and the flag that
overrides the limit.
"""

from __future__ import annotations

from ._validate import ParameterError

GIB = 2.0**30


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (None if the platform does not say):
    the engines' reader (``roughgas.engines._driver.available_memory_bytes``), one for the package."""
    from .engines._driver import available_memory_bytes

    return available_memory_bytes()


def check_memory(needed: float, what: str, *, limit: float | None = None, override: str = "") -> None:
    """ParameterError if ``needed`` bytes exceed ``limit`` (default: the available memory).

    ``what`` describes the request ("sweep grid 20000 x 20000 x 1 = 4e+08 points"), ``override``
    the flag or argument that raises the limit ("--max-memory GIB").
    """
    source = "given"
    if limit is None:
        limit, source = available_memory(), "available"
        if limit is None:
            return
    if needed > limit:
        hint = f"; make it smaller, or set {override} to try anyway" if override else ""
        raise ParameterError(f"{what} needs about {needed / GIB:.3g} GiB of memory, {limit / GIB:.3g} GiB {source}{hint}")
