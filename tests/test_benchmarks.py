"""Benchmarks (pytest-benchmark; `make bench`): plan time of the seed scene at 600 and 40
steps, against the number of support states and the number of obstacles.

`solve_time_s` (graph building, optimization, interpolation; no model loading, no
verification) is what the issue's goals are stated in; the benchmark times the whole
`solve()` call, verification included, and records solve_time_s in extra_info.
"""

from __future__ import annotations

import numpy as np
import pytest

from factorgraph_planner.planning.problem import TrajectoryProblem
from factorgraph_planner.scene import BoxObstacle

pytestmark = pytest.mark.benchmark


def _run(benchmark, make_problem, rounds=3, must_succeed=True):
    """Time solve() of a new problem each round (`make_problem()`, built outside the
    timing: a problem keeps its goal IK, which a second solve of it would not pay again,
    and a user's `fgplan plan` does); record the rounds' median `solve_time_s` and the last
    plan's figures, and return its problem. Sweeps record failures instead of stopping (the
    table shows them); the seed-scene benchmarks must succeed."""
    problems, results = [], []

    def setup():
        problems.append(make_problem())
        return (problems[-1],), {}

    def solve(problem):
        results.append(problem.solve())

    benchmark.pedantic(solve, setup=setup, rounds=rounds, iterations=1, warmup_rounds=0)
    result = results[-1]
    benchmark.extra_info.update(
        success=result.success,
        solve_time_s=float(np.median([r.report["solve_time_s"] for r in results])),
        verify_time_s=result.report["verify_time_s"],
        iterations=result.report["iterations"],
        attempts=result.report["attempts"],
        min_clearance_m=result.report["min_clearance_m"],
    )
    benchmark.extra_info["reason"] = result.report["reason"]
    if must_succeed:
        assert all(r.success for r in results), result.report["reason"]
    return problems[-1]


@pytest.mark.parametrize("steps", [600, 40])
def test_seed_scene(benchmark, seed_scene, robot, world, steps):
    benchmark.group = "seed scene"
    scene = seed_scene.with_updates(steps=steps)
    _run(benchmark, lambda: TrajectoryProblem.from_scene(scene, robot=robot, world=world), rounds=5)


@pytest.mark.parametrize("support_states", [10, 20, 40, 70, 100])
def test_support_states(benchmark, seed_scene, robot, world, support_states):
    benchmark.group = "support states"
    _run(benchmark, lambda: TrajectoryProblem.from_scene(seed_scene, robot=robot, world=world,
                                                         support_states=support_states),
         rounds=1, must_succeed=False)


@pytest.mark.parametrize("extra", [0, 2, 4, 8])
def test_obstacles(benchmark, seed_scene, robot, extra):
    """The seed scene plus `extra` small boxes on the far side of the table (out of the way)."""
    from factorgraph_planner.geometry.world import World

    benchmark.group = "obstacles"
    boxes = [
        BoxObstacle(
            type="box", name=f"box{i}", size=(0.05, 0.05, 0.08), position=(-0.55, 0.05 + 0.08 * i, 0.13)
        )
        for i in range(extra)
    ]
    scene = seed_scene.model_copy(update={"obstacles": list(seed_scene.obstacles) + boxes})
    world = World(scene, robot)
    problem = _run(benchmark, lambda: TrajectoryProblem.from_scene(scene, robot=robot, world=world), rounds=1,
                   must_succeed=False)
    assert len(problem.world.obstacles) == 1 + extra and np.isfinite(problem.world.start_clearance()[0])
