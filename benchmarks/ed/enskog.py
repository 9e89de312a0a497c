"""Collision frequency of the elastic smooth ED gas against Enskog's nu = 2 n sigma chi sqrt(pi T / m).

chi = (1 - 7 phi/16)/(1 - phi)^2 (the package's ``meanfield.pair_correlation``). Lattice start,
10 time units to forget it, then ``duration`` time units counted (energy is conserved, so T is
exact). The count's relative error is ~ 1/sqrt(C) (C collisions; correlations raise it slightly).
Writes benchmarks/ed/enskog.json.

    PYTHONPATH=src python benchmarks/ed/enskog.py
"""

import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
from test_ed import _advance, _enskog, _gas  # noqa: E402

from roughgas.meanfield import pair_correlation  # noqa: E402

rows = []
for phi, N, duration in [(0.34, 11025, 40.0), (0.34, 2000, 40.0), (0.05, 11025, 300.0), (0.05, 2000, 400.0)]:
    box, pos, vel, w = _gas(N, phi, seed=4)
    _advance(pos, vel, w, [10.0], box)
    T = 0.5 * np.sum(vel**2) / N
    _, c, _ = _advance(pos, vel, w, [duration], box)
    nu = 2.0 * c["collisions"] / (N * duration)
    rows.append(dict(phi=phi, N=N, duration=duration, chi=float(pair_correlation(phi)), collisions=int(c["collisions"]),
                     nu=nu, nu_enskog=_enskog(phi, T), ratio=nu / _enskog(phi, T),
                     count_error=1.0 / math.sqrt(c["collisions"])))
    print(json.dumps(rows[-1]), flush=True)
Path(__file__).with_name("enskog.json").write_text(json.dumps(rows, indent=1))
