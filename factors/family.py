"""A factor family: one concern, one weight, a vectorized residual over all its instances.

Cost of a family = weight * 0.5 * sum_g ||r_g(x)||^2 over its groups g (an instance: the
support states it touches). `evaluate` computes every group's residual (and Jacobian) in
one pass; the GTSAM factors read their rows from it. `cost` / `gradient` give the
unweighted value and its gradient with respect to all states, for inverse planning.
A support state has d = o n entries (`TrajectoryContext.state_dim`): the n joint positions,
their velocities and, with the constant-acceleration prior (o = 3), their accelerations.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import gtsam
import numpy as np

from factors.context import TrajectoryContext


class FactorFamily(ABC):
    """Base of all families. Subclasses set `name`, keep `weight` and implement `evaluate`.

    `groups()` is a (G, arity) array of support-state indices; `evaluate(X, jacobian)`
    returns residuals (G, m) and, if asked, Jacobians (G, m, arity * state_dim).
    """

    name: str = "family"
    linear: bool = False
    # the least state order (`TrajectoryContext.order`) the family reads: 3 for a family of
    # accelerations, which only the constant-acceleration prior's states hold
    min_order: int = 2

    def __init__(self, weight: float = 1.0, name: str | None = None):
        if not np.isfinite(weight) or weight < 0:
            raise ValueError(f"{type(self).__name__}: weight must be finite and >= 0, got {weight}")
        self.weight = float(weight)
        if name is not None:
            self.name = name
        self.ctx: TrajectoryContext | None = None

    def bind(self, ctx: TrajectoryContext) -> None:
        """Attach the problem's time grid; called by the problem before building factors. A
        grid whose states lack what the family reads (`min_order`) is refused."""
        if ctx.order < self.min_order:
            raise ValueError(f"{self.name} needs the constant-acceleration prior "
                             "(planning.prior: constant_acceleration)")
        self.ctx = ctx

    @abstractmethod
    def groups(self) -> np.ndarray:
        """(G, arity) support-state indices of every instance."""

    @abstractmethod
    def evaluate(self, X: np.ndarray, jacobian: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """Unweighted residuals (G, m) and Jacobians (G, m, arity * d) at states X (K, d)."""

    def evaluate_rows(self, X: np.ndarray, jacobian: bool = True,
                      first: int = 0) -> tuple[np.ndarray, RowJacobian | None]:
        """Residuals (G, m) and, if asked, only the Jacobian rows that may be nonzero, as a
        `RowJacobian` (the fused GTSAM factors read these; most hinge rows are inactive).
        `first`: only the groups the layout puts in intervals `first` on are needed (a family
        may leave the others' rows out; this default evaluates all). Default: from
        `evaluate`, keeping rows with a nonzero residual or Jacobian."""
        r, J = self.evaluate(X, jacobian)
        if not jacobian:
            return r, None
        g_idx, m_idx = np.nonzero((r != 0) | np.any(J != 0, axis=2))
        return r, RowJacobian(g_idx, m_idx, J[g_idx, m_idx])

    # --- for inverse planning ------------------------------------------------------------
    def cost(self, X: np.ndarray) -> float:
        """Unweighted cost 0.5 * sum ||r||^2 at support states X (K, d)."""
        r, _ = self.evaluate(X, jacobian=False)
        return 0.5 * float(np.sum(r**2))

    def gradient(self, X: np.ndarray) -> np.ndarray:
        """d cost / d X (K, d), unweighted: sum_g J_g^T r_g scattered to the states."""
        r, J = self.evaluate(X, jacobian=True)
        g = self.groups()
        d = X.shape[1]
        grad = np.zeros_like(X)
        per = np.einsum("gm,gmk->gk", r, J).reshape(len(g), g.shape[1], d)
        np.add.at(grad, g, per)
        return grad

    def weighted_cost(self, X: np.ndarray) -> float:
        """weight * cost(X)."""
        return self.weight * self.cost(X)

    # --- GTSAM ---------------------------------------------------------------------------
    def native_factors(self, keys: list[int]) -> list[gtsam.NonlinearFactor] | None:
        """Native GTSAM factors for linear families; None means: evaluate in Python."""
        return None


class RowJacobian:
    """The possibly nonzero Jacobian rows of a family's residuals: row `m_idx[a]` of group
    `g_idx[a]` is `rows[a]` (w.r.t. the group's states, arity * d); every other row is 0.
    The fused factors place them by group (`graph.IntervalLayout`)."""

    def __init__(self, g_idx: np.ndarray, m_idx: np.ndarray, rows: np.ndarray):
        self.g_idx, self.m_idx, self.rows = g_idx, m_idx, rows

    def dense(self, shape: tuple[int, int, int]) -> np.ndarray:
        """The full (G, m, arity * d) Jacobian."""
        J = np.zeros(shape)
        J[self.g_idx, self.m_idx] = self.rows
        return J


class LinearFamily(FactorFamily):
    """A family whose residual is linear, r_g = A_g [x_a; x_b; ...] - b_g: native factors.

    Subclasses implement `blocks()` -> (A (G, m, arity * d), b (G, m)).
    """

    linear = True

    @abstractmethod
    def blocks(self) -> tuple[np.ndarray, np.ndarray]:
        """A (G, m, arity * d) and b (G, m) of the affine residual."""

    def evaluate(self, X: np.ndarray, jacobian: bool = True):
        """r = A x - b for every group (exact; the Jacobian is A)."""
        A, b = self.blocks()
        g = self.groups()
        x = X[g].reshape(len(g), -1)
        r = np.einsum("gmk,gk->gm", A, x) - b
        return r, (A if jacobian else None)

    def native_factors(self, keys: list[int]) -> list[gtsam.NonlinearFactor]:
        """One JacobianFactor per group inside a LinearContainerFactor (linearized at 0)."""
        A, b = self.blocks()
        d = self.ctx.state_dim
        out = []
        for gi, grp in enumerate(self.groups()):
            m = A.shape[1]
            noise = gtsam.noiseModel.Isotropic.Sigma(m, 1.0 / np.sqrt(max(self.weight, 1e-300)))
            terms = [(keys[s], A[gi][:, j * d : (j + 1) * d]) for j, s in enumerate(grp)]
            if len(terms) == 1:
                jf = gtsam.JacobianFactor(terms[0][0], terms[0][1], b[gi], noise)
            elif len(terms) == 2:
                jf = gtsam.JacobianFactor(terms[0][0], terms[0][1], terms[1][0], terms[1][1], b[gi], noise)
            else:  # pragma: no cover - no linear family here touches three states
                raise NotImplementedError("linear groups of more than two states")
            zero = gtsam.Values()
            for s in grp:
                zero.insert(keys[s], np.zeros(d))
            out.append(gtsam.LinearContainerFactor(jf, zero))
        return out


def numerical_jacobian(fun, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian of fun: R^k -> R^m at x (m, k)."""
    x = np.asarray(x, float)
    f0 = np.asarray(fun(x))
    J = np.zeros((f0.size, x.size))
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = eps
        J[:, k] = (np.asarray(fun(x + e)).ravel() - np.asarray(fun(x - e)).ravel()) / (2 * eps)
    return J
