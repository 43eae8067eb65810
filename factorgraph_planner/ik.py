"""Inverse kinematics of a point: damped least squares within the joint limits.

Used to find a goal configuration for the straight-line initialization and for the
via-point restarts. Positions in the root frame (metres), joints in radians.
"""

from __future__ import annotations

import numpy as np

from factorgraph_planner.kinematics import BatchedKinematics


def solve_position_ik(
    kin: BatchedKinematics,
    frame: str,
    target: np.ndarray,
    q0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    iterations: int = 200,
    damping: float = 1e-3,
    tol: float = 1e-4,
    posture_weight: float = 1e-3,
) -> tuple[np.ndarray, float]:
    """q near q0 putting `frame`'s origin at `target`; returns (q, final error in metres)."""
    jid, pt = kin.frame_point(frame)
    q = np.clip(np.asarray(q0, float), lower, upper)
    target = np.asarray(target, float)
    err = np.inf
    for _ in range(iterations):
        c, J = kin.point_jacobians(q[None], np.array([jid]), pt[None])
        e = target - c[0, 0]
        err = float(np.linalg.norm(e))
        if err < tol:
            break
        Jm = J[0, 0]
        # least squares with a small pull toward q0 in the null space
        A = Jm.T @ Jm + (damping + posture_weight) * np.eye(len(q))
        dq = np.linalg.solve(A, Jm.T @ e + posture_weight * (q0 - q))
        step = min(1.0, 0.3 / max(np.abs(dq).max(), 1e-12))
        q = np.clip(q + step * dq, lower, upper)
    return q, err
