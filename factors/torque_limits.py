"""Joint-torque limits as hinges at support and interpolated points: the torques of the
robot's inverse dynamics (gravity included) within a fraction of each joint's limit.

h_j = relu(tau_j / limit_j - (1 - margin)) - relu(-(1 - margin) - tau_j / limit_j), tau from
the interpolated state's positions, velocities and accelerations, so the family needs the
constant-acceleration prior. dh/dS comes from the dynamics' analytic derivatives of tau
(d tau/d q, d tau/d qd and the mass matrix), evaluated only at the points with an active
term. Dimensionless (a fraction of the limit), so one weight suits every joint.
"""

from __future__ import annotations

import numpy as np

from factors.interval import IntervalFamily
from factors.protocols import InverseDynamics
from factors.weights import DEFAULT_WEIGHTS


class TorqueLimits(IntervalFamily):
    """|tau_j(q, qd, qdd)| <= (1 - margin) limit_j (N m) at every checked point."""

    name = "torque_limits"
    # torques change slowly along a plan: half the obstacles' points per interval (the
    # exact check verifies every dense step)
    points_per_interval = 3
    min_order = 3  # torques need the accelerations

    def __init__(self, dynamics: InverseDynamics, margin: float = 0.05,
                 weight: float = DEFAULT_WEIGHTS["torque_limits"]):
        super().__init__(weight)
        if not 0 <= margin < 1:
            raise ValueError(f"torque_limits: margin must be in [0, 1), got {margin}")
        self.dyn = dynamics
        self.limit = np.asarray(dynamics.torque_limit, float)
        if not np.all(np.isfinite(self.limit) & (self.limit > 0)):
            raise ValueError("torque_limits: every joint's torque limit must be finite and positive")
        self.bound = 1.0 - margin

    def _ratio_hinge(self, ratio: np.ndarray) -> np.ndarray:
        return np.maximum(0.0, ratio - self.bound) - np.maximum(0.0, -self.bound - ratio)

    def hinge_terms(self, S: np.ndarray, jacobian: bool):
        """The active (point, joint) terms at interpolated states S (P, 3n): indices, values
        and dh/dS (A, 3n); E = n entities."""
        ctx = self.ctx
        n = ctx.n_joints
        Q, V, A = (S[:, ctx.part(k)] for k in range(3))
        h = self._ratio_hinge(self.dyn.torques(Q, V, A) / self.limit)
        p_idx, j_idx = np.nonzero(h)
        hv = h[p_idx, j_idx]
        if not jacobian:
            return p_idx, j_idx, hv, None, n
        points, at = np.unique(p_idx, return_inverse=True)
        _, dq, dv, da = self.dyn.torque_derivatives(Q[points], V[points], A[points])
        rows = np.concatenate([dq, dv, da], axis=2)[at, j_idx]  # (A, 3n): d tau_j / dS
        return p_idx, j_idx, hv, rows / self.limit[j_idx, None], n
