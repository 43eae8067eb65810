"""Replanning benchmark (`make bench`): on generated scenarios (the seed plan with a box
dropped on its path), the iSAM2 update against planning the same changed problem from
scratch, with the success rate of both. Figures go to extra_info and BENCHMARKS.md. The
first two are the constant-velocity prior's (`cv_plan`), the third the jerk prior's."""

from __future__ import annotations

import numpy as np
import pytest

from factorgraph_planner.evaluation.scenarios import drop_scenarios, held_out_scenarios
from factorgraph_planner.planning.problem import TrajectoryProblem
from factorgraph_planner.planning.replan import Replanner, scratch_problem
from factors.gp import interpolate

pytestmark = pytest.mark.benchmark

# the default replanner (proximal steps, Dogleg twin, detours), the same without detours,
# and iSAM2's Dogleg alone (6 steps, 2 guided detours; the previous default) for comparison
VARIANTS = {
    "local": {"detours": 0},
    "default": {},
    "dogleg": {"optimizer": "dogleg", "max_iterations": 6, "detours": 2},
}
# every scenario is updated (and planned from scratch) this many times, the rounds in turn
# over the scenarios; its time is the median of its rounds (the same computation each time,
# bit for bit): a few seconds' burst of this host's noise then moves one round, not the figure
ROUNDS = 3


def _fresh_problem(cv_scene, robot, world, cv_problem) -> TrajectoryProblem:
    """The seed problem again, with its own world (the replanner adds obstacles to it)."""
    return TrajectoryProblem.from_scene(cv_scene, robot=robot, world=world.with_scene(cv_scene),
                                        spheres=cv_problem.spheres)


def _from_scratch(cv_problem, cv_plan, scn):
    """The scenario's changed problem planned from scratch at the planned state of its event."""
    ctx = cv_problem.context
    x_now = interpolate(ctx.times, cv_plan.support_states, np.array([scn.t_event]), ctx.qc)[0]
    return scratch_problem(cv_problem, x_now, scn.t_event, [scn.box]).solve()


def _per_scenario(times: np.ndarray) -> np.ndarray:
    """A scenario's time: its median over the rounds (times (rounds, scenarios))."""
    return np.median(times, axis=0)


def test_replan_vs_scratch(benchmark, cv_scene, robot, world, cv_plan, cv_problem):
    benchmark.group = "replanning"
    scenarios = drop_scenarios(cv_problem, cv_plan, n=20)
    S, V = len(scenarios), len(VARIANTS)
    # per round and scenario: each variant's update time, verdict and wall time with the
    # check; the plan from scratch's time and verdict
    upd, ok, wall = np.zeros((ROUNDS, S, V)), np.zeros((ROUNDS, S, V), bool), np.zeros((ROUNDS, S, V))
    scratch, scratch_ok = np.zeros((ROUNDS, S)), np.zeros((ROUNDS, S), bool)

    def run_all():
        for r in range(ROUNDS):  # the rounds in turn over the scenarios, not back to back
            for s, scn in enumerate(scenarios):
                for v, options in enumerate(VARIANTS.values()):
                    p = _fresh_problem(cv_scene, robot, world, cv_problem)
                    replanner = Replanner(p, initial=cv_plan, **options)
                    update = replanner.update(scn.t_event, add_obstacles=[scn.box])
                    upd[r, s, v], ok[r, s, v] = update.update_time_s, update.success
                    wall[r, s, v] = update.update_time_s + update.verify_time_s
                fresh = _from_scratch(cv_problem, cv_plan, scn)
                scratch[r, s], scratch_ok[r, s] = fresh.report["solve_time_s"], fresh.success

    benchmark.pedantic(run_all, rounds=1, iterations=1)
    scratch_s = _per_scenario(scratch)
    changed = (ok != ok[:1]).any(axis=(0, 2)) | (scratch_ok != scratch_ok[:1]).any(axis=0)
    info = {
        "scenarios": S,
        "rounds": ROUNDS,
        "median_scratch_s": float(np.median(scratch_s)),
        "mean_scratch_s": float(np.mean(scratch_s)),
        "scratch_successes": int(scratch_ok.all(axis=0).sum()),  # verified in every round
        "verdict_changes": int(changed.sum()),  # scenarios not judged alike in every round
    }
    for v, tag in enumerate(VARIANTS):
        times = _per_scenario(upd[:, :, v])
        info |= {
            f"median_update_{tag}_s": float(np.median(times)),
            f"median_update_{tag}_per_round_s": [float(x) for x in np.median(upd[:, :, v], axis=1)],
            f"mean_update_{tag}_s": float(np.mean(times)),
            f"max_update_{tag}_s": float(np.max(times)),
            f"speedup_{tag}": float(np.median(scratch_s) / np.median(times)),
            f"update_successes_{tag}": int(ok[:, :, v].all(axis=0).sum()),
            f"median_wall_{tag}_s": float(np.median(_per_scenario(wall[:, :, v]))),  # with the check
        }
    benchmark.extra_info.update(info)
    print(benchmark.extra_info)
    assert S == 20


