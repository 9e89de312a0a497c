"""Shared helpers of the simulator benchmarks: machine facts, tables, JSON results."""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from _machine import machine  # noqa: E402  (re-exported for the scripts here)

__all__ = ["HERE", "machine", "markdown_table", "save"]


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
