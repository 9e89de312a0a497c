"""roughgas.parameters: one table of physical parameters that every check and flag reads.

Each parameter's range is probed just outside and on its bounds through every consumer (the
MF parameters, the scene tables, the theory and sweep flags): all must agree with the table,
which is what "ranges checked in one place" means in practice.
"""

import math

import pytest

from roughgas import ParameterError
from roughgas import fit as F
from roughgas import sweep as S
from roughgas.cli import main
from roughgas.meanfield import MeanFieldParams
from roughgas.parameters import BY_SHORT, PARAMETERS, get
from roughgas.scenes import load_scene


def outside(p):
    """A value just outside each finite bound (or on an open one)."""
    vals = []
    if math.isfinite(p.low):
        vals.append(p.low if p.low_open else p.low - 0.1)
    if math.isfinite(p.high):
        vals.append(p.high if p.high_open else p.high + 0.1)
    return vals


@pytest.mark.parametrize("p", PARAMETERS, ids=lambda p: p.short)
def test_every_consumer_applies_the_tables_range(p, capsys):
    scene = load_scene("demo")
    key = f"{p.section}.{'xi0' if p.name == 'driving_amplitude' else p.name}"
    for v in outside(p):
        with pytest.raises(ParameterError, match=p.name):
            MeanFieldParams(**{"normal_restitution": 0.9, "max_tangential_restitution": 0.0, p.name: v})
        with pytest.raises(ParameterError, match=key.split(".")[1]):
            scene.replace(**{key: v})
        assert main(["theory", f"--{p.short}", repr(v)]) == 2
        err = capsys.readouterr().err
        assert p.name in err and p.interval.split(" ")[0] in err.replace(" (inf allowed)", ""), err
    # the bounds themselves, where closed, are accepted everywhere
    for v, closed in ((p.low, not p.low_open), (p.high, not p.high_open)):
        if closed and math.isfinite(v):
            MeanFieldParams(**{"normal_restitution": 0.9, "max_tangential_restitution": 0.0, p.name: v})
            scene.replace(**{key: v})


def test_fit_and_sweep_names_come_from_the_table():
    assert all(BY_SHORT[s].name == f for s, f in F._FIELDS.items())
    assert S._FIELDS == {p.short: p.name for p in PARAMETERS}
    assert get("rtm") is get("max_tangential_restitution")
    with pytest.raises(ParameterError, match="rn, rtm, mu"):
        get("zeta")
    # sweep grids are checked against the same ranges, naming the values outside them
    with pytest.raises(ParameterError, match=r"--mu: mu value\(s\) -1 outside"):
        S.parse_grid("-1,0.5,inf", "mu")
