"""Machine facts recorded with every benchmark result (shared by the benchmark folders).

Scripts in ``benchmarks/<topic>/`` import it after putting ``benchmarks/`` on ``sys.path``.
"""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path

HERE = Path(__file__).resolve().parent


def machine() -> dict:
    """CPU model, core count, load average, Python / JAX / roughgas versions."""
    import jax

    import roughgas

    cpu = platform.processor()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "loadavg_at_start": os.getloadavg(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jax_backend": jax.default_backend(),
        "roughgas": roughgas.__version__,
        "commit": subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                 cwd=HERE).stdout.strip(),
        # files of src/ that differ from that commit when the benchmark started (shared checkout)
        "src_uncommitted": subprocess.run(["git", "status", "--porcelain", "--", "src"], capture_output=True,
                                          text=True, cwd=HERE).stdout.split("\n")[:-1],
    }
