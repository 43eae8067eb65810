"""Joint-position and joint-velocity limits as hinges, at support and interpolated points.

h_j = relu(v_j - (upper_j - margin)) - relu((lower_j + margin) - v_j), where v is the
position (rad) or the velocity (rad/s) of joint j.
"""

from __future__ import annotations

import numpy as np

from factors.interval import IntervalFamily


class _BoxHinge(IntervalFamily):
    offset = 0  # 0: positions, n: velocities

    def __init__(self, lower, upper, margin: float, weight: float):
        super().__init__(weight)
        self.lower = np.asarray(lower, float) + margin
        self.upper = np.asarray(upper, float) - margin

    def hinge(self, S: np.ndarray, jacobian: bool):
        """h (P, n) and the active terms' dh/dS (+1 above the upper bound, -1 below)."""
        n = self.ctx.n_joints
        off = self.offset * n
        v = S[:, off : off + n]
        over = np.maximum(0.0, v - self.upper)
        under = np.maximum(0.0, self.lower - v)
        h = over - under
        if not jacobian:
            return h, None
        p_idx, j_idx = np.nonzero(h != 0)
        dh = np.zeros((len(p_idx), 2 * n))
        dh[np.arange(len(p_idx)), off + j_idx] = 1.0
        return h, (p_idx, j_idx, dh)


class JointLimits(_BoxHinge):
    """Joint positions within [lower + margin, upper - margin] (rad)."""

    name = "joint_limits"
    offset = 0

    def __init__(self, lower, upper, margin: float = 0.02, weight: float = 1e4):
        super().__init__(lower, upper, margin, weight)


class VelocityLimits(_BoxHinge):
    """Joint speeds within the limit minus a margin (rad/s)."""

    name = "velocity_limits"
    offset = 1

    def __init__(self, limit, margin: float = 0.05, weight: float = 1e3):
        limit = np.asarray(limit, float)
        super().__init__(-limit, limit, margin, weight)
