"""Print the table of a pytest-benchmark JSON file: wall time of solve() and the
planner's own solve_time_s (graph building, optimization, interpolation)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from rich.console import Console
from rich.table import Table


def main(path: str) -> None:
    """Print one row per benchmark of the JSON file at `path`."""
    data = json.loads(Path(path).read_text())
    table = Table(title=f"benchmarks ({data['machine_info'].get('cpu', {}).get('brand_raw', '?')})")
    for col in (
        "group",
        "benchmark",
        "median solve() s",
        "solve_time_s",
        "verify s",
        "iterations",
        "attempts",
        "success",
    ):
        table.add_column(col)
    others = []
    for b in sorted(data["benchmarks"], key=lambda b: (b["group"] or "", b["name"])):
        x = b["extra_info"]
        if "solve_time_s" not in x:
            others.append(b)
            continue
        table.add_row(
            b["group"] or "",
            b["name"].removeprefix("test_"),
            f"{b['stats']['median']:.3f}",
            f"{x.get('solve_time_s', float('nan')):.3f}",
            f"{x.get('verify_time_s', float('nan')):.3f}",
            str(x.get("iterations", "")),
            str(x.get("attempts", "")),
            str(x.get("success", "")),
        )
    console = Console(width=160)
    console.print(table)
    for b in others:
        console.print(f"{b['group']} / {b['name']}: " + ", ".join(
            f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}" for k, v in b["extra_info"].items()))


if __name__ == "__main__":
    main(sys.argv[1])
