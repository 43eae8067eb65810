"""Shared machinery of families evaluated between support states (at GP-interpolated points).

A hinge h(x(t_i + tau)) at the interval's checked points is pulled back to the two support
states through x(t_i + tau) = Lambda x_i + Psi x_{i+1}. Each entity (a sphere, a joint)
gets one row per interval, r = sqrt(sum_tau h^2), so the family's cost is exactly
0.5 * sum of all hinge terms squared while the factor stays small.
"""

from __future__ import annotations

import numba
import numpy as np

from factors.arrays import add_outer
from factors.family import FactorFamily, RowJacobian


@numba.njit(cache=True)
def _term_rows(idx, p_idx, e_idx, hv, dh, lam, psi, n_entities):
    """The distinct nonzero rows of hinge terms (`aggregate_terms`), sorted: their index
    interval * E + entity (rows,), r = sqrt(sum h^2) (rows,) and Jacobian
    sum_tau h dh/dS [Lambda_p, Psi_p] / r (rows, 2 o n). Each row's sums run over its terms
    in their given order (a stable sort groups them)."""
    A, E = len(p_idx), n_entities
    d = dh.shape[1]
    o = lam.shape[1]
    n = d // o
    flat = np.empty(A, np.int64)
    for a in range(A):
        flat[a] = idx[p_idx[a]] * E + e_idx[a]
    order = np.argsort(flat, kind="mergesort")
    n_rows = 0
    for a in range(A):
        if a == 0 or flat[order[a]] != flat[order[a - 1]]:
            n_rows += 1
    rows = np.empty(n_rows, np.int64)
    r = np.zeros(n_rows)
    J = np.zeros((n_rows, 2 * d))
    u = -1
    for a in range(A):
        e = order[a]
        if a == 0 or flat[e] != flat[order[a - 1]]:
            u += 1
            rows[u] = flat[e]
        r[u] += hv[e] * hv[e]
        p = p_idx[e]
        for k in range(d):
            w = hv[e] * dh[e, k]
            if w == 0.0:
                continue
            s, j = k // n, k % n  # row s (0: q, 1: qd, 2: qdd) of joint j's block
            for c in range(o):
                J[u, c * n + j] += w * lam[p, s, c]
                J[u, d + c * n + j] += w * psi[p, s, c]
    for u in range(n_rows):  # d r / d x = sum_tau h dh/dx / r
        r[u] = np.sqrt(r[u])
        if r[u] > 0:
            for col in range(2 * d):
                J[u, col] /= r[u]
    return rows, r, J


@numba.njit(cache=True)
def aggregate_terms(idx, p_idx, e_idx, hv, dh, lam, psi, n_intervals, n_entities, jacobian):
    """The rows of hinge terms (values hv (A,) of entity e_idx at point p_idx, the points of
    interval idx[p]): r (G, E) = sqrt(sum h^2) per interval and entity and, with `jacobian`,
    for each distinct nonzero row (interval * E + entity, sorted) its Jacobian
    sum_tau h dh/dS [Lambda_p, Psi_p] / r (rows, 2 o n) (dh/dS (A, o n); Lambda's and Psi's
    per-joint o x o blocks (P, o, o), `TrajectoryContext.interval_blocks`). The sums run over
    the terms in their given order."""
    A, E = len(p_idx), n_entities
    d = dh.shape[1]
    r = np.zeros(n_intervals * E)
    if not jacobian or A == 0:
        flat = np.empty(A, np.int64)
        for a in range(A):
            flat[a] = idx[p_idx[a]] * E + e_idx[a]
            r[flat[a]] += hv[a] * hv[a]
        # the square roots where a term landed only (most of the (G, E) of a family of many
        # entities, the self-collision pairs, get none): an entry is negated when rooted,
        # so one with several terms is rooted once, then made positive
        for f in flat:
            if r[f] > 0.0:
                r[f] = -np.sqrt(r[f])
        for f in flat:
            if r[f] < 0.0:
                r[f] = -r[f]
        return r.reshape(n_intervals, E), np.zeros(0, np.int64), np.zeros((0, 2 * d))
    rows, values, J = _term_rows(idx, p_idx, e_idx, hv, dh, lam, psi, E)
    for u in range(len(rows)):
        r[rows[u]] = values[u]
    return r.reshape(n_intervals, E), rows, J


