"""Benchmark (make bench): risk-aware plans against deterministic ones (issue 34): the seed
scene with its table's height uncertain (1 cm) under both priors, 10 generated table scenes
with every obstacle uncertain by 1 cm per axis, and the same 10 as the depth camera sees them
(their models' sensor covariance); contact fractions over 1000 sampled worlds, solve times
and the posterior's share, written to out/risk_bench.json and printed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from factorgraph_planner.evaluation.generated_scenes import table_scenes
from factorgraph_planner.evaluation.risk import perceived, risk_rows, risk_summary, with_position_std
from factorgraph_planner.scene import Scene
from tests.conftest import SCENES

pytestmark = pytest.mark.benchmark

OUT = Path("out")


def test_risk_aware_plans(benchmark):
    benchmark.group = "risk"
    seed = with_position_std(Scene.load(SCENES / "icub_table_reach.yaml"), (0.0, 0.0, 0.01))
    table = table_scenes(10)
    sets = {"seed_jerk": ([seed], "constant_acceleration"), "seed_cv": ([seed], "constant_velocity"),
            "table_std_1cm": ([with_position_std(s, (0.01,) * 3) for s in table], "constant_acceleration"),
            "table_perceived": (perceived(table), "constant_acceleration")}
    results: dict = {}

    def run_all():
        results.update({name: risk_rows(scenes, prior=prior) for name, (scenes, prior) in sets.items()})

    benchmark.pedantic(run_all, rounds=1, iterations=1)
    OUT.mkdir(exist_ok=True)
    out = {name: {"summary": risk_summary(rows), "rows": rows} for name, rows in results.items()}
    (OUT / "risk_bench.json").write_text(json.dumps(out, indent=1))
    for name, data in out.items():
        print(f"\n{name}: {data['summary']}")
        benchmark.extra_info[name] = data["summary"]
    assert out["seed_jerk"]["summary"]["risk"]["max_contact_fraction"] <= 0.01
