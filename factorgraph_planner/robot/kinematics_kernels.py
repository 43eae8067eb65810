"""Compiled (numba) loops of the batched kinematics: joint frames, body points, Jacobians.

Plain loops over configurations and points; numpy's fancy indexing of (B, S, 3, 3)
gathers costs more than the arithmetic here (DESIGN.md, "Performance facts"). Frames: the
robot's root frame; metres and radians. `BatchedKinematics` is the public interface.
"""

from __future__ import annotations

import numba
import numpy as np

from factors.placement import place_point


@numba.njit(cache=True)
def joint_frames(angles, axes, parents, placement_R, placement_p):
    """root_R_joint (B, nj, 3, 3) and root_p_joint (B, nj, 3) of a revolute chain at joint
    `angles` (B, nj) (rad; model joint order, joint 0 is the root)."""
    B, nj = angles.shape
    R = np.empty((B, nj, 3, 3))
    p = np.empty((B, nj, 3))
    Rq = np.empty((3, 3))
    Rp = np.empty((3, 3))
    for b in range(B):
        for i in range(3):
            p[b, 0, i] = 0.0
            for k in range(3):
                R[b, 0, i, k] = 1.0 if i == k else 0.0
        for j in range(1, nj):
            par = parents[j]
            x, y, z = axes[j, 0], axes[j, 1], axes[j, 2]
            s, c = np.sin(angles[b, j]), np.cos(angles[b, j])
            v = 1.0 - c  # Rodrigues: I + s K + (1 - c) K^2, K = [axis]x
            Rq[0, 0] = c + v * x * x
            Rq[0, 1] = v * x * y - s * z
            Rq[0, 2] = v * x * z + s * y
            Rq[1, 0] = v * x * y + s * z
            Rq[1, 1] = c + v * y * y
            Rq[1, 2] = v * y * z - s * x
            Rq[2, 0] = v * x * z - s * y
            Rq[2, 1] = v * y * z + s * x
            Rq[2, 2] = c + v * z * z
            for i in range(3):
                acc = p[b, par, i]
                for k in range(3):
                    acc += R[b, par, i, k] * placement_p[j, k]
                    Rp[i, k] = (R[b, par, i, 0] * placement_R[j, 0, k]
                                + R[b, par, i, 1] * placement_R[j, 1, k]
                                + R[b, par, i, 2] * placement_R[j, 2, k])
                p[b, j, i] = acc
            for i in range(3):
                for k in range(3):
                    R[b, j, i, k] = Rp[i, 0] * Rq[0, k] + Rp[i, 1] * Rq[1, k] + Rp[i, 2] * Rq[2, k]
    return R, p


@numba.njit(cache=True)
def points_at(R, p, joint_ids, local, b_idx, s_idx):
    """Root-frame positions (M, 3) of point s_idx[m] at configuration b_idx[m]."""
    M = len(b_idx)
    out = np.empty((M, 3))
    for m in range(M):
        b, s = b_idx[m], s_idx[m]
        out[m, 0], out[m, 1], out[m, 2] = place_point(R, p, b, joint_ids[s], local, s)
    return out


@numba.njit(cache=True)
def points(R, p, joint_ids, local):
    """Root-frame positions (B, S, 3) of every point at every configuration."""
    B, S = R.shape[0], len(joint_ids)
    out = np.empty((B, S, 3))
    for b in range(B):
        for s in range(S):
            out[b, s, 0], out[b, s, 1], out[b, s, 2] = place_point(R, p, b, joint_ids[s], local, s)
    return out


@numba.njit(cache=True, inline="always")
def _root_axis(R, axes, b, k):
    """Joint k's axis in the root frame, root_R_k axis_k, at configuration b."""
    a0 = R[b, k, 0, 0] * axes[k, 0] + R[b, k, 0, 1] * axes[k, 1] + R[b, k, 0, 2] * axes[k, 2]
    a1 = R[b, k, 1, 0] * axes[k, 0] + R[b, k, 1, 1] * axes[k, 1] + R[b, k, 1, 2] * axes[k, 2]
    a2 = R[b, k, 2, 0] * axes[k, 0] + R[b, k, 2, 1] * axes[k, 1] + R[b, k, 2, 2] * axes[k, 2]
    return a0, a1, a2


