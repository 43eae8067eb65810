"""Joint-position, -velocity and -acceleration limits as hinges, at support and
interpolated points (accelerations: with the constant-acceleration prior, whose state holds
them).

h_j = relu(v_j - (upper_j - margin)) - relu((lower_j + margin) - v_j), where v is the
position (rad) or the velocity (rad/s) of joint j.
"""

from __future__ import annotations

import numba
import numpy as np

from factors.interval import IntervalFamily
from factors.weights import DEFAULT_WEIGHTS


@numba.njit(cache=True)
def box_hinge_terms(S, offset, lower, upper, jacobian):
    """The nonzero terms h = relu(v - upper) - relu(lower - v) of v = S[:, offset:offset + n]
    (P, n), in row-major order: point and joint indices, values and, with `jacobian`, dh/dS
    (A, d) (1 at the joint's column: h grows with v on both sides)."""
    P, n = S.shape[0], len(lower)
    h = np.empty((P, n))
    count = 0
    for p in range(P):
        for j in range(n):
            v = S[p, offset + j]
            h[p, j] = max(0.0, v - upper[j]) - max(0.0, lower[j] - v)
            if h[p, j] != 0.0:
                count += 1
    p_idx = np.empty(count, np.int64)
    j_idx = np.empty(count, np.int64)
    hv = np.empty(count)
    dh = np.zeros((count if jacobian else 0, S.shape[1]))
    a = 0
    for p in range(P):
        for j in range(n):
            if h[p, j] != 0.0:
                p_idx[a], j_idx[a], hv[a] = p, j, h[p, j]
                if jacobian:
                    dh[a, offset + j] = 1.0
                a += 1
    return p_idx, j_idx, hv, dh


class _BoxHinge(IntervalFamily):
    offset = 0  # the state's part: 0 positions, 1 velocities, 2 accelerations

    def __init__(self, lower, upper, margin: float, weight: float):
        super().__init__(weight)
        self.lower = np.asarray(lower, float) + margin
        self.upper = np.asarray(upper, float) - margin

    def hinge(self, S: np.ndarray, jacobian: bool):
        """h (P, n) and the active terms' dh/dS (1 at the joint's column on either side)."""
        n = self.ctx.n_joints
        off = self.offset * n
        v = S[:, off : off + n]
        over = np.maximum(0.0, v - self.upper)
        under = np.maximum(0.0, self.lower - v)
        h = over - under
        if not jacobian:
            return h, None
        p_idx, j_idx = np.nonzero(h != 0)
        dh = np.zeros((len(p_idx), self.ctx.state_dim))
        dh[np.arange(len(p_idx)), off + j_idx] = 1.0
        return h, (p_idx, j_idx, dh)

    def hinge_terms(self, S: np.ndarray, jacobian: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                  np.ndarray | None, int]:
        """The nonzero terms of `hinge` (the same, in the same order) from one compiled loop."""
        off = self.offset * self.ctx.n_joints
        p_idx, j_idx, hv, dh = box_hinge_terms(np.ascontiguousarray(S, float), off, self.lower, self.upper,
                                               jacobian)
        return p_idx, j_idx, hv, (dh if jacobian else None), self.ctx.n_joints


class JointLimits(_BoxHinge):
    """Joint positions within [lower + margin, upper - margin] (rad)."""

    name = "joint_limits"
    offset = 0

    def __init__(self, lower, upper, margin: float = 0.02, weight: float = DEFAULT_WEIGHTS["joint_limits"]):
        super().__init__(lower, upper, margin, weight)


class VelocityLimits(_BoxHinge):
    """Joint speeds within the limit minus a margin (rad/s)."""

    name = "velocity_limits"
    offset = 1

    def __init__(self, limit, margin: float = 0.05, weight: float = DEFAULT_WEIGHTS["velocity_limits"]):
        limit = np.asarray(limit, float)
        super().__init__(-limit, limit, margin, weight)


class AccelerationLimits(_BoxHinge):
    """Joint accelerations within the limit minus a margin (rad/s^2); needs the
    constant-acceleration prior (a state of order 3)."""

    name = "acceleration_limits"
    offset = 2
    min_order = 3

    def __init__(self, limit, margin: float = 0.1,
                 weight: float = DEFAULT_WEIGHTS["acceleration_limits"]):
        limit = np.asarray(limit, float)
        super().__init__(-limit, limit, margin, weight)
