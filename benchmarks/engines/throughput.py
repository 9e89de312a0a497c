"""DSMC throughput: collisions per second after compilation, single scenes and vmapped batches.

    python benchmarks/engines/throughput.py      # writes throughput.md and results/throughput.json

Each configuration runs once to compile, then again timed (wall clock and process CPU time;
the machine is shared, so CPU time per collision is the steadier number). Scene:
paper-fig2-rtm0.4 (r_n = 0.95, r_t^m = 0.4, mu = 0.5, phi = 0.34) for 10 time units.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main():
    import roughgas  # noqa: F401
    from roughgas import dsmc
    from roughgas.io import write_json_atomic, write_text_atomic
    from roughgas.scenes import load_scene

    rows = []
    for N, B, dtf, dtype in ((1000, 1, 0.5, "float64"), (11025, 1, 0.5, "float64"), (11025, 1, 1.0, "float64"),
                             (11025, 1, 0.5, "float32"), (11025, 8, 0.5, "float64"), (1000, 32, 0.5, "float64")):
        scenes = [load_scene("paper-fig2-rtm0.4").replace(**{
            "particles.N": N, "protocol.duration": 10.0, "protocol.equilibration_time": 0.0,
            "protocol.seed": s, "numerics.dtype": dtype}) for s in range(B)]
        dsmc.run_batch(scenes, dt_factor=dtf)
        w0, c0 = time.perf_counter(), time.process_time()
        res = dsmc.run_batch(scenes, dt_factor=dtf)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        coll = sum(int(r.collisions[-1]) for r in res)
        rows.append({"N": N, "batch": B, "dt_factor": dtf, "dtype": dtype, "collisions": coll, "wall_s": wall, "cpu_s": cpu,
                     "collisions_per_s": coll / wall, "collisions_per_cpu_s": coll / cpu,
                     "loadavg": os.getloadavg()[0]})
        print(rows[-1], flush=True)
    write_json_atomic(HERE / "results" / "throughput.json", {"rows": rows})
    lines = ["| N | batch | dt_factor | dtype | collisions | wall s | collisions/s (wall) | collisions per CPU s | load avg |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['N']} | {r['batch']} | {r['dt_factor']:g} | {r['dtype']} | {r['collisions']:.3g} | {r['wall_s']:.2f} | "
                     f"{r['collisions_per_s']:.3g} | {r['collisions_per_cpu_s']:.3g} | {r['loadavg']:.1f} |")
    write_text_atomic(HERE / "throughput.md", "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
