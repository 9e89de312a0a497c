"""The TC guard's default against no guard at phi = 0.34: steady state and guarded collisions.

Scenes paper-fig3-rn0.5 (r_n = 0.5, the most dissipative paper scene) and paper-fig2-rtm0.4
(r_n = 0.95) at N = 2000, 100 time units, ed_tc = 0 (no guard), the default 1e-5 and 1e-3 mean
free times; the steady state over the last half. Writes benchmarks/ed/tc.json.

    PYTHONPATH=src python benchmarks/ed/tc.py
"""

import json
import os
from pathlib import Path

from roughgas import ed
from roughgas.output import measured_steady_state
from roughgas.scenes import load_scene

rows = []
for name in ("paper-fig3-rn0.5", "paper-fig2-rtm0.4"):
    for tc in (0.0, ed.DEFAULT_TC, 1e-3):
        sc = load_scene(name).replace(**{"particles.N": 2000, "protocol.duration": 100.0, "numerics.ed_tc": tc})
        r = ed.run(sc)
        s = measured_steady_state(r)
        rows.append(dict(scene=name, ed_tc=tc, T_tr=s["T_tr"], T_tr_err=s["T_tr_err"], R=s["R"], R_err=s["R_err"],
                         collisions=r.info["collisions"], guarded_collisions=r.info["guarded_collisions"]))
        print(json.dumps(rows[-1]), flush=True)
Path(__file__).with_name("tc.json").write_text(json.dumps(dict(N=2000, duration=100.0, load1=os.getloadavg()[0],
                                                               rows=rows), indent=1))
