"""A grasp's approach: the reach ends at rest 6 cm above the target, palm down, and the hand
then comes straight down onto it. The graph plans the reach; the approach is the straight,
minimum-jerk move appended to it; the exact check verifies both."""

import sys
from pathlib import Path

import numpy as np

from factorgraph_planner import Scene, TrajectoryProblem

scene = Scene.load(Path(__file__).resolve().parents[1] / "scenes" / "icub_table_top_approach.yaml")
problem = TrajectoryProblem.from_scene(scene)
print("the graph plans to the pre-grasp point", np.round(problem.target, 3).tolist(),
      "then the hand moves", scene.target.approach_distance, "m along", list(scene.target.approach))
result = problem.solve()
check = result.check

print("success:", result.success, "|", result.report.reason or "verified")
print(f"off the approach line by at most {check.approach_line_error_m * 100:.2f} cm "
      f"(tolerance {scene.target.approach_line_tolerance * 100:.1f} cm)")
print(f"palm {check.final_approach_error_deg:.2f} deg from straight down at the end, "
      f"final hand error {check.final_position_error_m * 100:.3f} cm")
print(f"{len(result.trajectory.t)} steps over {result.trajectory.t[-1]:.1f} s, "
      f"mean squared jerk {result.report.mean_sq_jerk:.2f} (rad/s^3)^2")
if not result.success:
    sys.exit("the plan did not verify")
