"""Shared helpers of the simulator benchmarks: machine facts, tables, JSON results."""

from __future__ import annotations

import json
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


def markdown_table(rows: list[dict], columns: list[tuple[str, str]]) -> str:
    """Markdown table: columns = [(key, header)], numbers shown with 4 significant digits."""
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    lines = ["| " + " | ".join(h for _, h in columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        lines.append("| " + " | ".join(fmt(r.get(k, "")) for k, _ in columns) + " |")
    return "\n".join(lines) + "\n"


def save(name: str, data: dict, table: str) -> None:
    from roughgas.io import write_json_atomic, write_text_atomic

    write_json_atomic(HERE / f"{name}.json", data)
    write_text_atomic(HERE / f"{name}.md", table)
