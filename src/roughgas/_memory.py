"""Memory guards: estimate what a computation needs before allocating, refuse in one line.

``available_memory()`` is the memory the kernel can give without swapping (MemAvailable; the
engines' driver guards the simulations' size with the same reader); ``check_memory`` raises
ParameterError naming what was asked, the bytes needed and available, and the flag that
overrides the limit.
"""

from __future__ import annotations

from ._validate import ParameterError

GIB = 2.0**30


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation [bytes]: MemAvailable of /proc/meminfo
    (Linux), else free pages x page size from os.sysconf; None when neither is known. The one
    reader of the package (the engines' driver guards the simulations' size with it too)."""
    import os

    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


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
