"""Progress on stderr for the driver's phases (preparing, compiling, equilibrating, driving, writing)."""

from __future__ import annotations

import sys
import time


class Progress:
    """One line per phase: label, bar, elapsed time, rate and ETA (nothing when disabled)."""

    def __init__(self, enabled: bool, engine: str):
        self.enabled = enabled
        self.engine = engine
        self.label = None
        self.total = None
        self.done = 0.0
        self.t0 = time.perf_counter()

    def phase(self, label: str, total=None, unit: str = ""):
        if not self.enabled:
            return
        self._end()
        self.label, self.total, self.unit, self.done, self.t0 = label, total, unit, 0.0, time.perf_counter()
        self._draw()

    def update(self, n):
        if not self.enabled:
            return
        self.done += n
        self._draw()

    def _draw(self):
        el = time.perf_counter() - self.t0
        text = f"\r{self.engine}: {self.label}"
        if self.total:
            frac = min(1.0, self.done / self.total)
            fill = int(round(30 * frac))
            rate = self.done / el if el > 0 else 0.0
            eta = (self.total - self.done) / rate if rate > 0 else float("nan")
            text += f" [{'#' * fill}{'.' * (30 - fill)}] {100 * frac:5.1f}% {el:6.1f} s, ETA {eta:5.1f} s"
        else:
            text += f" {el:6.1f} s"
        sys.stderr.write(text)
        sys.stderr.flush()

    def _end(self):
        if self.label is not None:
            sys.stderr.write("\n")
            sys.stderr.flush()

    def close(self):
        if self.enabled:
            self._end()
            self.label = None
