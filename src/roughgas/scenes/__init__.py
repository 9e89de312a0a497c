"""Scenes: a simulation's complete description, read from TOML and validated at load time.

A scene file has five tables (units: diameter, particle mass, k_B = 1 unless given)::

    [particles]  N, area_fraction, diameter = 1, mass = 1, inertia_factor = 0.4
    [collision]  normal_restitution, max_tangential_restitution, friction = "inf",
                 tangential_model = "impulse_ratio"   # soft contact: or "cundall_strack"
    [driving]    xi0 = 1                  # Gaussian kicks dv = xi0 sqrt(dt) N(0,1) per component
    [protocol]   initial_temperature = 1, equilibration_time = 5, duration = 20,
                 sample_interval = 0.1, seed = 0, initial_spin_temperature = 0
    [numerics]   contact_time, steps_per_contact, ...      # all optional, engine defaults

Protocol (the paper's): from a lattice start, equilibrate for ``equilibration_time`` as an
elastic, smooth gas (r_n = 1, r_t^m = -1, no driving) at ``initial_temperature``, then switch on
inelasticity, friction and driving at t = 0. Unknown keys and out-of-range values raise
ParameterError naming the key. Named scenes ship with the package (``list_scenes()``).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from .._validate import ParameterError, check_range
from ..parameters import BY_NAME, MAX_AREA_FRACTION


def _physical(name: str, doc: str = "") -> dict:
    """The scene check of a physical parameter: its range from ``roughgas.parameters``."""
    p = BY_NAME[name]
    return _num(p.low, p.high, lo_open=p.low_open, hi_open=p.high_open, inf=p.allow_inf,
                doc=doc or f"{p.doc} [{p.unit}]")


def _num(lo=-math.inf, hi=math.inf, *, lo_open=False, hi_open=False, inf=False, integer=False, optional=False, doc=""):
    return dict(lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, inf=inf, integer=integer, optional=optional, doc=doc)


@dataclass(frozen=True)
class Particles:
    N: int
    area_fraction: float
    diameter: float = 1.0
    mass: float = 1.0
    inertia_factor: float = 0.4

    _checks = {
        "N": _num(2, math.inf, integer=True, doc="number of particles"),
        "area_fraction": _physical("area_fraction"),
        "diameter": _physical("diameter"),
        "mass": _physical("mass"),
        "inertia_factor": _physical("inertia_factor"),
    }

    @property
    def box_length(self) -> float:
        """L = sqrt(N pi a^2 / phi) [length]."""
        return math.sqrt(self.N * math.pi * (0.5 * self.diameter) ** 2 / self.area_fraction)


@dataclass(frozen=True)
class Collision:
    normal_restitution: float
    max_tangential_restitution: float
    friction: float = math.inf
    #: soft-sphere tangential law (roughgas.contact.TANGENTIAL_MODELS); hard-sphere engines
    #: apply the rule itself and ignore it
    tangential_model: str = "impulse_ratio"

    _checks = {
        "normal_restitution": _physical("normal_restitution"),
        "max_tangential_restitution": _physical("max_tangential_restitution"),
        "friction": _physical("friction"),
    }
    _choices = {"tangential_model": ("impulse_ratio", "cundall_strack")}


@dataclass(frozen=True)
class Driving:
    xi0: float = 1.0

    _checks = {"xi0": _physical("driving_amplitude")}


@dataclass(frozen=True)
class Protocol:
    initial_temperature: float = 1.0
    equilibration_time: float = 5.0
    duration: float = 20.0
    sample_interval: float = 0.1
    seed: int = 0
    initial_spin_temperature: float = 0.0

    _checks = {
        "initial_temperature": _num(0.0, math.inf, lo_open=True, hi_open=True),
        "equilibration_time": _num(0.0, math.inf, hi_open=True),
        "duration": _num(0.0, math.inf, lo_open=True, hi_open=True),
        "sample_interval": _num(0.0, math.inf, lo_open=True, hi_open=True),
        "seed": _num(0, 2**32 - 1, integer=True),
        "initial_spin_temperature": _num(0.0, math.inf, hi_open=True),
    }


@dataclass(frozen=True)
class Numerics:
    """Numerical choices; None means the engine's documented default."""

    contact_time: float | None = None
    steps_per_contact: float | None = None
    skin: float | None = None
    neighbor_capacity: int | None = None
    dtype: str = "float64"
    chunk_time: float | None = None
    checkpoint_interval: float | None = None
    stepping: str = "windowed"
    ed_tc: float | None = None
    ed_kicks: float | None = None

    _checks = {
        "contact_time": _num(0.0, math.inf, lo_open=True, hi_open=True, optional=True, doc="normal contact duration t_n"),
        "steps_per_contact": _num(1.0, math.inf, hi_open=True, optional=True, doc="t_n / dt"),
        "skin": _num(0.0, math.inf, lo_open=True, hi_open=True, optional=True, doc="neighbour-list skin [diameters]"),
        "neighbor_capacity": _num(1, math.inf, integer=True, optional=True, doc="neighbours per particle"),
        "chunk_time": _num(0.0, math.inf, lo_open=True, hi_open=True, optional=True),
        "checkpoint_interval": _num(0.0, math.inf, lo_open=True, hi_open=True, optional=True),
        "ed_tc": _num(0.0, 1.0, optional=True, doc="ed engine: TC-model time t_c [mean free times]"),
        "ed_kicks": _num(0.0, 1e3, lo_open=True, optional=True, doc="ed engine: driving kicks per disc per mean free time"),
    }
    _choices = {"dtype": ("float64", "float32"), "stepping": ("windowed", "uniform")}

    def changed(self, keys) -> list[str]:
        """The keys among ``keys`` set to something other than the default (for reporting
        knobs an engine ignores, e.g. a DSMC run given a soft-sphere contact_time)."""
        default = Numerics()
        return [k for k in keys if getattr(self, k) != getattr(default, k)]


