"""The posterior of a plan, not only its peak: the Laplace approximation at the MAP.

Each family's weight reads as an inverse variance (weight = 1 / sigma^2, in the family's
residual units): the graph's cost is 0.5 sum_f w_f ||r_f||^2, so at the MAP support states
X* the Gauss-Newton information is sum_f w_f J_f^T J_f and the approximate posterior over
the support states is N(X*, (sum_f w_f J_f^T J_f)^-1). GTSAM computes it from the graph
linearized at X* (`gtsam.Marginals`, by elimination; where its Cholesky stops on a pivot
it calls indeterminate, from the SVD of the whitened Jacobian); exact where every family is linear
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

    def dense_covariance(self, W: np.ndarray, n: int, J: np.ndarray | None = None) -> np.ndarray:
        """Covariances (M, m, m) of the positions q(t) (M times, n joints: m = n) that the
        GP interpolation operator W (o M, o K, `factors.gp.interpolation_operator`) gives from
        the support states, exact (q(t) is linear in them); with Jacobians J (M, m, n) those
        of J_t q(t): a point's position to first order (m = 3 for the hand, metres)."""
        K, d = self.mean.shape
        o = d // n
        M = W.shape[0] // o
        B = W[:M].reshape(M, o, K).transpose(0, 2, 1)  # q(t_m) = sum_{k, c} B[m, k, c] x_k's part c
        if J is None:
            J = np.broadcast_to(np.eye(n), (M, n, n))
        G = np.einsum("maj,mkc->makcj", J, B).reshape(M * J.shape[1], K * d)  # x flattened as k d + c n + j
        GS = (G @ self.covariance).reshape(M, J.shape[1], K * d)
        return GS @ G.reshape(M, J.shape[1], K * d).transpose(0, 2, 1)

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
    graph, values = linearization_point(families, keys, X)
    d = X.shape[1]
    try:
        marginals = gtsam.Marginals(graph, values)
    except RuntimeError as exc:  # Cholesky's pivot too small: many short GP intervals
        if "Indeterminate" not in str(exc):
            raise
        cov = _covariance_by_svd(graph, values, keys, d)
    else:
        cov = np.empty((len(keys) * d, len(keys) * d))
        joint = marginals.jointMarginalCovariance(gtsam.KeyVector(keys))
        for i, ki in enumerate(keys):
            for j, kj in enumerate(keys):
                cov[i * d : (i + 1) * d, j * d : (j + 1) * d] = joint.at(ki, kj)
    return Posterior(np.asarray(times, float), np.asarray(X, float).copy(), cov)


def linearization_point(families: list[FactorFamily], keys: list[int], X: np.ndarray
                        ) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """The graph of `families` over `keys` and the support states X (K, d) as its Values,
    where the posterior linearizes it."""
    graph, _ = build_graph(families, keys, X)
    values = gtsam.Values()
    for k, x in zip(keys, X):
        values.insert(k, np.asarray(x, float))
    return graph, values


def key_ordering(keys: list[int]) -> gtsam.Ordering:
    """A GTSAM elimination ordering of `keys` as listed (the covariance's block order)."""
    ordering = gtsam.Ordering()
    for k in keys:
        ordering.push_back(k)
    return ordering


# singular values below this fraction of the largest count as a direction the graph leaves free
_FREE_DIRECTION = 1e-12


def _covariance_by_svd(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, keys: list[int],
                       d: int) -> np.ndarray:
    """The joint covariance (K d, K d) of the support states, in `keys`' order, from the SVD
    of the whitened Jacobian of `graph` at `values`: (A^T A)^-1 = V S^-2 V^T. The fallback for
    graphs whose Cholesky elimination GTSAM calls indeterminate although they are only badly
    conditioned (the jerk prior's Q(dt)^-1 grows as dt^-5 over short intervals); a graph that
    leaves a direction free still raises."""
    A, _ = graph.linearize(values).jacobian(key_ordering(keys))
    _, s, vt = np.linalg.svd(A, full_matrices=False)
    if s.size < len(keys) * d or s[-1] <= _FREE_DIRECTION * s[0]:
        raise RuntimeError("Indeterminate linear system: the plan's graph leaves a direction of its "
                           "support states free, so its posterior has no finite covariance")
    return (vt.T / s**2) @ vt
