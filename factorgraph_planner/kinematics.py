"""Batched forward kinematics in numpy for many configurations at once.

The chain's joint placements and axes are read from the reduced pinocchio model once; the
kinematics of B configurations is then a handful of vectorized numpy operations. Pinocchio
stays the reference this is tested against (to 1e-12). Only revolute 1-dof joints.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from factorgraph_planner.robot import Robot


def _rotations(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rodrigues: rotations about unit `axes` (J, 3) by `angles` (B, J) -> (B, J, 3, 3)."""
    K = np.zeros((axes.shape[0], 3, 3))
    K[:, 0, 1], K[:, 0, 2] = -axes[:, 2], axes[:, 1]
    K[:, 1, 0], K[:, 1, 2] = axes[:, 2], -axes[:, 0]
    K[:, 2, 0], K[:, 2, 1] = -axes[:, 1], axes[:, 0]
    K2 = K @ K
    s = np.sin(angles)[..., None, None]
    c = np.cos(angles)[..., None, None]
    return np.eye(3) + s * K + (1.0 - c) * K2


class BatchedKinematics:
    """Forward kinematics and point Jacobians of a reduced revolute chain, vectorized.

    Implements `factors.protocols.BodyPointKinematics`. Configurations are in the robot's
    scene joint order; returned positions are in the root frame (metres) and Jacobians are
    d position / d q (LOCAL_WORLD_ALIGNED linear part), columns in scene order.
    """

    def __init__(self, robot: Robot):
        model = robot.model
        self.robot = robot
        self.n_joints = robot.nq
        nj = model.njoints
        self.parents = np.array([model.parents[j] for j in range(nj)])
        self.placement_R = np.array([model.jointPlacements[j].rotation for j in range(nj)])
        self.placement_p = np.array([model.jointPlacements[j].translation for j in range(nj)])
        data = model.createData()
        q0 = pin.neutral(model)
        axes = np.zeros((nj, 3))
        for j in range(1, nj):
            J = pin.computeJointJacobian(model, data, q0, j)  # LOCAL frame of joint j
            axes[j] = J[3:, model.idx_vs[j]]
        self.axes = axes / np.maximum(np.linalg.norm(axes, axis=1, keepdims=True), 1e-300)
        # model joint j (1..nj-1) <- scene column col_of_joint[j]
        self.col_of_joint = np.full(nj, -1)
        for col, name in enumerate(robot.joint_names):
            self.col_of_joint[model.getJointId(name)] = col
        # ancestors[j, k]: joint k is on the path root -> j (inclusive)
        anc = np.zeros((nj, nj), dtype=bool)
        for j in range(1, nj):
            k = j
            while k > 0:
                anc[j, k] = True
                k = self.parents[k]
        self.ancestors = anc
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def joint_frames(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """root_R_joint (B, nj, 3, 3) and root_p_joint (B, nj, 3) for configurations (B, n).

        The last result is cached: the families of one evaluation pass share it."""
        Q = np.atleast_2d(np.asarray(Q, float))
        if self._last is not None and self._last[0].shape == Q.shape and np.array_equal(self._last[0], Q):
            return self._last[1], self._last[2]
        R, p = self._joint_frames(Q)
        self._last = (Q.copy(), R, p)
        return R, p

    def _joint_frames(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        B, nj = Q.shape[0], len(self.parents)
        angles = np.zeros((B, nj))
        idx = np.where(self.col_of_joint >= 0)[0]
        angles[:, idx] = Q[:, self.col_of_joint[idx]]
        Rq = _rotations(self.axes, angles)
        R = np.empty((B, nj, 3, 3))
        p = np.empty((B, nj, 3))
        R[:, 0], p[:, 0] = np.eye(3), 0.0
        for j in range(1, nj):
            par = self.parents[j]
            Rp = R[:, par] @ self.placement_R[j]
            p[:, j] = p[:, par] + R[:, par] @ self.placement_p[j]
            R[:, j] = Rp @ Rq[:, j]
        return R, p

    def point_positions(self, Q: np.ndarray, joint_ids: np.ndarray, local_points: np.ndarray) -> np.ndarray:
        """Root-frame positions (B, S, 3) of points given in their joint frames."""
        R, p = self.joint_frames(Q)
        return p[:, joint_ids] + np.einsum("bsij,sj->bsi", R[:, joint_ids], local_points)

    def point_positions_at(
        self,
        Q: np.ndarray,
        joint_ids: np.ndarray,
        local_points: np.ndarray,
        pairs: tuple[np.ndarray, np.ndarray],
    ) -> np.ndarray:
        """Root-frame positions (P, 3) of point s at configuration b for the (b, s) pairs."""
        R, p = self.joint_frames(Q)
        b, s = pairs
        j = joint_ids[s]
        return p[b, j] + np.einsum("pij,pj->pi", R[b, j], local_points[s])

    def point_jacobians(
        self,
        Q: np.ndarray,
        joint_ids: np.ndarray,
        local_points: np.ndarray,
        pairs: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Positions and Jacobians d c / d q: (B, S, 3) and (B, S, 3, n), or for the (b, s)
        `pairs` only: (P, 3) and (P, 3, n).

        The Jacobian column of joint k is axis_k x (c - origin_k) for the joints k between the
        root and the point's joint, zero otherwise.
        """
        R, p = self.joint_frames(Q)
        axis_w = np.einsum("bjik,jk->bji", R, self.axes)  # (B, nj, 3)
        if pairs is None:
            c = p[:, joint_ids] + np.einsum("bsij,sj->bsi", R[:, joint_ids], local_points)
            b_idx = np.repeat(np.arange(c.shape[0]), c.shape[1])
            s_idx = np.tile(np.arange(c.shape[1]), c.shape[0])
            cp = c[b_idx, s_idx]
        else:
            b_idx, s_idx = pairs
            cp = self.point_positions_at(Q, joint_ids, local_points, pairs)
            c = cp
        cols = np.where(self.col_of_joint >= 0)[0]  # model joints that are planned
        a = axis_w[b_idx][:, cols]  # (P, m, 3)
        o = p[b_idx][:, cols]
        Jm = np.cross(a, cp[:, None, :] - o) * self.ancestors[joint_ids[s_idx]][:, cols, None]
        J = np.zeros((len(b_idx), 3, self.n_joints))
        J[:, :, self.col_of_joint[cols]] = np.transpose(Jm, (0, 2, 1))
        if pairs is None:
            J = J.reshape(c.shape[0], c.shape[1], 3, self.n_joints)
        return c, J

    def frame_point(self, frame: str, offset: np.ndarray | None = None) -> tuple[int, np.ndarray]:
        """(joint id, point in that joint's frame) of `frame`'s origin (plus an offset in it)."""
        model = self.robot.model
        f = model.frames[model.getFrameId(frame)]
        off = np.zeros(3) if offset is None else np.asarray(offset, dtype=float)
        return int(f.parentJoint), f.placement.act(off)

    def frame_rotation_jacobian(self, Q: np.ndarray, frame: str) -> tuple[np.ndarray, np.ndarray]:
        """root_R_frame (B, 3, 3) and the angular Jacobian (B, 3, n) of `frame`."""
        model = self.robot.model
        f = model.frames[model.getFrameId(frame)]
        R, _ = self.joint_frames(Q)
        Rf = R[:, f.parentJoint] @ f.placement.rotation
        axis_w = np.einsum("bjik,jk->bji", R, self.axes)
        cols = np.where(self.col_of_joint >= 0)[0]
        mask = self.ancestors[f.parentJoint][cols]
        Jw = np.zeros((R.shape[0], 3, self.n_joints))
        Jw[:, :, self.col_of_joint[cols]] = np.transpose(axis_w[:, cols] * mask[None, :, None], (0, 2, 1))
        return Rf, Jw
