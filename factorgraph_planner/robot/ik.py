"""Inverse kinematics of a frame position: damped least squares within the joint limits.

Used to find a goal configuration for the straight-line initialization and for the
via-point restarts. Positions in the root frame (metres), joints in radians. Pinocchio
computes the single-configuration kinematics (a few microseconds per iteration).
"""

from __future__ import annotations

import numpy as np

from factorgraph_planner.robot.model import Robot

STALL_STEP_RAD = 1e-8
"""An IK iteration that moves no joint more than this (rad) has reached its fixed point:
the posture pull toward the seed balances the pull toward the target, or a limit holds."""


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
    stall: float = STALL_STEP_RAD,
) -> tuple[np.ndarray, float]:
    """q near q0 putting `frame`'s origin (default: the end effector) at `target`, within
    [lower, upper] (default: the joint limits). Stops at `tol` (m), or when no joint moves
    more than `stall` (rad) in an iteration (the fixed point of the posture pull or a
    limit). Returns (q, remaining error in metres)."""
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
        q_next = np.clip(q + step * dq, lower, upper)
        moved = np.abs(q_next - q).max()
        q = q_next
        if moved < stall:
            err = float(np.linalg.norm(target - robot.frame_position(q, frame)))
            break
    return q, err


def solve_position_ik_batch(
    kin,
    frame: str,
    targets: np.ndarray,
    q0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    iterations: int = 200,
    damping: float = 1e-3,
    tol: float = 1e-4,
    posture_weight: float = 1e-3,
    stall: float = STALL_STEP_RAD,
) -> tuple[np.ndarray, np.ndarray]:
    """The same damped least squares for B targets (B, 3) at once, from q0 (B, n) or (n,),
    with the batched kinematics `kin`; a row stops at `tol` or when it stalls (no joint
    moved more than `stall` rad), and the loop when every row has. Returns q (B, n) and
    the errors (B,) in metres."""
    targets = np.atleast_2d(np.asarray(targets, float))
    B = len(targets)
    q0 = np.clip(np.broadcast_to(np.asarray(q0, float), (B, len(lower))), lower, upper)
    q = q0.copy()
    jid, pt = kin.frame_point(frame)
    eye = np.eye(q.shape[1])
    err = np.full(B, np.inf)
    moving = np.ones(B, bool)
    for _ in range(iterations):
        c, J = kin.point_jacobians(q, np.array([jid]), pt[None])
        e = targets - c[:, 0]
        err = np.linalg.norm(e, axis=1)
        todo = (err >= tol) & moving
        if not todo.any():
            break
        Jm = J[:, 0]
        A = np.einsum("bki,bkj->bij", Jm, Jm) + (damping + posture_weight) * eye
        rhs = np.einsum("bki,bk->bi", Jm, e) + posture_weight * (q0 - q)
        dq = np.linalg.solve(A, rhs[..., None])[..., 0]
        step = np.minimum(1.0, 0.3 / np.maximum(np.abs(dq).max(axis=1), 1e-12))
        q_next = np.where(todo[:, None], np.clip(q + step[:, None] * dq, lower, upper), q)
        moving &= np.abs(q_next - q).max(axis=1) >= stall
        q = q_next
    return q, err