@numba.njit(cache=True)
def interval_information(H, idx, p_idx, e_idx, hv, dh, lam, psi, n_entities, scale):
    """Add the rows of hinge terms (`_term_rows`, the arguments of `aggregate_terms`) times
    `scale` (sqrt of the weight) to their intervals' augmented information H (I, 2 o n + 1,
    2 o n + 1) += [J; r] [J; r]^T, without the (G, E) residuals: what `aggregate_terms` then
    `graph.accumulate_information` add, in the same order."""
    rows, values, J = _term_rows(idx, p_idx, e_idx, hv, dh, lam, psi, n_entities)
    width = H.shape[2]
    row = np.empty(width)
    for u in range(len(rows)):
        b = rows[u] // n_entities
        for c in range(width - 1):
            row[c] = scale * J[u, c]
        row[width - 1] = scale * values[u]
        add_outer(H, b, row)


class IntervalFamily(FactorFamily):
    """Base: groups are the intervals (i, i+1); subclasses give hinge values per point.

    `points_per_interval` (default: the problem's `interp_per_interval`) sets how many
    GP-interpolated points of each interval the family checks.
    """

    points_per_interval: int | None = None

    def groups(self) -> np.ndarray:
        """Consecutive pairs (i, i+1)."""
        K = self.ctx.n_states
        return np.stack([np.arange(K - 1), np.arange(1, K)], axis=1)

    def hinge(self, S: np.ndarray, jacobian: bool):
        """At interpolated states S (P, o n): h (P, E) and, if asked, the active entries as
        (p_idx, e_idx, dh/dS (A, o n)); the active entries are every nonzero entry of h.
        Override this or `hinge_terms`."""
        raise NotImplementedError

    def hinge_terms(self, S: np.ndarray, jacobian: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                  np.ndarray | None, int]:
        """The nonzero hinge terms at interpolated states S (P, o n): point and entity indices,
        values, dh/dS (A, o n) if asked, and the number of entities E. By default from the
        dense `hinge`; families with few nonzero terms among many override it."""
        h, active = self.hinge(S, jacobian)
        if jacobian:
            p_idx, e_idx, dh = active
        else:
            (p_idx, e_idx), dh = np.nonzero(h), None
        return p_idx, e_idx, h[p_idx, e_idx], dh, h.shape[1]

    def evaluate(self, X: np.ndarray, jacobian: bool = True):
        """Aggregated rows (G, E) and Jacobians (G, E, 2 o n) w.r.t. (x_i, x_{i+1})."""
        r, rows = self.evaluate_rows(X, jacobian)
        if not jacobian:
            return r, None
        return r, rows.dense((*r.shape, 2 * self.ctx.state_dim))

    def evaluate_rows(self, X: np.ndarray, jacobian: bool = True,
                      first: int = 0) -> tuple[np.ndarray, RowJacobian | None]:
        """Aggregated rows (G, E) and the Jacobian rows of the active entities only; with
        `first`, of the intervals from `first` on (the earlier rows are zero)."""
        terms, E = self._terms(X, jacobian, first)
        r, rows, J = aggregate_terms(*terms, self.ctx.n_states - 1, E, jacobian)
        if not jacobian:
            return r, None
        return r, RowJacobian(rows // E, rows % E, J)

    def add_information(self, H: np.ndarray, X: np.ndarray, first: int, scale: float) -> None:
        """Add the Gauss-Newton model of the rows from interval `first` on at states X, times
        `scale` (sqrt of the weight), to the intervals' augmented information H (I, 2 o n + 1,
        2 o n + 1), in one compiled call that makes neither the (G, E) residuals nor the
        `RowJacobian` (`BatchEvaluator.information_at`)."""
        terms, E = self._terms(X, True, first)
        interval_information(H, *terms, E, scale)

    def _terms(self, X: np.ndarray, jacobian: bool, first: int):
        """The hinge terms of the points from interval `first` on at states X, as the row
        kernels take them: (idx, p_idx, e_idx, hv, dh, lam, psi) and E."""
        ctx = self.ctx
        S = ctx.interval_states(X, self.points_per_interval)
        idx, lam, psi = ctx.interval_blocks(self.points_per_interval)
        p0 = int(np.searchsorted(idx, first))  # the points are grouped by interval
        p_idx, e_idx, hv, dh, E = self.hinge_terms(S[p0:], jacobian)
        if jacobian and len(p_idx):
            dh = np.ascontiguousarray(dh, float)
        else:
            dh = np.zeros((0, ctx.state_dim))
        terms = (idx, np.ascontiguousarray(p_idx + p0, np.int64), np.ascontiguousarray(e_idx, np.int64),
                 np.ascontiguousarray(hv, float), dh, lam, psi)
        return terms, E
