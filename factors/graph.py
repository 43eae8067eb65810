"""Turn factor families into one gtsam.NonlinearFactorGraph.

Linear families give native factors. The nonlinear families are evaluated together, in
one vectorized pass per linearization point, by a shared `BatchEvaluator`; the GTSAM side
is one `CustomFactor` per interval (i, i+1) whose rows (pre-whitened by sqrt(weight)) are
looked up from that pass and compressed to 2 * 2n + 1 rows by a QR of [J r]. A unary
group at state k lives in interval min(k, K-2). So a linearization costs one numpy pass
plus K-1 cheap Python callbacks, not one Python call per sphere and time step (see
DESIGN.md, "Performance facts").
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from factors.family import FactorFamily, RowJacobian


class BatchEvaluator:
    """Evaluates all nonlinear families at the states held in a gtsam.Values, with a cache.

    The cache holds the last few passes (an optimizer alternates between a linearization
    point and trial points); a factor's entry is valid when the states of its own keys
    equal those the pass used, since each group depends only on its own states.
    """

    def __init__(self, families: list[FactorFamily], keys: list[int], state_dim: int, slots: int = 3):
        self.families = families
        self.keys = keys
        self.d = state_dim
        self.slots = slots
        self._passes: list[tuple[np.ndarray, bool, list]] = []  # (X, has_jacobian, results)
        self.results: list[tuple[np.ndarray, RowJacobian | None]] = []
        self.passes = 0

    @property
    def X(self) -> np.ndarray | None:
        """States of the most recent pass (None before the first)."""
        return self._passes[0][0] if self._passes else None

    def states(self, values: gtsam.Values) -> np.ndarray:
        """All support states (K, 2n) from a Values."""
        return np.array([values.atVector(k) for k in self.keys])

    def ensure(self, values: gtsam.Values, idx: tuple[int, ...], own: np.ndarray, jacobian: bool):
        """Make `results` those of a pass that used `own` at states `idx` (with Jacobians if
        asked), reusing a cached pass when one matches."""
        sel = list(idx)
        for n, (X, has_j, results) in enumerate(self._passes):
            if (has_j or not jacobian) and np.array_equal(X[sel], own):
                if n:
                    self._passes.insert(0, self._passes.pop(n))
                self.results = results
                return
        self.evaluate(self.states(values), jacobian)

    def invalidate(self) -> None:
        """Forget every cached pass (the families' data changed, e.g. a new obstacle)."""
        self._passes.clear()

    def evaluate(self, X: np.ndarray, jacobian: bool) -> None:
        """One vectorized pass of every family at X."""
        self.results = [f.evaluate_rows(X, jacobian) for f in self.families]
        self._passes.insert(0, (X.copy(), jacobian, self.results))
        del self._passes[self.slots:]
        self.passes += 1


@dataclass
class _Member:
    family: int
    group: int
    slots: tuple[int, ...]  # position of each of the group's states in the factor's keys
    scale: float


def _fused_factor(ev: BatchEvaluator, idx: tuple[int, int], members: list[_Member]):
    """One CustomFactor on states idx = (i, i+1) holding the rows of `members`.

    Its rows are compressed: with all nonzero rows stacked as [J r] (J over both states),
    the factor returns the triangular factor R of [J r] = Q R, so J'^T J' = J^T J,
    J'^T r' = J^T r and ||r'|| = ||r||: the Gauss-Newton system and the error are exactly
    those of the full rows, in 2 * 2n + 1 rows however many spheres are active.
    """
    d = ev.d
    keys = [ev.keys[i] for i in idx]
    width = len(keys) * d
    dim = width + 1

    full = [m.slots == tuple(range(len(keys))) for m in members]  # rows span the factor's states

    def stacked(jacobian: bool):
        rs, Js = [], []
        for m, spans in zip(members, full):
            r, rows = ev.results[m.family]
            rg = r[m.group]
            if not jacobian:
                rs.append(m.scale * rg[rg != 0])
                continue
            nz, Jraw = rows.of(m.group)  # the rows that may be nonzero (RowJacobian)
            if not len(nz):
                continue
            if spans:
                Js.append(m.scale * Jraw)
            else:
                Jg = np.zeros((len(nz), width))
                for j, slot in enumerate(m.slots):
                    Jg[:, slot * d : (slot + 1) * d] += m.scale * Jraw[:, j * d : (j + 1) * d]
                Js.append(Jg)
            rs.append(m.scale * rg[nz])
        if not rs:
            return np.zeros(0), (np.zeros((0, width)) if jacobian else None)
        return np.concatenate(rs), (np.vstack(Js) if jacobian else None)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H):
        own = np.array([values.atVector(k) for k in keys])
        ev.ensure(values, idx, own, H is not None)
        r, J = stacked(H is not None)
        out = np.zeros(dim)
        if H is None:
            out[0] = np.linalg.norm(r)
            return out
        A = np.hstack([J, r[:, None]])
        if len(A) > dim:
            A = np.linalg.qr(A, mode="r")
        out[: len(A)] = A[:, width]
        for j in range(len(keys)):
            Hj = np.zeros((dim, d))
            Hj[: len(A)] = A[:, j * d : (j + 1) * d]
            H[j] = Hj
        return out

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
        K = len(keys)
        self.buckets: dict[int, list[_Member]] = {i: [] for i in range(K - 1)}
        for fi, fam in enumerate(nonlinear):
            scale = float(np.sqrt(fam.weight))
            for gi, grp in enumerate(fam.groups()):
                first = int(min(grp.min(), K - 2))
                slots = tuple(int(s - first) for s in grp)
                if max(slots) > 1:
                    raise ValueError(f"{fam.name}: a group spans more than two consecutive states")
                self.buckets[first].append(_Member(fi, gi, slots, scale))

    def native(self) -> list[gtsam.NonlinearFactor]:
        """Native GTSAM factors of the linear families."""
        out = []
        for fam in self.linear:
            out += fam.native_factors(self.keys)
        return out

    def interval_factor(self, i: int) -> gtsam.CustomFactor | None:
        """The fused factor of interval (i, i+1)."""
        members = self.buckets.get(i, [])
        return _fused_factor(self.evaluator, (i, i + 1), members) if members else None

    def graph(self) -> gtsam.NonlinearFactorGraph:
        """Every factor in one graph."""
        graph = gtsam.NonlinearFactorGraph()
        for f in self.native():
            graph.add(f)
        for i in self.buckets:
            f = self.interval_factor(i)
            if f is not None:
                graph.add(f)
        return graph


def build_graph(
    families: list[FactorFamily], keys: list[int], X0: np.ndarray
) -> tuple[gtsam.NonlinearFactorGraph, BatchEvaluator]:
    """The graph of all families over support-state `keys`; X0 (K, 2n) sizes the rows."""
    builder = GraphBuilder(families, keys, X0)
    return builder.graph(), builder.evaluator
