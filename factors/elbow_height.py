"""Posture: the elbow's height (root frame z, metres) relative to its height at the start,
at every support state after it. People keep the elbow low while reaching; raising it is
what this feature prices."""

from __future__ import annotations

import numpy as np

from factors.family import FactorFamily


class ElbowHeight(FactorFamily):
    """r_k = z_elbow(q_k) - z_ref for k = 1..K-1."""

    name = "elbow_height"

    def __init__(
        self, kinematics, elbow_joint: int, elbow_point: np.ndarray, z_ref: float, weight: float = 1.0
    ):
        super().__init__(weight)
        self.kin = kinematics
        self.elbow_joint = np.array([elbow_joint])
        self.elbow_point = np.asarray(elbow_point, float)[None]
        self.z_ref = float(z_ref)

    def groups(self) -> np.ndarray:
        """Every support state after the start."""
        return np.arange(1, self.ctx.n_states)[:, None]

    def evaluate(self, X: np.ndarray, jacobian: bool = True):
        """Heights above the reference (K-1, 1) and Jacobians (K-1, 1, d)."""
        n = self.ctx.n_joints
        Q = X[1:, :n]
        if not jacobian:
            p = self.kin.point_positions(Q, self.elbow_joint, self.elbow_point)[:, 0]
            return p[:, 2:3] - self.z_ref, None
        p, Jp = self.kin.point_jacobians(Q, self.elbow_joint, self.elbow_point)
        J = np.zeros((len(Q), 1, self.ctx.state_dim))
        J[:, 0, :n] = Jp[:, 0, 2]
        return p[:, 0, 2:3] - self.z_ref, J