def test_replan_on_held_out_scenarios(benchmark, cv_scene, robot, world, cv_plan, cv_problem):
    # the default replanner and planning from scratch on the scenarios its settings were not
    # chosen on (`scenarios.HELD_OUT_SETS`): success per set, update and scratch medians
    # (each scenario's time the median of its ROUNDS rounds)
    benchmark.group = "replanning"
    sets = held_out_scenarios(cv_problem, cv_plan)
    # per set: (rounds, scenarios, 5) of update time, verdict, wall time, scratch time, verdict
    rows = {name: np.zeros((ROUNDS, len(scenarios), 5)) for name, scenarios in sets.items()}

    def run_all():
        for r in range(ROUNDS):
            for name, scenarios in sets.items():
                for s, scn in enumerate(scenarios):
                    p = _fresh_problem(cv_scene, robot, world, cv_problem)
                    update = Replanner(p, initial=cv_plan).update(scn.t_event, add_obstacles=[scn.box])
                    fresh = _from_scratch(cv_problem, cv_plan, scn)
                    rows[name][r, s] = (update.update_time_s, update.success,
                                        update.update_time_s + update.verify_time_s,
                                        fresh.report["solve_time_s"], fresh.success)

    benchmark.pedantic(run_all, rounds=1, iterations=1)
    info = {"rounds": ROUNDS}
    for name, a in rows.items():
        info |= {
            f"{name}_scenarios": a.shape[1],
            f"{name}_update_successes": int((a[:, :, 1] > 0).all(axis=0).sum()),  # in every round
            f"{name}_scratch_successes": int((a[:, :, 4] > 0).all(axis=0).sum()),
            f"{name}_median_update_s": float(np.median(_per_scenario(a[:, :, 0]))),
            f"{name}_median_update_wall_s": float(np.median(_per_scenario(a[:, :, 2]))),
            f"{name}_median_scratch_s": float(np.median(_per_scenario(a[:, :, 3]))),
        }
    benchmark.extra_info.update(info)
    print(benchmark.extra_info)
    assert sum(a.shape[1] for a in rows.values()) == sum(len(s) for s in sets.values()) >= 50


def test_replan_with_the_jerk_prior(benchmark, seed_scene, robot, world):
    # the jerk prior's seed plan and its own scenarios (20 drops, the held-out sets): the
    # default replanner (its prior's REPLAN_SETTINGS: updates at the reaction weight) per
    # set, on the 20 drops also at the planning weight (gp_scale 1) and from scratch (once);
    # success (in every round), median update and the reactions' median mean squared jerk
    benchmark.group = "replanning"

    def jerk_problem(spheres=None):
        return TrajectoryProblem.from_scene(seed_scene, robot=robot, world=world.with_scene(seed_scene),
                                            spheres=spheres, prior="constant_acceleration")

    problem = jerk_problem()
    plan = problem.solve()
    assert plan.success
    sets = {"drop": drop_scenarios(problem, plan, n=20)} | held_out_scenarios(problem, plan)
    runs = [(name, "reaction", {}) for name in sets] + [("drop", "planning_weight", {"gp_scale": 1.0})]
    rows = {(name, tag): np.zeros((ROUNDS, len(sets[name]), 3)) for name, tag, _ in runs}

    def run_all():
        for r in range(ROUNDS):
            for name, tag, options in runs:
                for s, scn in enumerate(sets[name]):
                    replanner = Replanner(jerk_problem(problem.spheres), initial=plan, **options)
                    upd = replanner.update(scn.t_event, add_obstacles=[scn.box])
                    rows[name, tag][r, s] = (upd.update_time_s, upd.success, upd.trajectory.mean_sq_jerk())

    benchmark.pedantic(run_all, rounds=1, iterations=1)
    scratch = [_from_scratch(problem, plan, scn) for scn in sets["drop"]]
    info = {"rounds": ROUNDS, "seed_plan_mean_sq_jerk": plan.report["mean_sq_jerk"],
            "drop_scratch_successes": sum(f.success for f in scratch),
            "drop_median_scratch_s": float(np.median([f.report["solve_time_s"] for f in scratch]))}
    for (name, tag), a in rows.items():
        ok = (a[:, :, 1] > 0).all(axis=0)
        info |= {
            f"{name}_{tag}_scenarios": a.shape[1],
            f"{name}_{tag}_successes": int(ok.sum()),
            f"{name}_{tag}_median_update_s": float(np.median(_per_scenario(a[:, :, 0]))),
            f"{name}_{tag}_median_mean_sq_jerk_verified": float(np.median(a[0, ok, 2])) if ok.any() else None,
        }
    benchmark.extra_info.update(info)
    print(benchmark.extra_info)
    assert info["drop_reaction_scenarios"] == 20
