"""Generated replanning scenarios: the seed plan with an obstacle dropped on its path.

Used by the replanning benchmarks and tests. An event is a time (s) and a box placed on
the planned hand path some time ahead of it, not touching the robot at the event time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from factorgraph_planner.planning.problem import PlanResult, TrajectoryProblem
from factorgraph_planner.scene import BoxObstacle


@dataclass(frozen=True)
class ReplanScenario:
    """At `t_event` seconds `box` appears (root frame)."""

    t_event: float
    box: BoxObstacle


def drop_scenarios(problem: TrajectoryProblem, plan: PlanResult, n: int = 20, size: float = 0.05,
                   times=(0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0),
                   leads=(0.6, 1.0, 1.4, 1.8, 2.2, 2.6)) -> list[ReplanScenario]:
    """Up to n scenarios: for each event time and lead, a cube of `size` metres centred on
    the hand's planned position `lead` seconds after the event; kept if the robot at the
    event time is clear of it by the scene's clearance."""
    traj = plan.trajectory
    out = []
    for t in times:
        q_now = traj.q[int(np.searchsorted(traj.t, t))]
        for lead in leads:
            t_box = t + lead
            if t_box >= traj.t[-1] - 0.3:
                continue
            centre = problem.robot.frame_position(traj.q[int(np.searchsorted(traj.t, t_box))])
            box = BoxObstacle(type="box", name=f"drop_{t:.1f}_{lead:.1f}", size=(size,) * 3,
                              position=tuple(np.round(centre, 4).tolist()))
            scene = problem.scene.model_copy(update={"obstacles": list(problem.scene.obstacles) + [box]})
            d, _, obs = problem.world.with_scene(scene).distance(q_now)
            if d > problem.scene.planning.clearance + 0.01:
                out.append(ReplanScenario(float(t), box))
            if len(out) == n:
                return out
    return out


HELD_OUT_SETS = {
    # not the 20 benchmark scenarios the replanner's settings were chosen on: other leads,
    # a larger and a smaller box at other event times (other_leads was also looked at while
    # choosing run 12's damping, BENCHMARKS.md: it is the less held out of the three)
    "other_leads": {"size": 0.05, "leads": (0.8, 1.2, 1.6, 2.0, 2.4)},
    "larger_box": {"size": 0.07, "times": (0.75, 1.25, 1.75, 2.25, 2.75), "leads": (0.7, 1.1, 1.5, 1.9, 2.3)},
    "smaller_box": {"size": 0.035, "times": (0.75, 1.25, 1.75, 2.25, 2.75), "leads": (0.9, 1.3, 1.7, 2.1)},
}


def held_out_scenarios(problem: TrajectoryProblem, plan: PlanResult) -> dict[str, list[ReplanScenario]]:
    """Every scenario of each `HELD_OUT_SETS` entry (53 on the seed plan), by set name."""
    return {name: drop_scenarios(problem, plan, n=1000, **kw) for name, kw in HELD_OUT_SETS.items()}
