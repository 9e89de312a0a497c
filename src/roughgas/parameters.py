r"""The physical parameters of roughgas, in one table: names, symbols, bounds, units.

Every place that names or checks a physical parameter reads it from ``PARAMETERS``: the
mean-field and collision parameter checks (``MeanFieldParams``, ``collision``), the scene
tables ([particles], [collision], [driving]), the CLI flags of ``theory``, ``sweep`` and
``fit`` (``--rn --rtm --mu --phi --xi0 --diameter --mass --q``), fit's free-parameter names
and sweep's grid names. A range is therefore stated, and checked, in one place.

    long name (API, scene key)   short (CLI, fit)  symbol  allowed            unit
    normal_restitution           rn                r_n     [0, 1]             -
    max_tangential_restitution   rtm               r_t^m   [-1, 1]            -
    friction                     mu                mu      [0, inf] (inf ok)  -
    area_fraction                phi               phi     (0, pi/(2 sqrt 3)) -
    driving_amplitude            xi0               xi0     [0, inf)           velocity/sqrt(time)
    diameter                     diameter          sigma   (0, inf)           length
    mass                         mass              m       (0, inf)           mass
    inertia_factor               q                 q       (0, inf)           - (I / (m a^2))
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._validate import ParameterError, check_range

#: Densest packing of equal discs, pi / (2 sqrt 3) = 0.9069.
MAX_AREA_FRACTION = math.pi / (2.0 * math.sqrt(3.0))


@dataclass(frozen=True)
class Parameter:
    """One physical parameter.

    Attributes:
        name: the long name (MeanFieldParams field, scene key), e.g. "normal_restitution".
        short: the CLI flag and fit/sweep name, e.g. "rn" (``--rn``).
        symbol: plain-text symbol ("r_n"); ``tex`` the matplotlib mathtext one ("$r_n$").
        section: the scene table holding it ("collision").
        low, high, low_open, high_open, allow_inf: the allowed interval (``allow_inf``: +inf
            admitted, e.g. friction = inf, the mu -> infinity limit).
        unit: its unit ("dimensionless" if none); default: the CLI default, ``default_text``
            how help shows it; doc: what it is, in a few words.
    """

    name: str
    short: str
    symbol: str
    tex: str
    section: str
    low: float
    high: float
    low_open: bool = False
    high_open: bool = False
    allow_inf: bool = False
    unit: str = "dimensionless"
    default: float = math.nan
    default_text: str = ""
    doc: str = ""

    @property
    def label(self) -> str:
        """How messages name it: "normal_restitution (r_n)"."""
        return self.name if self.symbol == self.name else f"{self.name} ({self.symbol})"

    @property
    def interval(self) -> str:
        lo = "(" if self.low_open else "["
        hi = ")" if self.high_open else "]"
        text = f"{lo}{self.low:g}, {self.high:g}{hi}"
        return text + " (inf allowed)" if self.allow_inf else text

    def check(self, value, label: str | None = None):
        """ParameterError (naming ``label``, default ``self.label``) unless every value is allowed."""
        return check_range(label or self.label, value, self.low, self.high, low_open=self.low_open,
                           high_open=self.high_open, allow_inf=self.allow_inf)

    def check_values(self, values, flag: str) -> np.ndarray:
        """Like ``check`` for a list of values (a sweep grid): the message lists the values out of range."""
        values = np.asarray(values, dtype=float)
        bad = []
        for v in values.ravel():
            try:
                self.check(v)
            except ParameterError:
                bad.append(v)
        if bad:
            shown = ", ".join(f"{v:g}" for v in bad[:6]) + (f" and {len(bad) - 6} more" if len(bad) > 6 else "")
            raise ParameterError(f"{flag}: {self.symbol} value(s) {shown} outside the allowed range {self.interval} "
                                 f"of {self.name}")
        return values

    def range_kwargs(self) -> dict:
        """Keyword arguments of ``check_range`` (and of the scene checks)."""
        return dict(low=self.low, high=self.high, low_open=self.low_open, high_open=self.high_open,
                    allow_inf=self.allow_inf)

    def help(self) -> str:
        """CLI help: what it is, symbol, range, unit, default."""
        unit = "" if self.unit == "dimensionless" else f" [{self.unit}]"
        inf = " ('inf' allowed)" if self.allow_inf else ""
        rng = self.interval.replace(" (inf allowed)", "")
        return f"{self.symbol}{inf}: {self.doc} in {rng}{unit} (default {self.default_text or f'{self.default:g}'})"


PARAMETERS = (
    Parameter("normal_restitution", "rn", "r_n", "$r_n$", "collision", 0.0, 1.0, default=0.95,
              doc="normal restitution"),
    Parameter("max_tangential_restitution", "rtm", "r_t^m", "$r_t^m$", "collision", -1.0, 1.0, default=0.4,
              doc="maximum tangential restitution"),
    Parameter("friction", "mu", "mu", r"$\mu$", "collision", 0.0, math.inf, high_open=True, allow_inf=True,
              default=0.5, doc="Coulomb friction coefficient"),
    Parameter("area_fraction", "phi", "phi", r"$\phi$", "particles", 0.0, MAX_AREA_FRACTION, low_open=True,
              high_open=True, default=0.34, doc="area fraction N pi a^2 / L^2"),
    Parameter("driving_amplitude", "xi0", "xi0", r"$\xi_0$", "driving", 0.0, math.inf, high_open=True,
              unit="velocity/sqrt(time)", default=1.0, doc="driving amplitude (0: free cooling)"),
    Parameter("diameter", "diameter", "diameter", r"$\sigma$", "particles", 0.0, math.inf, low_open=True,
              high_open=True, unit="length", default=1.0, doc="particle diameter sigma"),
    Parameter("mass", "mass", "mass", "$m$", "particles", 0.0, math.inf, low_open=True, high_open=True,
              unit="mass", default=1.0, doc="particle mass m"),
    Parameter("inertia_factor", "q", "q", "$q$", "particles", 0.0, math.inf, low_open=True, high_open=True,
              default=0.4, default_text="2/5, solid sphere", doc="inertia factor I/(m a^2)"),
)

BY_NAME = {p.name: p for p in PARAMETERS}
BY_SHORT = {p.short: p for p in PARAMETERS}


def get(name: str) -> Parameter:
    """The Parameter with this long or short name (ParameterError naming the known ones)."""
    p = BY_NAME.get(name) or BY_SHORT.get(name)
    if p is None:
        raise ParameterError(f"unknown parameter {name!r}; known: {', '.join(BY_SHORT)}")
    return p


def fields(*shorts: str) -> dict:
    """short name -> long name for the given short names (all when none given)."""
    return {s: BY_SHORT[s].name for s in (shorts or tuple(BY_SHORT))}


__all__ = ["Parameter", "PARAMETERS", "BY_NAME", "BY_SHORT", "MAX_AREA_FRACTION", "get", "fields"]
