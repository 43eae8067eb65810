"""Benchmarks (make bench): perception of one real Kinect scan (307200 points, read from
disk and segmented) and of the seed scene's simulated depth image."""

from __future__ import annotations

import pytest

from factorgraph_planner.evaluation.perception import evaluate_scan, scans
from tests.conftest import shared_data

pytestmark = pytest.mark.benchmark


def test_kinect_scan(benchmark):
    benchmark.group = "perception"
    paths = scans(shared_data("pointclouds/mosd_learn"))
    results = []

    def run_all():
        results[:] = [evaluate_scan(p) for p in paths]

    benchmark.pedantic(run_all, rounds=3, iterations=1, warmup_rounds=1)
    n = len(results)
    benchmark.extra_info.update(
        scans=n,
        mean_read_s=sum(r.read_s for r in results) / n,
        mean_segment_s=sum(r.segment_s for r in results) / n,
        max_segment_s=max(r.segment_s for r in results),
        mean_per_scan_s=benchmark.stats.stats.median / n,
    )


def test_simulated_seed_scene(benchmark, seed_scene, robot):
    from factorgraph_planner.sim.camera import perceive_scene

    benchmark.group = "perception"
    seen = benchmark.pedantic(lambda: perceive_scene(seed_scene, robot), rounds=3, iterations=1)
    report = seen[2]
    benchmark.extra_info.update(
        render_s=report["render_s"],
        perceive_s=report["perceive_s"],
        segment_s=report["seconds"]["total"],
        sdf_max_error_m=report["sdf_error"]["max_m"],
    )
