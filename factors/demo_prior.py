"""Demo prior: the hand (task space) or the joints follow a Gaussian learned from
demonstrations, at each support state's phase. With mean mu_k and covariance Sigma_k at
state k, the residual is L_k^T (y(x_k) - mu_k) with L_k L_k^T = Sigma_k^-1, so the cost is
the Gaussian's negative log-density (up to a constant) times the family's weight."""

from __future__ import annotations

import numpy as np

from factors.family import FactorFamily, LinearFamily


def _whiteners(covs: np.ndarray) -> np.ndarray:
    """L_k^T (K, d, d) with L_k L_k^T = inv(Sigma_k)."""
    return np.array([np.linalg.cholesky(np.linalg.inv(c)).T for c in covs])


class TaskSpaceDemoPrior(FactorFamily):
    """The end-effector position at support state k ~ N(means[k], covs[k]) (root frame, m)."""

    name = "demo_prior"

    def __init__(self, kinematics, ee_joint: int, ee_point: np.ndarray, means: np.ndarray, covs: np.ndarray,
                 weight: float = 1.0, states=None):
        """means (K, 3), covs (K, 3, 3): one per support state (or per entry of `states`)."""
        super().__init__(weight)
        self.kin = kinematics
        self.ee_joint = np.array([ee_joint])
        self.ee_point = np.asarray(ee_point, float)[None]
        self.means = np.asarray(means, float)
        self.white = _whiteners(np.asarray(covs, float))
        self._states = None if states is None else np.asarray(list(states), int)

    def groups(self) -> np.ndarray:
        """The support states the prior applies to (default: all)."""
        K = self.ctx.n_states
        s = np.arange(K) if self._states is None else np.mod(self._states, K)
        if len(s) != len(self.means):
            raise ValueError(f"demo prior: {len(self.means)} means for {len(s)} states")
        return s[:, None]

    def evaluate(self, X: np.ndarray, jacobian: bool = True):
        """Whitened hand-position errors (G, 3) and their Jacobians (G, 3, d)."""
        n = self.ctx.n_joints
        Q = X[self.groups()[:, 0], :n]
        c, J = self.kin.point_jacobians(Q, self.ee_joint, self.ee_point)
        r = np.einsum("gij,gj->gi", self.white, c[:, 0] - self.means)
        if not jacobian:
            return r, None
        Jr = np.zeros((len(Q), 3, self.ctx.state_dim))
        Jr[:, :, :n] = np.einsum("gij,gjk->gik", self.white, J[:, 0])
        return r, Jr


class JointSpaceDemoPrior(LinearFamily):
    """The joint positions at support state k ~ N(means[k], covs[k]) (rad): native factors."""

    name = "demo_prior_joints"

    def __init__(self, means: np.ndarray, covs: np.ndarray, weight: float = 1.0):
        super().__init__(weight)
        self.means = np.asarray(means, float)
        self.white = _whiteners(np.asarray(covs, float))

    def groups(self) -> np.ndarray:
        """Every support state."""
        return np.arange(self.ctx.n_states)[:, None]

    def blocks(self):
        """A = [L^T, 0], b = L^T mean per state."""
        n = self.ctx.n_joints
        K = self.ctx.n_states
        A = np.zeros((K, n, self.ctx.state_dim))
        A[:, :, :n] = self.white
        b = np.einsum("kij,kj->ki", self.white, self.means)
        return A, b
