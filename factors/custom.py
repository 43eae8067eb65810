"""A family of the user's own: a residual function of the support states, vectorized.

`fn(X)` maps states (B, d) (positions, velocities and, with the constant-acceleration
prior, accelerations: d = o n) to residuals (B, m); `jac(X)` gives (B, m, d), or central
differences are used (for prototyping). It applies to the support states listed in
`states` (default all).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from factors.family import FactorFamily


class StateResidual(FactorFamily):
    """Unary residual r(x_k) at each selected support state k."""

    def __init__(
        self,
        name: str,
        fn: Callable[[np.ndarray], np.ndarray],
        weight: float = 1.0,
        jac: Callable[[np.ndarray], np.ndarray] | None = None,
        states: Iterable[int] | None = None,
        eps: float = 1e-6,
    ):
        super().__init__(weight, name=name)
        self.fn = fn
        self.jac = jac
        self._states = None if states is None else np.asarray(list(states), int)
        self.eps = eps

    def groups(self) -> np.ndarray:
        """The selected states (negative indices count from the end)."""
        K = self.ctx.n_states
        s = np.arange(K) if self._states is None else np.mod(self._states, K)
        return s[:, None]

    def evaluate(self, X: np.ndarray, jacobian: bool = True):
        """r (G, m) and dr/dx (G, m, d): analytic if `jac` was given, else numerical."""
        Xs = X[self.groups()[:, 0]]
        r = np.asarray(self.fn(Xs), float).reshape(len(Xs), -1)
        if not jacobian:
            return r, None
        if self.jac is not None:
            return r, np.asarray(self.jac(Xs), float).reshape(r.shape + (X.shape[1],))
        J = np.empty(r.shape + (X.shape[1],))
        for k in range(X.shape[1]):
            e = np.zeros(X.shape[1])
            e[k] = self.eps
            rp = np.asarray(self.fn(Xs + e), float).reshape(r.shape)
            rm = np.asarray(self.fn(Xs - e), float).reshape(r.shape)
            J[:, :, k] = (rp - rm) / (2 * self.eps)
        return r, J
