"""Turn factor families into one gtsam.NonlinearFactorGraph.

Linear families give native factors. The nonlinear families are evaluated together, in
one vectorized pass per linearization point, by a shared `BatchEvaluator`; the GTSAM side
is one `CustomFactor` per interval (i, i+1) whose rows (pre-whitened by sqrt(weight)) come
from that pass, in 2d + 1 rows: the rows themselves where they fit, else the
triangular factor of a QR of [J r] (batched over the intervals, once per pass,
`IntervalLayout`). A unary group at state k lives in interval min(k, K-2). So a
linearization costs one pass (compiled inner loops) plus K-1 Python callbacks that look
their rows up, not one Python call per sphere and time step (see DESIGN.md, "Performance
facts"). The same pass also gives each interval's Gauss-Newton model in information form
(`IntervalLayout.information`), which the replanner hands iSAM2 as linear factors.
d is the dimension of a support state (`TrajectoryContext.state_dim`).
"""

from __future__ import annotations

from collections.abc import Callable

import gtsam
import numba
import numpy as np

from factors.arrays import add_outer, same_array
from factors.family import FactorFamily, RowJacobian


class BatchEvaluator:
    """Evaluates all nonlinear families at the states held in a gtsam.Values, with a cache.

    The cache holds the last few passes (an optimizer alternates between a linearization
    point and trial points); a factor's entry is valid when the states of its own keys
    equal those the pass used, since each group depends only on its own states. Each
    pass's rows are compressed for all intervals at once (`interval_rows`), the first time
    a factor asks. When some families' data change (a new obstacle, a moved target),
    `invalidate(those)` forgets only their results: a cached pass at the same states then
    evaluates only those families again. A pass may cover only the intervals from `first`
    on (`information_at`: the intervals an update leaves free); the fused factors' own reads
    (`ensure`) need a pass over all of them. A pass `information_at` makes itself keeps no
    rows of the families that add their models to the information directly (the interval
    families, `add_information`); a read that needs their rows evaluates them then.
    """

    def __init__(self, families: list[FactorFamily], keys: list[int], state_dim: int, slots: int = 3):
        self.families = families
        self.keys = keys
        self.d = state_dim
        self.slots = slots
        self._passes: list[dict] = []  # {"X", "jacobian", "first", "results", compressed rows}
        self.results: list[tuple[np.ndarray, RowJacobian | None]] = []
        self._current: dict | None = None
        self.passes = 0
        self.layout = IntervalLayout(families, len(keys), state_dim)

    @property
    def X(self) -> np.ndarray | None:
        """States of the most recent pass (None before the first)."""
        return self._passes[0]["X"] if self._passes else None

    def states(self, values: gtsam.Values) -> np.ndarray:
        """All support states (K, d) from a Values."""
        return np.array([values.atVector(k) for k in self.keys])

    def ensure(self, values: gtsam.Values, idx: tuple[int, ...], own: np.ndarray, jacobian: bool):
        """Make `results` those of a pass that used `own` at states `idx` (with Jacobians if
        asked), reusing a cached pass when one matches."""
        sel = list(idx)
        if not self._reuse(lambda e: (e["jacobian"] or not jacobian) and not e["first"]
                           and same_array(e["X"][sel], own)):
            self.evaluate(self.states(values), jacobian)

    def information_at(self, X: np.ndarray, first: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The Gauss-Newton models of the fused factors of the intervals from `first` on at
        states X (K, d), in information form: G = J^T J (I - first, 2d, 2d),
        g = -J^T r (I - first, 2d) and f = r^T r (I - first,), J and r the whitened rows
        w.r.t. (x_i, x_{i+1}) (`IntervalLayout.information`). A cached pass with Jacobians
        that covers them is reused (the families `invalidate` forgot evaluated again);
        otherwise this is a pass of its own, in which the families that can
        (`add_information`, the interval families) add their models directly and keep no
        rows (the fused factors' reads, `ensure`, evaluate those when they need them)."""
        entry = self._find(lambda e: e["jacobian"] and e["first"] <= first and same_array(e["X"], X))
        if entry is None:
            entry = self._push(X, True, first, [None] * len(self.families))
        if "info" not in entry:
            results, X_pass, first_pass = entry["results"], entry["X"], entry["first"]
            for i, fam in enumerate(self.families):
                if results[i] is None and not hasattr(fam, "add_information"):
                    results[i] = fam.evaluate_rows(X_pass, True, first_pass)

            def add(i: int, H: np.ndarray, scale: float) -> None:
                self.families[i].add_information(H, X_pass, first_pass, scale)

            entry["info"] = self.layout.information(results, add)
        return tuple(a[first:] for a in entry["info"])

    def _find(self, matches) -> dict | None:
        """The first cached pass for which `matches(entry)` holds, made the current one (and
        the first in the cache), or None."""
        for n, entry in enumerate(self._passes):
            if matches(entry):
                if n:
                    self._passes.insert(0, self._passes.pop(n))
                self.results, self._current = entry["results"], entry
                return entry
        return None

    def _push(self, X: np.ndarray, jacobian: bool, first: int, results: list) -> dict:
        """A new pass at X with these `results` (None: not evaluated yet), made the current
        one; the cache keeps the last `slots`."""
        entry = {"X": X.copy(), "jacobian": jacobian, "first": first, "results": results}
        self._passes.insert(0, entry)
        del self._passes[self.slots:]
        self.passes += 1
        self.results, self._current = results, entry
        return entry

    def _reuse(self, matches) -> bool:
        """Make the first cached pass for which `matches(entry)` holds the current one (the
        families `invalidate` forgot, or an `information_at` pass did not keep, evaluated
        now)."""
        entry = self._find(matches)
        if entry is None:
            return False
        results = entry["results"]
        for i, fam in enumerate(self.families):
            if results[i] is None:
                results[i] = fam.evaluate_rows(entry["X"], entry["jacobian"], entry["first"])
        return True

    def invalidate(self, families: list[FactorFamily] | None = None) -> None:
        """Forget the cached results of `families` (default: all) because their data
        changed (a new obstacle field, a moved target); the others' stay valid."""
        if families is None:
            self._passes.clear()
            self._current = None
            return
        stale = [any(f is g for g in families) for f in self.families]
        for entry in self._passes:
            entry["results"] = [None if s else r for s, r in zip(stale, entry["results"])]
            for key in ("R", "norms", "info"):
                entry.pop(key, None)
        self._current = None

    def evaluate(self, X: np.ndarray, jacobian: bool, first: int = 0) -> None:
        """One vectorized pass of every family at X (of the intervals from `first` on:
        the rows of the earlier ones are left out, and only `information_at` reads such a
        pass)."""
        self._push(X, jacobian, first, [f.evaluate_rows(X, jacobian, first) for f in self.families])

    def interval_rows(self, jacobian: bool) -> np.ndarray:
        """For the current pass, per interval i (rows of the groups `layout` puts there,
        whitened by sqrt(weight)): with Jacobians, R (I, 2d + 1, 2d + 1) with
        R^T R = [J r]^T [J r] (`IntervalLayout.compress`); without, the norms (I,) of the
        residuals."""
        entry = self._current
        key = "R" if jacobian else "norms"
        if key not in entry:
            entry[key] = self.layout.compress(self.results, jacobian)
        return entry[key]


@numba.njit(cache=True)
def scatter_rows(A, fill, bucket, slot, g_idx, m_idx, rows, r, scale, d):
    """Append one family's rows to their intervals' stacks A (I, rows, 2d + 1) of [J r]:
    row a (group g = g_idx[a], residual m_idx[a]) goes to interval bucket[g] at its next free
    row (`fill`, advanced here), the block of the group's j-th state into the columns of its
    slot[g, j] (0: x_i, 1: x_{i+1}), everything times `scale` (sqrt of the weight)."""
    width = A.shape[2] - 1
    for a in range(len(g_idx)):
        g = g_idx[a]
        b = bucket[g]
        pos = fill[b]
        fill[b] += 1
        for j in range(slot.shape[1]):
            c0 = slot[g, j] * d
            for c in range(d):
                A[b, pos, c0 + c] += scale * rows[a, j * d + c]
        A[b, pos, width] = scale * r[g, m_idx[a]]


@numba.njit(cache=True)
def accumulate_information(H, bucket, slot, g_idx, m_idx, rows, r, scale, d):
    """Add one family's rows to their intervals' augmented information H (I, 2d + 1, 2d + 1)
    += [a; e] [a; e]^T: row a (group g = g_idx[a], residual m_idx[a]) with its Jacobian
    rows[a] placed by slot[g, j] (0: x_i, 1: x_{i+1}) and residual e = r[g, m_idx[a]], both
    times `scale` (sqrt of the weight), into interval bucket[g]."""
    width = H.shape[2]
    row = np.zeros(width)
    n_slots = slot.shape[1]
    for a in range(len(g_idx)):
        grp = g_idx[a]
        b = bucket[grp]
        row[:] = 0.0
        for j in range(n_slots):
            c0 = slot[grp, j] * d
            for c in range(d):
                row[c0 + c] += scale * rows[a, j * d + c]
        row[width - 1] = scale * r[grp, m_idx[a]]
        add_outer(H, b, row)


class IntervalLayout:
    """Where each nonlinear family's groups go among the interval factors: group g of
    family f lives in interval `bucket[f][g]` (a unary group at state k in min(k, K-2)), its
    j-th state at slot `slot[f][g, j]` (0: x_i, 1: x_{i+1})."""

    def __init__(self, families: list[FactorFamily], n_states: int, state_dim: int):
        self.n_intervals = n_states - 1
        self.d = state_dim
        self.scale = [float(np.sqrt(f.weight)) for f in families]
        self.bucket: list[np.ndarray] = []
        self.slot: list[np.ndarray] = []
        for fam in families:
            groups = np.asarray(fam.groups())
            first = np.minimum(groups.min(axis=1), n_states - 2)
            slot = groups - first[:, None]
            if slot.max(initial=0) > 1:
                raise ValueError(f"{fam.name}: a group spans more than two consecutive states")
            self.bucket.append(np.ascontiguousarray(first, np.int64))
            self.slot.append(np.ascontiguousarray(slot, np.int64))

    def _family_rows(self, i: int, result: tuple):
        """The row kernels' arguments (`scatter_rows`, `accumulate_information`) for family
        i's pass `result` (with Jacobian rows): its bucket and slot, the rows' group and
        residual indices, the rows, the residuals and the scale, contiguous (None without
        rows)."""
        r, rows = result
        if not len(rows.g_idx):
            return None
        g_idx, m_idx = (np.ascontiguousarray(a, np.int64) for a in (rows.g_idx, rows.m_idx))
        J, res = np.ascontiguousarray(rows.rows, float), np.ascontiguousarray(r, float)
        return self.bucket[i], self.slot[i], g_idx, m_idx, J, res, self.scale[i]

    def _kernel_rows(self, results: list):
        """`_family_rows` of each family of the pass `results` that has Jacobian rows."""
        for i, result in enumerate(results):
            part = self._family_rows(i, result)
            if part is not None:
                yield part

    def information(self, results: list, add: Callable[[int, np.ndarray, float], None] | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The families' pass `results` (with Jacobians) as each interval's Gauss-Newton
        model in information form, G = J^T J (I, 2d, 2d), g = -J^T r (I, 2d)
        and f = r^T r (I,), from the rows directly (no QR): the system `compress`'s R gives
        (R^T R = [J r]^T [J r]), for the linear factors iSAM2 eliminates by Cholesky anyway.
        A family whose result is None adds its own rows: `add(i, H, scale)` (H the augmented
        information (I, 2d + 1, 2d + 1) [J r]^T [J r]); the families add theirs in
        their order either way."""
        d, n_int = self.d, self.n_intervals
        H = np.zeros((n_int, 2 * d + 1, 2 * d + 1))  # [J r]^T [J r]
        for i, result in enumerate(results):
            if result is None:
                add(i, H, self.scale[i])
                continue
            part = self._family_rows(i, result)
            if part is not None:
                accumulate_information(H, *part, d)
        return H[:, : 2 * d, : 2 * d], -H[:, : 2 * d, 2 * d], H[:, 2 * d, 2 * d]

    def compress(self, results: list, jacobian: bool) -> np.ndarray:
        """The families' pass `results` as per-interval R factors or residual norms."""
        d, n_int = self.d, self.n_intervals
        width = 2 * d
        if not jacobian:
            sq = np.zeros(n_int)
            for (r, _), b, s in zip(results, self.bucket, self.scale):
                sq += np.bincount(b, weights=s**2 * (r**2).sum(axis=1), minlength=n_int)
            return np.sqrt(sq)
        parts = list(self._kernel_rows(results))
        count = np.zeros(n_int, np.int64)
        for b, _, g_idx, *_ in parts:
            count += np.bincount(b[g_idx], minlength=n_int)
        A = np.zeros((n_int, max(int(count.max(initial=0)), width + 1), width + 1))  # zero rows pad
        fill = np.zeros(n_int, np.int64)
        for part in parts:
            scatter_rows(A, fill, *part, d)
        # R^T R = A^T A (the same Gauss-Newton system and error): the rows themselves where
        # they fit in width + 1, the triangular factor of their QR where there are more
        R = A[:, : width + 1]
        many = count > width + 1
        if many.any():
            R = R.copy()
            R[many] = np.linalg.qr(A[many], mode="r")
        return R


def _fused_factor(ev: BatchEvaluator, i: int) -> gtsam.CustomFactor:
    """One CustomFactor on states (i, i+1) holding the rows of every nonlinear group that
    `ev.layout` puts in interval i.

    Its rows are compressed: with all nonzero rows stacked as [J r] (J over both states),
    the factor returns [J' r'] = R with R^T R = [J r]^T [J r] (the rows padded with zeros
    when there are at most 2d + 1, else the triangular factor of [J r] = Q R), so
    J'^T J' = J^T J, J'^T r' = J^T r and ||r'|| = ||r||: the Gauss-Newton system and the
    error are exactly those of the full rows, in 2d + 1 rows however many spheres are
    active. All intervals are compressed at once per pass (`BatchEvaluator.interval_rows`).
    """
    d = ev.d
    keys = [ev.keys[i], ev.keys[i + 1]]
    idx = (i, i + 1)
    dim = 2 * d + 1

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H):
        own = np.array([values.atVector(k) for k in keys])
        ev.ensure(values, idx, own, H is not None)
        if H is None:
            out = np.zeros(dim)
            out[0] = ev.interval_rows(False)[i]
            return out
        R = ev.interval_rows(True)[i]
        H[0] = R[:, :d]
        H[1] = R[:, d : 2 * d]
        return R[:, 2 * d].copy()

    return gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(dim), keys, error)


class GraphBuilder:
    """Builds the GTSAM factors of a set of families over support-state `keys`.

    `native()` gives the linear families' factors; `interval_factor(i)` the fused Python
    factor of interval (i, i+1) (None if no nonlinear group lives there). The evaluator is
    shared, so factors built later (for iSAM2 updates) read the same vectorized pass.
    """

    def __init__(self, families: list[FactorFamily], keys: list[int], X0: np.ndarray):
        self.families = [f for f in families if f.weight > 0]
        self.keys = keys
        self.linear = [f for f in self.families if f.linear]
        nonlinear = [f for f in self.families if not f.linear]
        self.evaluator = BatchEvaluator(nonlinear, keys, X0.shape[1])
        self.evaluator.evaluate(X0, jacobian=False)
        # the intervals that hold at least one nonlinear group
        self.buckets: set[int] = set()
        for b in self.evaluator.layout.bucket:
            self.buckets.update(int(i) for i in np.unique(b))

    def native(self) -> list[gtsam.NonlinearFactor]:
        """Native GTSAM factors of the linear families."""
        out = []
        for fam in self.linear:
            out += fam.native_factors(self.keys)
        return out

    def interval_factor(self, i: int) -> gtsam.CustomFactor | None:
        """The fused factor of interval (i, i+1)."""
        return _fused_factor(self.evaluator, i) if i in self.buckets else None

    def linearized_factors(self, X: np.ndarray, intervals,
                           damping: np.ndarray | None = None) -> list[gtsam.LinearContainerFactor]:
        """The fused factors' Gauss-Newton models at states X (K, d) for `intervals` (any
        interval 0..K-2; one with no nonlinear group has a zero model): each a HessianFactor
        on (x_i, x_{i+1}) of G = J^T J, g = -J^T r, f = r^T r (exactly the model of all its
        rows, `BatchEvaluator.information_at`) held at X in a LinearContainerFactor, so iSAM2
        linearizes it anywhere without calling back into Python (it moves g by -G dx). One
        evaluation pass at X for all of them, of the intervals from the first of them on.
        `damping` (K-1, 2d, 2d): the information M_i of a quadratic term
        0.5 dx^T M_i dx centred at X (dx = (x_i - X_i, x_{i+1} - X_{i+1})) added to interval
        i's model (a proximal term)."""
        d = X.shape[1]
        idx = list(intervals)
        if not idx:
            return []
        first, last = min(idx), max(idx)  # the pass covers these intervals only
        G, g, f = self.evaluator.information_at(X, first)
        run = idx == list(range(first, last + 1))  # a run of intervals: slices, no gathers
        rel = slice(0, last + 1 - first) if run else np.asarray(idx) - first
        own = slice(first, last + 1) if run else idx
        # the blocks each factor takes, each a contiguous array for all of them (the
        # bindings copy a strided view per block more slowly), the damping added in them
        blocks = []
        for a, b in ((0, 0), (0, d), (d, d)):
            block = G[rel, a : a + d, b : b + d]
            blocks.append(np.ascontiguousarray(block) if damping is None
                          else block + damping[own, a : a + d, b : b + d])
        g1, g2 = (np.ascontiguousarray(g[rel, a : a + d]) for a in (0, d))
        at = gtsam.Values()
        for j in range(first, last + 2) if run else sorted({j for i in idx for j in (i, i + 1)}):
            at.insert(self.keys[j], X[j])
        k = self.keys
        return [gtsam.LinearContainerFactor(gtsam.HessianFactor(k[i], k[i + 1], A, B, h1, C, h2, fi), at)
                for i, A, B, C, h1, h2, fi in zip(idx, *blocks, g1, g2, f[rel].tolist())]

    def graph(self) -> gtsam.NonlinearFactorGraph:
        """Every factor in one graph."""
        graph = gtsam.NonlinearFactorGraph()
        for f in self.native():
            graph.add(f)
        for i in sorted(self.buckets):
            f = self.interval_factor(i)
            if f is not None:
                graph.add(f)
        return graph


def build_graph(
    families: list[FactorFamily], keys: list[int], X0: np.ndarray
) -> tuple[gtsam.NonlinearFactorGraph, BatchEvaluator]:
    """The graph of all families over support-state `keys`; X0 (K, d) sizes the rows."""
    builder = GraphBuilder(families, keys, X0)
    return builder.graph(), builder.evaluator
