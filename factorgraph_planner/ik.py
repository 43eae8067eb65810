"""Inverse kinematics of a frame position: damped least squares within the joint limits.

Used to find a goal configuration for the straight-line initialization and for the
via-point restarts. Positions in the root frame (metres), joints in radians. Pinocchio
computes the single-configuration kinematics (a few microseconds per iteration).
"""

from __future__ import annotations

import numpy as np

from factorgraph_planner.robot import Robot


def solve_position_ik(
    robot: Robot,
    target: np.ndarray,
    q0: np.ndarray,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    frame: str | None = None,
    iterations: int = 200,
    damping: float = 1e-3,
    tol: float = 1e-4,
    posture_weight: float = 1e-3,
) -> tuple[np.ndarray, float]:
    """q near q0 putting `frame`'s origin (default: the end effector) at `target`, within
    [lower, upper] (default: the joint limits). Returns (q, remaining error in metres)."""
    lower = robot.lower if lower is None else lower
    upper = robot.upper if upper is None else upper
    q0 = np.clip(np.asarray(q0, float), lower, upper)
    q = q0.copy()
    target = np.asarray(target, float)
    err = np.inf
    eye = np.eye(len(q))
    for _ in range(iterations):
        e = target - robot.frame_position(q, frame)
        err = float(np.linalg.norm(e))
        if err < tol:
            break
        J = robot.frame_jacobian(q, frame)[:3]
        # least squares with a small pull toward q0
        dq = np.linalg.solve(J.T @ J + (damping + posture_weight) * eye, J.T @ e + posture_weight * (q0 - q))
        step = min(1.0, 0.3 / max(np.abs(dq).max(), 1e-12))
        q = np.clip(q + step * dq, lower, upper)
    return q, err
