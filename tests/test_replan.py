"""The iSAM2 replanner: a moved target mid-reach is handled by an update (issue 5 is still
open: the update-time goal and the reactive PyBullet run are not there yet)."""

from __future__ import annotations

import numpy as np

from factorgraph_planner.problem import TrajectoryProblem
from factorgraph_planner.replan import Replanner


def test_moved_target_is_reached_after_an_update(seed_scene):
    # the seed scene with the idle right arm held away from the hip: hanging at zero it sits
    # 6.5 mm from the hip, and the updates' torso motion pushes it through (issue 5's note)
    scene = seed_scene.model_copy(update={"robot": seed_scene.robot.model_copy(
        update={"fixed": {"r_shoulder_roll": 0.35, "r_elbow": 0.6}})})
    problem = TrajectoryProblem.from_scene(scene)
    seed_plan = problem.solve()
    assert seed_plan.success
    robot = problem.robot
    replanner = Replanner(problem, initial=seed_plan)
    new_target = np.asarray(seed_scene.target.position) + np.array([0.0, 0.05, 0.0])  # pushed 5 cm
    update = replanner.update(1.5, target=new_target)
    assert update.trajectory.t[0] == 1.5
    # the executed part is kept: the remaining trajectory starts where the plan was at 1.5 s
    k = int(np.searchsorted(seed_plan.trajectory.t, 1.5))
    assert np.allclose(update.trajectory.q[0], seed_plan.trajectory.q[k - 1:k + 1].mean(axis=0), atol=0.02)
    assert update.success, update.check.reasons
    assert np.linalg.norm(robot.frame_position(update.trajectory.q[-1]) - new_target) <= 0.01
    assert replanner.scene.target.position == tuple(new_target)
