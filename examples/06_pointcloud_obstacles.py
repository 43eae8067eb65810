"""See the board scene with a noisy depth camera in PyBullet, turn the point cloud into
obstacle models (Open3D), plan against them and verify the plan on the true geometry."""

import sys
from pathlib import Path

from factorgraph_planner import Scene, TrajectoryProblem
from factorgraph_planner.geometry.world import World
from factorgraph_planner.sim.camera import perceive_scene

root = Path(__file__).resolve().parents[1]
scene = Scene.load(root / "scenes" / "icub_board_reach.yaml")
out = root / "out" / "examples" / "06_pointcloud"

seen, perceived_scene, report = perceive_scene(scene, out=out)  # cloud.pcd, perceived.png, ...
print(
    f"{report['counts']['input']} points, {report['dropped_invalid_points']} dropouts; "
    f"models: {report['models']}"
)
print(
    f"segmentation {report['seconds']['total'] * 1000:.0f} ms; SDF error near the surfaces "
    f"median {report['sdf_error']['median_m'] * 1000:.1f} mm, "
    f"p95 {report['sdf_error']['p95_m'] * 1000:.1f} mm"
)

problem = TrajectoryProblem.from_scene(perceived_scene)  # obstacles: what the camera saw
result = problem.solve()
truth = World(scene, problem.robot).check(result.trajectory.t, result.trajectory.q)
print("success:", truth.success, "|", "; ".join(truth.reasons) or "verified on the true board and table")
print(
    f"min clearance to the true obstacles {truth.min_clearance_m * 100:.1f} cm; "
    f"picture: {out / 'perceived.png'}"
)
if not (result.success and truth.success):
    sys.exit("the plan on the perceived scene did not verify on the true obstacles")
