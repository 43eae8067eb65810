"""Plan the seed scene (the iCub reaches over the table) and print what happened."""

import sys
from pathlib import Path

from factorgraph_planner import Scene, TrajectoryProblem

scene = Scene.load(Path(__file__).resolve().parents[1] / "scenes" / "icub_table_reach.yaml")
problem = TrajectoryProblem.from_scene(scene)  # default families and weights
result = problem.solve()  # Levenberg-Marquardt, verified on the exact geometry

print("success:", result.success, "|", result.report.reason or "verified")
print(f"solve time {result.report.solve_time_s:.2f} s, {result.report.iterations} iterations")
print(
    f"min clearance {result.check.min_clearance_m * 100:.1f} cm "
    f"({' vs '.join(result.check.min_clearance_pair)})"
)
print(f"final hand error {result.check.final_position_error_m * 100:.2f} cm")
for name, cost in result.report.cost_by_family.items():
    print(f"  {name:16s} {cost:10.3f}")
print("trajectory:", result.trajectory.q.shape, "joint positions (rad) over", result.trajectory.t[-1], "s")
if not result.success:
    sys.exit("the plan did not verify")
