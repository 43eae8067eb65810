"""The one check every analytic Jacobian in the tests goes through: central differences."""

from __future__ import annotations

import numpy as np


def family_numerical_jacobian(fam, X: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central differences of a family's residuals (G, M) with respect to the states of each
    group: (G, M, s * d) for groups of s states of dimension d, as `fam.evaluate` returns."""
    groups = fam.groups()
    r0, _ = fam.evaluate(X, jacobian=False)
    d = X.shape[1]
    J = np.zeros(r0.shape + (groups.shape[1] * d,))
    for j in range(groups.shape[1]):
        for k in range(d):
            for g, grp in enumerate(groups):
                Xp, Xm = X.copy(), X.copy()
                Xp[grp[j], k] += eps
                Xm[grp[j], k] -= eps
                rp, rm = fam.evaluate(Xp, False)[0][g], fam.evaluate(Xm, False)[0][g]
                J[g, :, j * d + k] = (rp - rm) / (2 * eps)
    return J


def assert_jacobian(J: np.ndarray, numerical: np.ndarray, atol: float = 1e-6, relative: bool = False,
                    what: str = "") -> None:
    """Assert an analytic Jacobian equals its finite-difference one entry by entry: within
    `atol`, or with `relative` within atol times the largest entry (at least 1)."""
    assert J.shape == numerical.shape, f"{what}: shape {J.shape} != {numerical.shape}"
    tol = atol * max(1.0, float(np.abs(numerical).max())) if relative else atol
    err = float(np.abs(J - numerical).max()) if J.size else 0.0
    assert err <= tol, f"{what}: max |J - J_numerical| = {err:.3g} > {tol:.3g}"


def assert_family_jacobian(fam, X: np.ndarray, atol: float = 1e-6, relative: bool = False,
                           eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Assert a family's Jacobian at states X against central differences; returns (r, J)."""
    r, J = fam.evaluate(X, jacobian=True)
    assert_jacobian(J, family_numerical_jacobian(fam, X, eps), atol, relative, fam.name)
    return r, J
