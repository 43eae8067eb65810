"""GP prior (dynamics): the motion prior between consecutive support states, of the
problem's order (`factors.gp`: constant velocity, or constant acceleration with the jerk as
its white noise).

Residual per interval: W (Phi(dt) x_i - x_{i+1}) with W^T W = Q(dt)^-1 (Qc per joint).
Linear, so it becomes native GTSAM factors.
"""

from __future__ import annotations

import numpy as np

from factors.family import LinearFamily
from factors.gp import prior_whitener, transition


class GPPrior(LinearFamily):
    """Smoothness: the white-noise-on-acceleration prior of GPMP2 (order 2) or the
    white-noise-on-jerk prior (order 3), one factor per interval. Its cost is, up to a
    constant, the integral of the squared acceleration (order 2) or jerk (order 3) over Qc,
    of the smoothest motion through the support states."""

    name = "gp_prior"

    def groups(self) -> np.ndarray:
        """Consecutive pairs (i, i+1)."""
        K = self.ctx.n_states
        return np.stack([np.arange(K - 1), np.arange(1, K)], axis=1)

    def blocks(self):
        """A = [W Phi, -W], b = 0 per interval; made once per time grid, Qc and order (every
        cost of a candidate initialization asks for them)."""
        ctx = self.ctx
        key = (ctx.times.tobytes(), np.asarray(ctx.qc).tobytes(), ctx.order)
        cached = getattr(self, "_blocks", None)
        if cached is not None and cached[0] == key:
            return cached[1], cached[2]
        n = ctx.n_joints
        A = []
        for i in range(ctx.n_states - 1):
            dt = ctx.times[i + 1] - ctx.times[i]
            W = prior_whitener(dt, ctx.qc, ctx.order)
            A.append(np.hstack([W @ transition(dt, n, ctx.order), -W]))
        A = np.array(A)
        A.flags.writeable = False
        b = np.zeros(A.shape[:2])
        b.flags.writeable = False
        self._blocks = (key, A, b)
        return A, b
