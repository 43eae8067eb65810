"""Batched forward kinematics for many configurations at once (compiled loops).

The chain's joint placements and axes are read from the reduced pinocchio model once; the
kinematics of B configurations is then a few compiled loops (`kinematics_kernels`). Pinocchio
stays the reference this is tested against (to 1e-12). Only revolute 1-dof joints.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from factorgraph_planner.robot import kinematics_kernels as kk
from factorgraph_planner.robot.model import Robot
from factors.arrays import same_array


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
        self.planned = np.where(self.col_of_joint >= 0)[0]  # model joints that are planned
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def joint_frames(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """root_R_joint (B, nj, 3, 3) and root_p_joint (B, nj, 3) for configurations (B, n).

        The last result is cached: the families of one evaluation pass share it."""
        Q = np.atleast_2d(np.asarray(Q, float))
        if self._last is not None and same_array(self._last[0], Q):
            return self._last[1], self._last[2]
        R, p = self._joint_frames(Q)
        self._last = (Q.copy(), R, p)
        return R, p

    def _joint_frames(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        angles = np.zeros((Q.shape[0], len(self.parents)))
        angles[:, self.planned] = Q[:, self.col_of_joint[self.planned]]
        return kk.joint_frames(angles, self.axes, self.parents, self.placement_R, self.placement_p)

    def fixed_to_root(self, joint_ids: np.ndarray) -> np.ndarray:
        """(S,) True where no planned joint lies between the root and joint joint_ids[s]:
        points attached there keep their root-frame position whatever the configuration."""
        return ~self.ancestors[np.asarray(joint_ids, int)][:, self.planned].any(axis=1)

    def point_positions(self, Q: np.ndarray, joint_ids: np.ndarray, local_points: np.ndarray) -> np.ndarray:
        """Root-frame positions (B, S, 3) of points given in their joint frames."""
        R, p = self.joint_frames(Q)
        return kk.points(R, p, _ids(joint_ids), _pts(local_points))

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
        return kk.points_at(R, p, _ids(joint_ids), _pts(local_points), _ids(b), _ids(s))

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
        joint_ids, local_points = _ids(joint_ids), _pts(local_points)
        if pairs is None:
            B, S = R.shape[0], len(joint_ids)
            b_idx, s_idx = np.divmod(np.arange(B * S), S)  # every (b, s), b major
        else:
            b_idx, s_idx = _ids(pairs[0]), _ids(pairs[1])
        cp = kk.points_at(R, p, joint_ids, local_points, b_idx, s_idx)
        J = kk.point_jacobians_at(R, p, self.axes, self.ancestors, self.planned, self.col_of_joint,
                                  self.n_joints, joint_ids, cp, b_idx, s_idx)
        if pairs is None:
            return cp.reshape(B, S, 3), J.reshape(B, S, 3, self.n_joints)
        return cp, J

    def directional_jacobians(
        self,
        Q: np.ndarray,
        joint_ids: np.ndarray,
        local_points: np.ndarray,
        pairs: tuple[np.ndarray, np.ndarray],
        directions: np.ndarray,
        minus: np.ndarray | None = None,
        width: int | None = None,
        scale: float = 1.0,
    ) -> np.ndarray:
        """scale * u_m^T d c / d q (P, width) for the (b, s) `pairs` and root-frame directions u
        (P, 3); with `minus` (P,), of the difference c_s - c_t of point s and point t =
        minus[m] at the same configuration. `width` (default n) >= n: the columns past the
        joints' are zero. The same rows as contracting `point_jacobians` with u, in one
        compiled loop without the (P, 3, n) Jacobians."""
        R, p = self.joint_frames(Q)
        t_idx = np.zeros(0, np.int64) if minus is None else _ids(minus)
        return kk.directional_jacobians_at(R, p, self.axes, self.ancestors, self.planned, self.col_of_joint,
                                           self.n_joints if width is None else int(width), float(scale),
                                           _ids(joint_ids), _pts(local_points), _ids(pairs[0]),
                                           _ids(pairs[1]), t_idx, np.ascontiguousarray(directions, float))

    def frame_point(self, frame: str, offset: np.ndarray | None = None) -> tuple[int, np.ndarray]:
        """(joint id, point in that joint's frame) of `frame`'s origin (plus an offset in it)."""
        model = self.robot.model
        f = model.frames[model.getFrameId(frame)]
        off = np.zeros(3) if offset is None else np.asarray(offset, dtype=float)
        return int(f.parentJoint), f.placement.act(off)

    def frame_positions(self, Q: np.ndarray, frame: str) -> np.ndarray:
        """Root-frame positions (B, 3) of `frame`'s origin at configurations Q (B, n)."""
        jid, pt = self.frame_point(frame)
        return self.point_positions(Q, np.array([jid]), pt[None])[:, 0]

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


def _ids(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.int64).reshape(-1)


def _pts(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float).reshape(-1, 3)
