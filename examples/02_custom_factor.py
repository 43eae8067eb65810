"""Add a factor family of your own: keep the hand at least 12 cm above the tabletop plane
during the second half of the reach, written as a residual of the states in a few lines."""

import sys
from pathlib import Path

import numpy as np

from factorgraph_planner import Scene, TrajectoryProblem
from factors import StateResidual

scene = Scene.load(Path(__file__).resolve().parents[1] / "scenes" / "icub_table_reach.yaml")
problem = TrajectoryProblem.from_scene(scene)
kin, n, K = problem.kinematics, problem.robot.nq, problem.context.n_states
hand_joint, hand_point = kin.frame_point("l_hand")  # the hand frame's origin, in its joint frame
plane_z = 0.12  # metres, root frame


def hand_above_plane(X: np.ndarray) -> np.ndarray:
    """Residual (B, 1): how far the hand is below the plane (0 when above). X: (B, 2n)."""
    z = kin.point_positions(X[:, :n], np.array([hand_joint]), hand_point[None])[:, 0, 2]
    return np.maximum(0.0, plane_z - z)[:, None]


# no Jacobian given: central differences (fine for prototyping); pass jac=... for speed
problem.add(StateResidual("hand_above_plane", hand_above_plane, weight=1e7, states=range(K // 2, K - 1)))
result = problem.solve()

hand_z = [problem.robot.frame_position(q)[2] for q in result.support_states[K // 2 : K - 1, :n]]
print("success:", result.success, "|", result.report.reason or "verified")
print("hand height at the later support states (m):", np.round(hand_z, 3))
print("cost of the new family:", round(result.report.cost_by_family["hand_above_plane"], 6))
if not (result.success and min(hand_z) >= plane_z - 0.005):  # a penalty: within 5 mm
    sys.exit("the plan did not verify, or the hand stayed below the plane")
