"""Progress on stderr for the whole wait of a run, the same for every engine (tqdm bars).

Phases: starting (imports), preparing, compiling / equilibrating, driving, writing. A phase
with a known amount of work (simulated time) shows a bar with elapsed time, rate (simulated
time per wall second) and ETA; the others show their elapsed time. A background thread redraws
the current bar twice a second, so a long compilation or chunk shows time passing instead of
a frozen line. Nothing is drawn when disabled (the CLI disables it when stderr is not a terminal).
"""

from __future__ import annotations

import sys
import threading

__all__ = ["Progress"]

_REFRESH_S = 0.5


class Progress:
    """A sequence of labelled phases on stderr (a no-op when ``enabled`` is False)."""

    def __init__(self, enabled: bool = True, prefix: str = "roughgas"):
        self.enabled = bool(enabled)
        self.prefix = prefix
        self._bar = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None

    def phase(self, label: str, total: float | None = None, unit: str = "") -> None:
        """End the current phase and start ``label`` (``total``: its amount of work in ``unit``)."""
        if not self.enabled:
            return
        from tqdm import tqdm

        with self._lock:
            if self._bar is not None:
                self._bar.close()
            fmt = None if total else "{desc} {elapsed}"
            self._bar = tqdm(total=total, desc=f"{self.prefix}: {label}", unit=unit, file=sys.stderr,
                             leave=True, dynamic_ncols=True, bar_format=fmt, mininterval=0.1, unit_scale=False)
        if self._thread is None:
            self._thread = threading.Thread(target=self._tick, daemon=True)
            self._thread.start()

    def describe(self, label: str) -> None:
        """Rename the current phase (e.g. once its first, compiling, chunk is done)."""
        if self.enabled and self._bar is not None:
            with self._lock:
                self._bar.set_description_str(f"{self.prefix}: {label}", refresh=True)

    def update(self, n: float) -> None:
        if self.enabled and self._bar is not None:
            with self._lock:
                self._bar.update(n)

    def _tick(self) -> None:
        while not self._stop.wait(_REFRESH_S):
            with self._lock:
                if self._bar is not None:
                    self._bar.refresh()

    def close(self) -> None:
        if not self.enabled:
            return
        self._stop.set()
        with self._lock:
            if self._bar is not None:
                self._bar.close()
                self._bar = None