@numba.njit(cache=True)
def point_jacobians_at(R, p, axes, ancestors, planned, col_of_joint, n_cols, joint_ids, c, b_idx, s_idx):
    """d c / d q (M, 3, n_cols) of the points c (M, 3) (point s_idx[m] at configuration
    b_idx[m]): the column of joint k is (root_R_k axis_k) x (c - root_p_k) for the planned
    joints k on the path from the root to the point's joint, zero otherwise."""
    M = len(b_idx)
    J = np.zeros((M, 3, n_cols))
    for m in range(M):
        b, s = b_idx[m], s_idx[m]
        js = joint_ids[s]
        for k in planned:
            if not ancestors[js, k]:
                continue
            a0, a1, a2 = _root_axis(R, axes, b, k)
            d0, d1, d2 = c[m, 0] - p[b, k, 0], c[m, 1] - p[b, k, 1], c[m, 2] - p[b, k, 2]
            col = col_of_joint[k]
            J[m, 0, col] = a1 * d2 - a2 * d1
            J[m, 1, col] = a2 * d0 - a0 * d2
            J[m, 2, col] = a0 * d1 - a1 * d0
    return J


@numba.njit(cache=True)
def directional_jacobians_at(R, p, axes, ancestors, planned, col_of_joint, width, scale, joint_ids, local,
                             b_idx, s_idx, t_idx, u):
    """scale * u_m^T d (c_s - c_t) / d q (M, width; the columns past the planned joints'
    are zero) at configuration b_idx[m], for point s = s_idx[m] and, when t_idx is not
    empty, minus point t = t_idx[m] (root frame, u (M, 3)): the column of joint k gets
    u . (a_k x (c - root_p_k)), a_k = root_R_k axis_k, for each point below joint k. The
    contraction of `point_jacobians_at` with u, without the (M, 3, n) Jacobians."""
    M = len(b_idx)
    out = np.zeros((M, width))
    two = len(t_idx) > 0
    for m in range(M):
        b, s = b_idx[m], s_idx[m]
        js = joint_ids[s]
        c0, c1, c2 = place_point(R, p, b, js, local, s)
        jt, e0, e1, e2 = -1, 0.0, 0.0, 0.0
        if two:
            jt = joint_ids[t_idx[m]]
            e0, e1, e2 = place_point(R, p, b, jt, local, t_idx[m])
        u0, u1, u2 = u[m, 0], u[m, 1], u[m, 2]
        for k in planned:
            on_s = ancestors[js, k]
            on_t = two and ancestors[jt, k]
            if not (on_s or on_t):
                continue
            a0, a1, a2 = _root_axis(R, axes, b, k)
            # the lever arm: c_s - c_t below both, else the one point's offset from the joint
            d0 = d1 = d2 = 0.0
            if on_s:
                d0, d1, d2 = c0 - p[b, k, 0], c1 - p[b, k, 1], c2 - p[b, k, 2]
            if on_t:
                d0, d1, d2 = d0 - (e0 - p[b, k, 0]), d1 - (e1 - p[b, k, 1]), d2 - (e2 - p[b, k, 2])
            # u . (a x d)
            out[m, col_of_joint[k]] = scale * (u0 * (a1 * d2 - a2 * d1) + u1 * (a2 * d0 - a0 * d2)
                                               + u2 * (a0 * d1 - a1 * d0))
    return out


