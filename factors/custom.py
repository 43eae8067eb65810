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
        """The selected states (negative indices count from the end); an index outside the
        K support states is an error, not a silent wrap."""
        K = self.ctx.n_states
        if self._states is None:
            return np.arange(K)[:, None]
        bad = self._states[(self._states >= K) | (self._states < -K)]
        if len(bad):
            raise ValueError(f"family {self.name!r}: states {bad.tolist()} outside the {K} support states")
        return np.mod(self._states, K)[:, None]

    def evaluate(self, X: np.ndarray, jacobian: bool = True):
        """r (G, m) and dr/dx (G, m, d): analytic if `jac` was given, else numerical. The
        user's functions must return exactly those shapes (a transposed residual is an
        error, not reshaped into the wrong rows)."""
        Xs = X[self.groups()[:, 0]]
        r = np.asarray(self.fn(Xs), float)
        if r.ndim == 1 and len(Xs) == 1:
            r = r[None]
        if r.ndim != 2 or r.shape[0] != len(Xs):
            raise ValueError(f"family {self.name!r}: fn returned shape {r.shape} for {len(Xs)} states; "
                             f"it must be ({len(Xs)}, m)")
        if not jacobian:
            return r, None
        if self.jac is not None:
            J = np.asarray(self.jac(Xs), float)
            if J.shape != r.shape + (X.shape[1],):
                raise ValueError(f"family {self.name!r}: jac returned shape {J.shape}, expected "
                                 f"{r.shape + (X.shape[1],)}")
            return r, J
        J = np.empty(r.shape + (X.shape[1],))
        for k in range(X.shape[1]):
            e = np.zeros(X.shape[1])
            e[k] = self.eps
            rp = np.asarray(self.fn(Xs + e), float).reshape(r.shape)
            rm = np.asarray(self.fn(Xs - e), float).reshape(r.shape)
            J[:, :, k] = (rp - rm) / (2 * self.eps)
        return r, J
