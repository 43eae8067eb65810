"""Hand path length in task space: the end effector's displacement between consecutive
support states, r_i = p(q_{i+1}) - p(q_i) (root frame, metres). Its cost, half the sum of
squared segment lengths, is least for a short, evenly timed hand path."""

from __future__ import annotations

import numpy as np

from factors.family import FactorFamily


class HandPathLength(FactorFamily):
    """r_i = p_ee(q_{i+1}) - p_ee(q_i), one group per interval (i, i+1)."""

    name = "hand_path"

    def __init__(self, kinematics, ee_joint: int, ee_point: np.ndarray, weight: float = 1.0):
        super().__init__(weight)
        self.kin = kinematics
        self.ee_joint = np.array([ee_joint])
        self.ee_point = np.asarray(ee_point, float)[None]

    def groups(self) -> np.ndarray:
        """Consecutive pairs (i, i+1)."""
        K = self.ctx.n_states
        return np.stack([np.arange(K - 1), np.arange(1, K)], axis=1)

    def evaluate(self, X: np.ndarray, jacobian: bool = True):
        """Displacements (K-1, 3) and Jacobians (K-1, 3, 2d) w.r.t. (x_i, x_{i+1})."""
        n = self.ctx.n_joints
        if not jacobian:
            p = self.kin.point_positions(X[:, :n], self.ee_joint, self.ee_point)[:, 0]
            return p[1:] - p[:-1], None
        p, Jp = self.kin.point_jacobians(X[:, :n], self.ee_joint, self.ee_point)
        p, Jp = p[:, 0], Jp[:, 0]
        G = len(p) - 1
        d = self.ctx.state_dim
        J = np.zeros((G, 3, 2 * d))
        J[:, :, :n] = -Jp[:-1]
        J[:, :, d : d + n] = Jp[1:]
        return p[1:] - p[:-1], J
