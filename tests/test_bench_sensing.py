"""Benchmark (make bench): the camera in the reactive loop (issue 33) on 20 boxes dropped on
the seed plan's hand path, the planner not told (`evaluation.sensing`): successes, contacts,
final hand error, how soon the camera's answer came, perception and latency; written to
out/sensing_bench.json and printed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from factorgraph_planner.evaluation.sensing import drop_runs, drop_summary
from factorgraph_planner.scene import Scene
from tests.conftest import SCENES

pytestmark = pytest.mark.benchmark

OUT = Path("out")


def test_dropped_boxes_seen_by_the_camera(benchmark):
    benchmark.group = "sensing"
    rows: list = []
    benchmark.pedantic(lambda: rows.extend(drop_runs(Scene.load(SCENES / "icub_table_reach.yaml"))),
                       rounds=1, iterations=1)
    summary = drop_summary(rows)
    OUT.mkdir(exist_ok=True)
    (OUT / "sensing_bench.json").write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    print(f"\nsensing: {summary}")
    benchmark.extra_info.update(summary)
    assert summary["runs"] == 20
