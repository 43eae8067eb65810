"""Inverse kinematics of a frame position: damped least squares within the joint limits.

Used to find a goal configuration for the straight-line initialization and for the
via-point restarts. Positions in the root frame (metres), joints in radians. Pinocchio
computes the single-configuration kinematics (a few microseconds per iteration); the batch
of many seeds runs in one compiled loop over the batched kinematics' chain.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from factorgraph_planner.robot.kinematics_kernels import pose_ik, position_ik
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


def solve_pointing_ik(
    robot: Robot,
    target: np.ndarray,
    axis: np.ndarray,
    direction: np.ndarray,
    q0: np.ndarray,
    iterations: int = 200,
    damping: float = 1e-4,
    axis_weight: float = 0.3,
    stall: float = STALL_STEP_RAD,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    joint_damping: np.ndarray | None = None,
    closing_axis: np.ndarray | None = None,
    closing: np.ndarray | None = None,
) -> tuple[np.ndarray, float, float]:
    """q near q0 putting the end effector's origin at `target` (root frame, m) with its unit
    `axis` (end-effector frame) along the unit `direction` (root frame), within [lower, upper]
    (default: the joint limits): damped least squares on [p - target; w (R axis - direction)],
    w = `axis_weight` (1/m: a radian of axis error weighs as w metres), with the rows
    w (R closing_axis x closing) too when both are given (the roll: that axis along `closing`
    in either sense), until no joint moves
    more than `stall` (rad) in an iteration; `joint_damping` (n,), added to `damping` per
    joint, makes those joints move less where others can do the task (the redundancy's
    weighted least norm). Returns (q, position error in metres, angle between R axis and
    direction in degrees)."""
    axis, direction = np.asarray(axis, float), np.asarray(direction, float)
    target = np.asarray(target, float)
    lower = robot.lower if lower is None else lower
    upper = robot.upper if upper is None else upper
    q = np.clip(np.asarray(q0, float), lower, upper)
    extra = 0.0 if joint_damping is None else np.asarray(joint_damping, float)
    damped = np.diag(np.full(len(q), damping) + extra)
    rolled = closing_axis is not None and closing is not None
    if rolled:
        closing_axis, closing = np.asarray(closing_axis, float), np.asarray(closing, float)
    for _ in range(iterations):
        M = robot.frame_placement(q)
        v = M.rotation @ axis
        e = np.concatenate([M.translation - target, axis_weight * (v - direction)])
        J = robot.frame_jacobian(q)
        # d(R axis)/dq = -[R axis]_x J_angular
        A = np.vstack([J[:3], -axis_weight * pin.skew(v) @ J[3:]])
        if rolled:
            b = M.rotation @ closing_axis
            # d(b x c)/dq = [c]_x [b]_x J_angular
            e = np.concatenate([e, axis_weight * np.cross(b, closing)])
            A = np.vstack([A, axis_weight * pin.skew(closing) @ pin.skew(b) @ J[3:]])
        dq = -np.linalg.solve(A.T @ A + damped, A.T @ e)
        step = min(1.0, 0.3 / max(np.abs(dq).max(), 1e-12))
        q_next = np.clip(q + step * dq, lower, upper)
        moved = np.abs(q_next - q).max()
        q = q_next
        if moved < stall:
            break
    M = robot.frame_placement(q)
    angle = float(np.degrees(np.arccos(np.clip((M.rotation @ axis) @ direction, -1.0, 1.0))))
    return q, float(np.linalg.norm(M.translation - target)), angle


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
    """The same damped least squares for B targets (B, 3), from q0 (B, n) or (n,), with the
    batched kinematics `kin`'s chain in one compiled loop (`kinematics_kernels.position_ik`);
    a row stops at `tol` or when it stalls (no joint moved more than `stall` rad). Returns
    q (B, n) and the errors (B,) in metres (the last evaluated: before the last step when
    the iterations run out)."""
    targets = np.ascontiguousarray(np.atleast_2d(np.asarray(targets, float)))
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    q0 = np.ascontiguousarray(np.clip(np.broadcast_to(np.asarray(q0, float), (len(targets), len(lower))),
                                      lower, upper))
    jid, pt = kin.frame_point(frame)
    local = np.ascontiguousarray(pt[None], float)
    return position_ik(q0, targets, lower, upper, kin.axes, kin.parents, kin.placement_R, kin.placement_p,
                       kin.ancestors, kin.planned, kin.col_of_joint, jid, local, iterations, damping, tol,
                       posture_weight, stall)


def solve_pose_ik_batch(
    kin,
    frame: str,
    targets: np.ndarray,
    axis: np.ndarray,
    directions: np.ndarray,
    q0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    closing_axis: np.ndarray | None = None,
    closings: np.ndarray | None = None,
    iterations: int = 60,
    damping: float = 1e-4,
    axis_weight: float = 0.3,
    tol: float = 1e-4,
    stall: float = STALL_STEP_RAD,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`solve_pointing_ik` for B rows in one compiled loop (`kinematics_kernels.pose_ik`):
    `frame`'s origin at targets (B, 3) (root frame, m), its unit `axis` (frame's own) along
    directions (B, 3) and, when given, its `closing_axis` along closings (B, 3) in either
    sense (the roll), from q0 (B, n) or (n,) (a single target, direction or closing (3,)
    serves every row). Returns q (B, n), the position errors (B,) in
    metres and the angles (B, 2) in degrees of the axis and of the closing axis (0 without
    one)."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    q0 = np.atleast_2d(np.asarray(q0, float))
    B = max(len(q0), len(np.atleast_2d(targets)))
    q0 = np.ascontiguousarray(np.clip(np.broadcast_to(q0, (B, len(lower))), lower, upper))
    model = kin.robot.model
    f = model.frames[model.getFrameId(frame)]
    rolled = closing_axis is not None and closings is not None

    def rows(v) -> np.ndarray:
        return np.ascontiguousarray(np.broadcast_to(np.asarray(v, float), (B, 3)))

    q, err, ang = pose_ik(
        q0, rows(targets), rows(directions), rows(closings if rolled else np.zeros(3)), lower, upper,
        kin.axes, kin.parents, kin.placement_R, kin.placement_p, kin.ancestors, kin.planned, kin.col_of_joint,
        int(f.parentJoint), np.ascontiguousarray(f.placement.translation[None], float),
        np.ascontiguousarray(f.placement.rotation, float), np.asarray(axis, float),
        np.asarray(closing_axis if rolled else np.zeros(3), float), rolled, iterations, damping,
        axis_weight, tol, stall)
    return q, err, np.degrees(ang)
