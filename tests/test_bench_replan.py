"""Replanning benchmark (`make bench`): on generated scenarios (the seed plan with a box
dropped on its path), the iSAM2 update against planning the same changed problem from
scratch, with the success rate of both. Figures go to extra_info and BENCHMARKS.md."""

from __future__ import annotations

import numpy as np
import pytest

from factorgraph_planner.problem import TrajectoryProblem
from factorgraph_planner.replan import Replanner
from factorgraph_planner.scenarios import drop_scenarios, held_out_scenarios, scratch_problem
from factors.gp import interpolate

pytestmark = pytest.mark.benchmark

# the default replanner (proximal steps, Dogleg twin, detours), the same without detours,
# and iSAM2's Dogleg alone (6 steps, 2 guided detours; the previous default) for comparison
VARIANTS = {
    "local": {"detours": 0},
    "default": {},
    "dogleg": {"optimizer": "dogleg", "max_iterations": 6, "detours": 2},
}


def _fresh_problem(seed_scene, robot, world, seed_problem) -> TrajectoryProblem:
    """The seed problem again, with its own world (the replanner adds obstacles to it)."""
    return TrajectoryProblem.from_scene(seed_scene, robot=robot, world=world.with_scene(seed_scene),
                                        spheres=seed_problem.spheres)


def _from_scratch(seed_problem, seed_plan, scn):
    """The scenario's changed problem planned from scratch at the planned state of its event."""
    ctx = seed_problem.context
    x_now = interpolate(ctx.times, seed_plan.support_states, np.array([scn.t_event]), ctx.qc)[0]
    return scratch_problem(seed_problem, x_now, scn.t_event, [scn.box]).solve()


def test_replan_vs_scratch(benchmark, seed_scene, robot, world, seed_plan, seed_problem):
    benchmark.group = "replanning"
    scenarios = drop_scenarios(seed_problem, seed_plan, n=20)
    rows = []

    def run_all():
        rows.clear()
        for scn in scenarios:
            row = {}
            for tag, options in VARIANTS.items():
                p = _fresh_problem(seed_scene, robot, world, seed_problem)
                replanner = Replanner(p, initial=seed_plan, **options)
                update = replanner.update(scn.t_event, add_obstacles=[scn.box])
                row[tag] = (update.update_time_s, update.success, update.update_time_s + update.verify_time_s)
            fresh = _from_scratch(seed_problem, seed_plan, scn)
            rows.append((row, fresh.report["solve_time_s"], fresh.success))

    benchmark.pedantic(run_all, rounds=1, iterations=1)
    scratch = np.array([r[1] for r in rows])
    info = {
        "scenarios": len(rows),
        "median_scratch_s": float(np.median(scratch)),
        "mean_scratch_s": float(np.mean(scratch)),
        "scratch_successes": int(sum(r[2] for r in rows)),
    }
    for tag in VARIANTS:
        upd = np.array([r[0][tag][0] for r in rows])
        info |= {
            f"median_update_{tag}_s": float(np.median(upd)),
            f"mean_update_{tag}_s": float(np.mean(upd)),
            f"max_update_{tag}_s": float(np.max(upd)),
            f"speedup_{tag}": float(np.median(scratch) / np.median(upd)),
            f"update_successes_{tag}": int(sum(r[0][tag][1] for r in rows)),
            f"median_wall_{tag}_s": float(np.median([r[0][tag][2] for r in rows])),  # with the check
        }
    benchmark.extra_info.update(info)
    print(benchmark.extra_info)
    assert len(rows) == 20


def test_replan_on_held_out_scenarios(benchmark, seed_scene, robot, world, seed_plan, seed_problem):
    # the default replanner and planning from scratch on the scenarios its settings were not
    # chosen on (`scenarios.HELD_OUT_SETS`): success per set, update and scratch medians
    benchmark.group = "replanning"
    sets = held_out_scenarios(seed_problem, seed_plan)
    rows: dict[str, list] = {}

    def run_all():
        rows.clear()
        for name, scenarios in sets.items():
            for scn in scenarios:
                p = _fresh_problem(seed_scene, robot, world, seed_problem)
                update = Replanner(p, initial=seed_plan).update(scn.t_event, add_obstacles=[scn.box])
                fresh = _from_scratch(seed_problem, seed_plan, scn)
                rows.setdefault(name, []).append((update.update_time_s, update.success,
                                                  update.update_time_s + update.verify_time_s,
                                                  fresh.report["solve_time_s"], fresh.success))

    benchmark.pedantic(run_all, rounds=1, iterations=1)
    info = {}
    for name, r in rows.items():
        a = np.array(r, float)
        info |= {
            f"{name}_scenarios": len(r),
            f"{name}_update_successes": int(a[:, 1].sum()),
            f"{name}_scratch_successes": int(a[:, 4].sum()),
            f"{name}_median_update_s": float(np.median(a[:, 0])),
            f"{name}_median_update_wall_s": float(np.median(a[:, 2])),
            f"{name}_median_scratch_s": float(np.median(a[:, 3])),
        }
    benchmark.extra_info.update(info)
    print(benchmark.extra_info)
    assert sum(len(r) for r in rows.values()) == sum(len(s) for s in sets.values()) >= 50
