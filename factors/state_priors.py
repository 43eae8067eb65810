"""Start and goal state priors (linear, native GTSAM factors)."""

from __future__ import annotations

import numpy as np

from factors.family import LinearFamily
from factors.weights import DEFAULT_WEIGHTS


class StartState(LinearFamily):
    """x_0 = [q_start; qd_start (; qdd_start)] (rad, rad/s, rad/s^2); a stiff prior pins the
    start (at rest unless velocities or accelerations are given)."""

    name = "start_state"

    def __init__(self, q_start, qd_start=None, weight: float = DEFAULT_WEIGHTS["start_state"],
                 qdd_start=None):
        super().__init__(weight)
        self.q_start = np.asarray(q_start, float)
        self.qd_start = np.zeros_like(self.q_start) if qd_start is None else np.asarray(qd_start, float)
        self.qdd_start = np.zeros_like(self.q_start) if qdd_start is None else np.asarray(qdd_start, float)

    def groups(self) -> np.ndarray:
        """The first support state."""
        return np.array([[0]])

    def blocks(self):
        """A = I, b = [q_start; qd_start (; qdd_start)]."""
        d = self.ctx.state_dim
        parts = (self.q_start, self.qd_start, self.qdd_start)[: self.ctx.order]
        return np.eye(d)[None], np.concatenate(parts)[None]


class GoalVelocity(LinearFamily):
    """The motion ends at rest: qd_K = 0 (rad/s) and, with the constant-acceleration prior,
    qdd_K = 0 (rad/s^2)."""

    name = "goal_velocity"

    def __init__(self, weight: float = DEFAULT_WEIGHTS["goal_velocity"]):
        super().__init__(weight)

    def groups(self) -> np.ndarray:
        """The last support state."""
        return np.array([[self.ctx.n_states - 1]])

    def blocks(self):
        """Selects every part of the last state but its positions."""
        n, d = self.ctx.n_joints, self.ctx.state_dim
        A = np.eye(d)[n:]
        return A[None], np.zeros((1, d - n))


class GoalConfiguration(LinearFamily):
    """Optional: the last configuration near q_goal (rad), for a goal given in joints."""

    name = "goal_configuration"

    def __init__(self, q_goal, weight: float = 1e4):
        super().__init__(weight)
        self.q_goal = np.asarray(q_goal, float)

    def groups(self) -> np.ndarray:
        """The last support state."""
        return np.array([[self.ctx.n_states - 1]])

    def blocks(self):
        """Selects the positions of the last state."""
        n = self.ctx.n_joints
        A = np.eye(self.ctx.state_dim)[:n]
        return A[None], self.q_goal[None]