# the [numerics] keys only the soft-sphere engine reads: DSMC and ED record them as ignored
SOFT_SPHERE_NUMERICS = ("contact_time", "steps_per_contact", "skin", "neighbor_capacity", "stepping")


SECTIONS = {"particles": Particles, "collision": Collision, "driving": Driving, "protocol": Protocol, "numerics": Numerics}


@dataclass(frozen=True)
class Scene:
    particles: Particles
    collision: Collision
    driving: Driving = field(default_factory=Driving)
    protocol: Protocol = field(default_factory=Protocol)
    numerics: Numerics = field(default_factory=Numerics)
    name: str = "scene"

    def replace(self, **overrides) -> "Scene":
        """A copy with ``section.key`` overrides, e.g. ``replace(**{"particles.N": 1000})``; validated."""
        data = self.to_dict()
        for dotted, value in overrides.items():
            section, _, key = dotted.partition(".")
            if section not in SECTIONS or not key:
                raise ParameterError(f"unknown scene key {dotted!r}{_suggest_key(dotted)}")
            data.setdefault(section, {})[key] = value
        return scene_from_dict(data, name=self.name)

    def to_dict(self) -> dict:
        return {s: {k: v for k, v in dataclasses.asdict(getattr(self, s)).items() if v is not None} for s in SECTIONS}

    def to_toml(self) -> str:
        """TOML text that ``scene_from_toml`` reads back to an equal scene."""
        lines = [f"# roughgas scene: {self.name}"]
        for s, values in self.to_dict().items():
            lines.append(f"\n[{s}]")
            for k, v in values.items():
                lines.append(f"{k} = {_toml_value(v)}")
        return "\n".join(lines) + "\n"

    @property
    def meanfield_params(self):
        """The matching roughgas.meanfield.MeanFieldParams."""
        from ..meanfield import MeanFieldParams

        p, c = self.particles, self.collision
        return MeanFieldParams(
            normal_restitution=c.normal_restitution,
            max_tangential_restitution=c.max_tangential_restitution,
            friction=c.friction,
            area_fraction=p.area_fraction,
            driving_amplitude=self.driving.xi0,
            diameter=p.diameter,
            mass=p.mass,
            inertia_factor=p.inertia_factor,
        )


def _suggest_key(key: str) -> str:
    """'; did you mean 'particles.N'?' for a key given without (or with a wrong) section."""
    import difflib

    dotted = [f"{s}.{f.name}" for s, cls in SECTIONS.items() for f in dataclasses.fields(cls)]
    bare = key.rpartition(".")[2]
    exact = [d for d in dotted if d.rpartition(".")[2] == bare]
    close = exact or difflib.get_close_matches(key, dotted, n=3, cutoff=0.6) or difflib.get_close_matches(
        bare, [d.rpartition(".")[2] for d in dotted], n=1)
    if close and "." not in close[0]:
        close = [d for d in dotted if d.endswith("." + close[0])]
    if not close:
        return "; keys are 'section.key' with sections " + ", ".join(SECTIONS)
    return "; did you mean " + " or ".join(repr(c) for c in close) + "?"


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return '"inf"' if math.isinf(v) else repr(v)
    return f'"{v}"'


