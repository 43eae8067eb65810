"""Benchmarks (make bench): the camera in the reactive loop (issue 33), the planner not told
(`evaluation.sensing`): on 20 boxes dropped on the seed plan's hand path (successes,
contacts, final hand error, how soon the camera's answer came, perception and latency;
out/sensing_bench.json), and on the 20 scenarios of five boxes dropped, five dropped and
taken away, five slid across the table and five spheres swung into the path
(out/reactive_bench.json); both printed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from factorgraph_planner.evaluation.sensing import drop_runs, drop_summary, reactive_runs, reactive_summary
from factorgraph_planner.scene import Scene
from tests.conftest import SCENES

pytestmark = pytest.mark.benchmark

OUT = Path("out")


def _run_and_record(benchmark, runs, summarise, out_name: str) -> dict:
    """Run `runs(seed scene)` (its constant-velocity prior, as `icub_table_react.yaml`'s)
    once under the benchmark, write its rows and `summarise(rows)`
    to out/<out_name>.json, print the summary; returns it."""
    benchmark.group = "sensing"
    rows: list = []
    # the constant-velocity prior, as the react scene
    seed = Scene.load(SCENES / "icub_table_reach.yaml").with_updates(prior="constant_velocity")
    benchmark.pedantic(lambda: rows.extend(runs(seed)),
                       rounds=1, iterations=1)
    summary = summarise(rows)
    OUT.mkdir(exist_ok=True)
    (OUT / f"{out_name}.json").write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    print(f"\n{out_name}: {json.dumps(summary)}")
    return summary


def test_dropped_boxes_seen_by_the_camera(benchmark):
    summary = _run_and_record(benchmark, drop_runs, drop_summary, "sensing_bench")
    benchmark.extra_info.update(summary)
    assert summary["runs"] == 20


def test_dropped_removed_slid_and_swung_seen_by_the_camera(benchmark):
    # the 20 scenarios of `scenarios.reactive_scenarios` (five of each kind), the planner not
    # told; the executed motion checked against the true, moving world
    summary = _run_and_record(benchmark, reactive_runs, reactive_summary, "reactive_bench")
    benchmark.extra_info.update(summary["all"])
    assert summary["all"]["runs"] == 20 and all(summary[k]["runs"] == 5 for k in ("dropped", "removed",
                                                                                  "slid", "swung"))
