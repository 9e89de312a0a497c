"""The CI physics test's mu = 0.1 scene with more soft seeds and a longer window (issue 10, session 8).

tests/test_impulse_ratio_physics.py runs one soft seed per scene for 25 time units; its first scene
(mu = 0.1, r_n = 0.9, r_t^m = 0.4, N = 500) read T_tr 6-8% above DSMC with the co-rotation law and
5.7% with the previous form. This script runs that scene alone with the test's protocol (its
``_scenes``), 6 soft seeds (100, 107, ..., 135) and the test's 8 DSMC seeds, for DURATION time units
(argument, default the test's 25), and prints soft/DSMC - 1 of the window means per seed and their
mean with the error sigma_run / sqrt(6) (sigma_run: the DSMC seeds' spread, one run's error).
Run it from a tree whose law is to be measured:

    PYTHONPATH=src python benchmarks/contact/ci_scene_seeds.py 100

``ci_scene_seeds.txt``: its output for the law before session 8 (c95ffa2) and the co-rotation law
(f1041cd), at 25 and 100 time units (load 1.3-3.4).
"""

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent.parent / "tests"))

import test_impulse_ratio_physics as P  # noqa: E402  (the test's protocol: one definition)
from roughgas import dsmc  # noqa: E402
from roughgas import simulate as sim  # noqa: E402

P.DURATION = float(sys.argv[1]) if len(sys.argv) > 1 else P.DURATION
t0 = time.time()
scenes, t_skip = P._scenes()
s0 = scenes[0]
soft = sim.run_batch([s0.replace(**{"protocol.seed": 100 + 7 * j}) for j in range(6)])
hard = dsmc.run_batch([s0.replace(**{"protocol.seed": 1000 + j}) for j in range(8)], kick_sawtooth=P.KICK_SAWTOOTH)
m = np.array([P._window_means(b, t_skip) for b in hard])
tb, rb = m.mean(0)
st, sr = m.std(0, ddof=1)
ms = np.array([P._window_means(a, t_skip) for a in soft])
print("duration", P.DURATION, "seeds", [100 + 7 * j for j in range(6)])
print("soft T_tr/DSMC-1 per seed", np.round(ms[:, 0] / tb - 1, 4),
      "mean %+.4f +- %.4f (one-run sigma %.4f)" % (ms[:, 0].mean() / tb - 1, st / tb / math.sqrt(6), st / tb))
print("soft R/DSMC-1 per seed", np.round(ms[:, 1] / rb - 1, 4), "mean %+.4f +- %.4f" % (ms[:, 1].mean() / rb - 1,
                                                                                       sr / rb / math.sqrt(6)))
print("wall", time.time() - t0)
