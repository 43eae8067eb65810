"""The smoothness benchmark: plan every generated scene (`generated_scenes`) with a GP
prior and record what users compare planners by: verified or not (the exact check:
collisions, limits, accelerations, torques), `solve_time_s`, `mean_sq_jerk`, the peak
acceleration and torque ratio."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from factorgraph_planner.geometry.world import World
from factorgraph_planner.planning.problem import TrajectoryProblem
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.robot.spheres import fit_body_spheres
from factorgraph_planner.scene import Scene


def plan_scenes(scenes: list[Scene], prior: str, progress: Callable[[str], None] | None = None) -> list[dict]:
    """One row per scene: name, prior, success, reason, solve_time_s, iterations, mean_sq_jerk,
    max_joint_acceleration, max_torque_ratio, min_clearance_m. The scenes share one robot
    (the first scene's), its body spheres and one exact world (`World.with_scene`)."""
    robot = Robot.from_spec(scenes[0].robot, scenes[0].source)
    spheres = fit_body_spheres(robot)
    base = World(scenes[0], robot)
    rows = []
    for i, scene in enumerate(scenes):
        scene = scene.model_copy(update={"planning": scene.planning.model_copy(update={"prior": prior})})
        world = base.with_scene(scene)
        problem = TrajectoryProblem.from_scene(scene, robot=robot, world=world, spheres=spheres)
        result = problem.solve()
        rep = result.report
        rows.append({
            "scene": scene.name, "prior": prior, "success": bool(result.success), "reason": rep["reason"],
            "solve_time_s": rep["solve_time_s"], "iterations": rep["iterations"],
            "mean_sq_jerk": rep["mean_sq_jerk"],
            "max_joint_acceleration": rep["max_joint_acceleration"],
            "max_torque_ratio": rep["max_torque_ratio"], "min_clearance_m": rep["min_clearance_m"],
        })
        if progress:
            verdict = "verified" if result.success else "FAILED"
            progress(f"{i + 1}/{len(scenes)} {scene.name} {prior}: {verdict}, "
                     f"solve {rep['solve_time_s']:.3f} s, mean_sq_jerk {rep['mean_sq_jerk']:.3g}")
    return rows


def summary(rows: list[dict]) -> dict:
    """Verified count and the medians of solve time and mean squared jerk over all rows,
    and the worst torque ratio and acceleration among the verified ones."""
    ok = [r for r in rows if r["success"]]
    return {
        "scenes": len(rows),
        "verified": len(ok),
        "median_solve_time_s": float(np.median([r["solve_time_s"] for r in rows])),
        "median_mean_sq_jerk": float(np.median([r["mean_sq_jerk"] for r in rows])),
        "max_torque_ratio_verified": max((r["max_torque_ratio"] for r in ok), default=float("nan")),
        "max_joint_acceleration_verified": max((r["max_joint_acceleration"] for r in ok),
                                               default=float("nan")),
    }
