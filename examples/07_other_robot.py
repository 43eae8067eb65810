"""Plan and simulate another robot: a Franka Panda named by its description (from
example-robot-data), reaching past a box on a table; the planner, the exact check and the
simulator are the iCub's, nothing of them is robot-specific."""

import sys
from pathlib import Path

import numpy as np

from factorgraph_planner import Scene, TrajectoryProblem
from factorgraph_planner.sim.simulation import Simulation, execution_verdict

scene = Scene.load(Path(__file__).resolve().parents[1] / "scenes" / "panda_table_reach.yaml")
problem = TrajectoryProblem.from_scene(scene)  # robot: {description: panda, ...}
print(problem.robot.summary())
result = problem.solve()
print("success:", result.success, "|", result.report.reason or "verified")
print(f"solve time {result.report.solve_time_s:.3f} s, "
      f"min clearance {result.check.min_clearance_m * 100:.1f} cm")

with Simulation(scene, problem.robot) as sim:  # PyBullet, the same URDF
    record = sim.execute(result.trajectory, n_frames=0)
report = record.report(np.asarray(scene.target.position))
verdict = execution_verdict(report, scene.target.tolerance)
print(f"simulated: final hand error {report['final_hand_error_m'] * 100:.2f} cm, "
      f"{report['contact_steps']} contact steps: {'success' if verdict['success'] else verdict['reason']}")
if not (result.success and verdict["success"]):
    sys.exit("the Panda's plan did not verify or its execution failed")
