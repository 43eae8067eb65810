"""Benchmark (make bench): the generated scenes (40 table scenes, 21 shelf gaps, cubbies and
clutter; `generated_scenes`, fixed seeds) planned with both GP priors: verified count and
the medians of solve time and mean squared jerk per set, written to out/smooth_bench.json
and printed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from factorgraph_planner.evaluation.generated_scenes import hard_scenes, table_scenes
from factorgraph_planner.evaluation.smoothness import plan_scenes, summary

pytestmark = pytest.mark.benchmark

OUT = Path("out")


@pytest.mark.parametrize("prior", ["constant_acceleration", "constant_velocity"])
def test_generated_scenes(benchmark, prior):
    benchmark.group = "smoothness"
    sets = {"table": table_scenes(), "hard": hard_scenes()}
    results: dict = {}

    def run_all():
        results.update({name: plan_scenes(scenes, prior) for name, scenes in sets.items()})

    benchmark.pedantic(run_all, rounds=1, iterations=1)
    OUT.mkdir(exist_ok=True)
    out = {name: {"summary": summary(rows), "rows": rows} for name, rows in results.items()}
    (OUT / f"smooth_bench_{prior}.json").write_text(json.dumps(out, indent=1))
    for name, data in out.items():
        print(f"\n{prior} {name}: {data['summary']}")
        benchmark.extra_info[name] = data["summary"]
    # a plan the check verified never exceeds a torque limit
    assert all(r["max_torque_ratio"] <= 1.0 + 1e-3 for rows in results.values() for r in rows if r["success"])