@numba.njit(cache=True, inline="always")
def _limited_step(q, dq, lower, upper):
    """The IK's step, in place: q + s dq with s scaled so no joint moves more than 0.3 rad,
    clipped to [lower, upper]. Returns how far the farthest joint moved (rad)."""
    big = 1e-12
    for i in range(len(q)):
        big = max(big, abs(dq[i]))
    step = min(1.0, 0.3 / big)
    moved = 0.0
    for i in range(len(q)):
        v = min(max(q[i] + step * dq[i], lower[i]), upper[i])
        moved = max(moved, abs(v - q[i]))
        q[i] = v
    return moved


@numba.njit(cache=True)
def position_ik(q0, targets, lower, upper, axes, parents, placement_R, placement_p, ancestors, planned,
                col_of_joint, joint_id, local, iterations, damping, tol, posture_weight, stall):
    """Damped least squares IK of one point (`local` (1, 3) in joint `joint_id`'s frame) to
    each row of `targets` (B, 3) (root frame, m) from q0 (B, n) (rad, within [lower,
    upper]), row by row: per iteration the error e = target - c(q) (stop when |e| < tol or
    the last step moved no joint more than `stall`), then dq solving (J^T J + (damping +
    posture_weight) I) dq = J^T e + posture_weight (q0 - q), scaled so no joint moves more
    than 0.3 rad, and q clipped to the limits. Returns q (B, n) and |e| (B,) at the last
    error evaluated (before the last step when the iterations run out), as
    `ik.solve_position_ik_batch` defines them."""
    B, n = q0.shape
    nj = len(parents)
    q_out = q0.copy()
    err_out = np.full(B, np.inf)
    angles = np.zeros((1, nj))
    b_idx = np.zeros(1, np.int64)
    ids = np.array([joint_id], np.int64)
    A = np.empty((n, n))
    rhs = np.empty(n)
    for b in range(B):
        q = q0[b].copy()
        moving = True
        for _ in range(iterations):
            for j in planned:
                angles[0, j] = q[col_of_joint[j]]
            R, p = joint_frames(angles, axes, parents, placement_R, placement_p)
            c = points_at(R, p, ids, local, b_idx, b_idx)
            e0, e1, e2 = targets[b, 0] - c[0, 0], targets[b, 1] - c[0, 1], targets[b, 2] - c[0, 2]
            err = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            err_out[b] = err
            if err < tol or not moving:
                break
            J = point_jacobians_at(R, p, axes, ancestors, planned, col_of_joint, n, ids, c, b_idx, b_idx)[0]
            for i in range(n):
                rhs[i] = J[0, i] * e0 + J[1, i] * e1 + J[2, i] * e2 + posture_weight * (q0[b, i] - q[i])
                for k in range(n):
                    A[i, k] = J[0, i] * J[0, k] + J[1, i] * J[1, k] + J[2, i] * J[2, k]
                A[i, i] += damping + posture_weight
            moving = _limited_step(q, np.linalg.solve(A, rhs), lower, upper) >= stall
        q_out[b] = q
    return q_out, err_out


