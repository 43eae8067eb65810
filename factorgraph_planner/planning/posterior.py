"""The posterior of a plan, not only its peak: the Laplace approximation at the MAP.

Each family's weight reads as an inverse variance (weight = 1 / sigma^2, in the family's
residual units): the graph's cost is 0.5 sum_f w_f ||r_f||^2, so at the MAP support states
X* the Gauss-Newton information is sum_f w_f J_f^T J_f and the approximate posterior over
the support states is N(X*, (sum_f w_f J_f^T J_f)^-1). GTSAM computes it from the graph
linearized at X* (`gtsam.Marginals`, by elimination); exact where every family is linear
(the GP prior, state priors), the local approximation where hinges are active (an inactive
hinge adds no information). States are [q; qd] or [q; qd; qdd] per support time (rad,
rad/s, rad/s^2) in the scene's joint order.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from factors import FactorFamily, build_graph


@dataclass(frozen=True)
class Posterior:
    """N(mean, covariance) over the support states: `mean` (K, d) at `times` (K,) s, the
    joint `covariance` (K d, K d) with state k's block at rows and columns k d .. (k+1) d."""

    times: np.ndarray
    mean: np.ndarray
    covariance: np.ndarray

    def state_covariance(self, k: int) -> np.ndarray:
        """The marginal covariance (d, d) of support state k."""
        d = self.mean.shape[1]
        return self.covariance[k * d : (k + 1) * d, k * d : (k + 1) * d]

    def sample(self, count: int, seed: int = 0) -> np.ndarray:
        """`count` draws of the support states (count, K, d), reproducible by `seed`."""
        if count < 1:
            raise ValueError(f"count must be at least 1, got {count}")
        K, d = self.mean.shape
        # eigh, not Cholesky: a covariance that is singular in a direction (a state held
        # exactly by a prior) still samples
        values, vectors = np.linalg.eigh(self.covariance)
        root = vectors * np.sqrt(np.clip(values, 0.0, None))
        z = np.random.default_rng(seed).standard_normal((count, K * d))
        return self.mean + (z @ root.T).reshape(count, K, d)


def laplace_posterior(families: list[FactorFamily], keys: list[int], times: np.ndarray,
                      X: np.ndarray) -> Posterior:
    """The Laplace approximation at support states X (K, d) of the graph of `families` over
    `keys` (GTSAM's joint marginal of all support states, the graph linearized at X)."""
    graph, _ = build_graph(families, keys, X)
    values = gtsam.Values()
    for k, x in zip(keys, X):
        values.insert(k, np.asarray(x, float))
    marginals = gtsam.Marginals(graph, values)
    d = X.shape[1]
    cov = np.empty((len(keys) * d, len(keys) * d))
    joint = marginals.jointMarginalCovariance(gtsam.KeyVector(keys))
    for i, ki in enumerate(keys):
        for j, kj in enumerate(keys):
            cov[i * d : (i + 1) * d, j * d : (j + 1) * d] = joint.at(ki, kj)
    return Posterior(np.asarray(times, float), np.asarray(X, float).copy(), cov)
