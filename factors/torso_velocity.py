"""Torso use: the torso joints' velocities at every support state (rad/s), a feature of how
people reach (they move the trunk little). Linear: native GTSAM factors."""

from __future__ import annotations

import numpy as np

from factors.family import LinearFamily


class TorsoVelocity(LinearFamily):
    """r_k = qd_k[torso joints] for k = 1..K-1 (the start's velocity is given)."""

    name = "torso_velocity"

    def __init__(self, torso_joints, weight: float = 1.0):
        """`torso_joints`: indices of the torso joints in the planned joint vector."""
        super().__init__(weight)
        self.torso = np.asarray(torso_joints, int)
        if len(self.torso) == 0:
            raise ValueError("TorsoVelocity: no torso joints among the planned joints")

    def groups(self) -> np.ndarray:
        """Every support state after the start."""
        return np.arange(1, self.ctx.n_states)[:, None]

    def blocks(self):
        """A selects the torso velocities; b = 0."""
        n, G = self.ctx.n_joints, self.ctx.n_states - 1
        A = np.zeros((len(self.torso), self.ctx.state_dim))
        A[np.arange(len(self.torso)), n + self.torso] = 1.0
        return np.repeat(A[None], G, axis=0), np.zeros((G, len(self.torso)))