@numba.njit(cache=True)
def pose_ik(q0, targets, directions, closings, lower, upper, axes, parents, placement_R, placement_p,
            ancestors, planned, col_of_joint, joint_id, local, frame_R, axis, closing_axis, rolled,
            iterations, damping, axis_weight, tol, stall):
    """Damped least squares IK of a frame's pose, row by row from q0 (B, n) (rad, within
    [lower, upper]): the frame (origin `local` (1, 3) and rotation `frame_R` (3, 3) in joint
    `joint_id`'s frame) at `targets` (B, 3) with its unit `axis` along `directions` (B, 3)
    and, when `rolled`, its unit `closing_axis` along `closings` (B, 3) in either sense.
    The residual r = [c - target; w (R axis - direction); w (R closing_axis x closing)],
    w = `axis_weight` (1/m); dq = -(A^T A + damping I)^-1 A^T r scaled so no joint moves more
    than 0.3 rad, q clipped to the limits; a row stops when |c - target| < tol and both axis
    residuals are below 1e-4, or when no joint moved more than `stall`. Returns q (B, n),
    the position errors (B,) (m) and the two axes' angles (B, 2) (rad; 0 when not rolled)
    at the last evaluation."""
    B, n = q0.shape
    nj = len(parents)
    q_out = q0.copy()
    err_out = np.full(B, np.inf)
    ang_out = np.zeros((B, 2))
    angles = np.zeros((1, nj))
    b_idx = np.zeros(1, np.int64)
    ids = np.array([joint_id], np.int64)
    m = 9 if rolled else 6
    Jr = np.zeros((m, n))
    r = np.zeros(m)
    A = np.empty((n, n))
    rhs = np.empty(n)
    for b in range(B):
        q = q0[b].copy()
        moving = True
        for _ in range(iterations):
            for j in planned:
                angles[0, j] = q[col_of_joint[j]]
            R, p = joint_frames(angles, axes, parents, placement_R, placement_p)
            c = points_at(R, p, ids, local, b_idx, b_idx)
            Rf = R[0, joint_id] @ frame_R
            v = Rf @ axis
            bb = Rf @ closing_axis
            cl = closings[b]
            for i in range(3):
                r[i] = c[0, i] - targets[b, i]
                r[3 + i] = axis_weight * (v[i] - directions[b, i])
            if rolled:
                r[6] = axis_weight * (bb[1] * cl[2] - bb[2] * cl[1])
                r[7] = axis_weight * (bb[2] * cl[0] - bb[0] * cl[2])
                r[8] = axis_weight * (bb[0] * cl[1] - bb[1] * cl[0])
            err = np.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
            dot_v = v[0] * directions[b, 0] + v[1] * directions[b, 1] + v[2] * directions[b, 2]
            ang_out[b, 0] = np.arccos(min(1.0, max(-1.0, dot_v)))
            if rolled:
                dot_c = abs(bb[0] * cl[0] + bb[1] * cl[1] + bb[2] * cl[2])
                ang_out[b, 1] = np.arccos(min(1.0, dot_c))
            err_out[b] = err
            small = 0.0
            for i in range(3, m):
                small = max(small, abs(r[i]))
            if (err < tol and small < 1e-4 * axis_weight) or not moving:
                break
            Jp = point_jacobians_at(R, p, axes, ancestors, planned, col_of_joint, n, ids, c, b_idx, b_idx)[0]
            for i in range(3):
                for k in range(n):
                    Jr[i, k] = Jp[i, k]
            for k in range(n):
                for i in range(3, m):
                    Jr[i, k] = 0.0
            for k in planned:
                if not ancestors[joint_id, k]:
                    continue
                a0, a1, a2 = _root_axis(R, axes, 0, k)
                col = col_of_joint[k]
                # d v / dq_k = a_k x v
                Jr[3, col] = axis_weight * (a1 * v[2] - a2 * v[1])
                Jr[4, col] = axis_weight * (a2 * v[0] - a0 * v[2])
                Jr[5, col] = axis_weight * (a0 * v[1] - a1 * v[0])
                if rolled:
                    # d (b x cl) / dq_k = (a_k x b) x cl
                    g0, g1, g2 = a1 * bb[2] - a2 * bb[1], a2 * bb[0] - a0 * bb[2], a0 * bb[1] - a1 * bb[0]
                    Jr[6, col] = axis_weight * (g1 * cl[2] - g2 * cl[1])
                    Jr[7, col] = axis_weight * (g2 * cl[0] - g0 * cl[2])
                    Jr[8, col] = axis_weight * (g0 * cl[1] - g1 * cl[0])
            for i in range(n):
                acc = 0.0
                for k in range(m):
                    acc += Jr[k, i] * r[k]
                rhs[i] = -acc
                for k2 in range(n):
                    acc = 0.0
                    for k in range(m):
                        acc += Jr[k, i] * Jr[k, k2]
                    A[i, k2] = acc
                A[i, i] += damping
            moving = _limited_step(q, np.linalg.solve(A, rhs), lower, upper) >= stall
        q_out[b] = q
    return q_out, err_out, ang_out