def _coerce(section: str, key: str, value, spec: dict):
    name = f"[{section}] {key}"
    if value is None and spec["optional"]:
        return None
    if isinstance(value, str) and spec["inf"] and value.strip().lower() in ("inf", "infinity"):
        value = math.inf
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name} = {value!r} must be a number")
    if spec["integer"]:
        if isinstance(value, float) and not value.is_integer():
            raise ParameterError(f"{name} = {value!r} must be an integer")
        value = int(value)
    else:
        value = float(value)
    check_range(name, value, spec["lo"], spec["hi"], low_open=spec["lo_open"], high_open=spec["hi_open"], allow_inf=spec["inf"])
    return value


def scene_from_dict(data: dict, name: str = "scene") -> Scene:
    """Build and validate a Scene from nested dicts (as parsed from TOML)."""
    unknown = set(data) - set(SECTIONS)
    if unknown:
        raise ParameterError(f"unknown scene table(s) {sorted(unknown)}; allowed: {list(SECTIONS)}")
    parts = {}
    for section, cls in SECTIONS.items():
        values = dict(data.get(section, {}))
        fields = {f.name: f for f in dataclasses.fields(cls)}
        bad = set(values) - set(fields)
        if bad:
            import difflib

            from ..parameters import BY_SHORT

            means = [f"{k!r} means {BY_SHORT[k].name!r}" for k in sorted(bad) if k in BY_SHORT]
            means += [f"{k!r}: did you mean {c[0]!r}?" for k in sorted(bad) if k not in BY_SHORT
                      for c in [difflib.get_close_matches(k, list(fields), n=1)] if c]
            raise ParameterError(f"unknown key(s) {sorted(bad)} in [{section}]; allowed: {sorted(fields)}"
                                 + (f" ({'; '.join(means)})" if means else ""))
        missing = [f.name for f in fields.values() if f.default is dataclasses.MISSING and f.name not in values]
        if missing:
            raise ParameterError(f"[{section}] is missing required key(s) {missing}")
        checks = cls._checks
        choices = getattr(cls, "_choices", {})
        for k, v in values.items():
            if k in checks:
                values[k] = _coerce(section, k, v, checks[k])
            elif k in choices and v not in choices[k]:
                raise ParameterError(f"[{section}] {k} = {v!r} is not one of {list(choices[k])}")
        parts[section] = cls(**values)
    scene = Scene(**parts, name=name)
    pr = scene.protocol
    if pr.sample_interval > pr.duration:
        raise ParameterError(f"[protocol] sample_interval = {pr.sample_interval:g} exceeds duration = {pr.duration:g}")
    return scene


def scene_from_toml(text: str, name: str = "scene") -> Scene:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"scene {name!r} is not valid TOML: {exc}") from None
    return scene_from_dict(data, name=name)


def _packaged():
    return resources.files(__name__)


def list_scenes() -> list[str]:
    """Names of the scenes shipped with the package."""
    return sorted(p.name[: -len(".toml")] for p in _packaged().iterdir() if p.name.endswith(".toml"))


def load_scene(name_or_path) -> Scene:
    """A Scene from a TOML path or a packaged scene name (see ``list_scenes``)."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise FileNotFoundError(f"scene file {str(path)!r} not found")
        return scene_from_toml(path.read_text(), name=path.stem)
    res = _packaged() / f"{name_or_path}.toml"
    if not res.is_file():
        import difflib

        names = list_scenes()
        close = difflib.get_close_matches(str(name_or_path), names, n=3, cutoff=0.5)
        hint = ("did you mean " + " or ".join(repr(c) for c in close) + "? ") if close else ""
        raise ParameterError(f"no scene named {str(name_or_path)!r} (nor a file of that name); {hint}"
                             f"`roughgas scenes` lists all {len(names)}")
    return scene_from_toml(res.read_text(), name=str(name_or_path))


__all__ = [
    "Scene", "Particles", "Collision", "Driving", "Protocol", "Numerics",
    "scene_from_dict", "scene_from_toml", "load_scene", "list_scenes", "MAX_AREA_FRACTION",
]
