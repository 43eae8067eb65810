"""Turn factor families into one gtsam.NonlinearFactorGraph.

Linear families give native factors. The nonlinear families are evaluated together, in
one vectorized pass per linearization point, by a shared `BatchEvaluator`; the GTSAM side
is one `CustomFactor` per interval (i, i+1) whose rows (pre-whitened by sqrt(weight)) are
looked up from that pass. A unary group at state k lives in interval min(k, K-2). So a
linearization costs one numpy pass plus K-1 cheap Python callbacks, not one Python call
per sphere and time step (see DESIGN.md, "Performance facts").
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from factors.family import FactorFamily


class BatchEvaluator:
    """Evaluates all nonlinear families at the states held in a gtsam.Values, with a cache.

    The cache is valid for a factor when the states of its own keys equal those the last
    pass used, since each group depends only on its own states.
    """

    def __init__(self, families: list[FactorFamily], keys: list[int], state_dim: int):
        self.families = families
        self.keys = keys
        self.d = state_dim
        self.X: np.ndarray | None = None
        self.has_jacobian = False
        self.results: list[tuple[np.ndarray, np.ndarray | None]] = []
        self.passes = 0

    def states(self, values: gtsam.Values) -> np.ndarray:
        """All support states (K, 2n) from a Values."""
        return np.array([values.atVector(k) for k in self.keys])

    def ensure(self, values: gtsam.Values, idx: tuple[int, ...], own: np.ndarray, jacobian: bool):
        """Recompute every family unless the cached pass used `own` at states `idx`."""
        if (
            self.X is not None
            and (self.has_jacobian or not jacobian)
            and np.array_equal(self.X[list(idx)], own)
        ):
            return
        self.evaluate(self.states(values), jacobian)

    def evaluate(self, X: np.ndarray, jacobian: bool) -> None:
        """One vectorized pass of every family at X."""
        self.X = X.copy()
        self.has_jacobian = jacobian
        self.results = [f.evaluate(X, jacobian) for f in self.families]
        self.passes += 1


@dataclass
class _Member:
    family: int
    group: int
    slots: tuple[int, ...]  # position of each of the group's states in the factor's keys
    scale: float


def _fused_factor(ev: BatchEvaluator, idx: tuple[int, int], members: list[_Member]):
    rows = []
    for m in members:
        r, _ = ev.results[m.family]
        rows.append(r.shape[1])
    total = int(sum(rows))
    d = ev.d
    keys = [ev.keys[i] for i in idx]

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H):
        own = np.array([values.atVector(k) for k in keys])
        ev.ensure(values, idx, own, H is not None)
        r_out = np.empty(total)
        J_out = [np.zeros((total, d)) for _ in keys] if H is not None else None
        row = 0
        for m, mrows in zip(members, rows):
            r, J = ev.results[m.family]
            r_out[row:row + mrows] = m.scale * r[m.group]
            if J_out is not None:
                Jg = J[m.group]
                for j, slot in enumerate(m.slots):
                    J_out[slot][row:row + mrows] += m.scale * Jg[:, j * d:(j + 1) * d]
            row += mrows
        if H is not None:
            for j in range(len(keys)):
                H[j] = J_out[j]
        return r_out

    return gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(total), keys, error)


def build_graph(
    families: list[FactorFamily], keys: list[int], X0: np.ndarray
) -> tuple[gtsam.NonlinearFactorGraph, BatchEvaluator]:
    """The graph of all families over support-state `keys`; X0 (K, 2n) sizes the rows."""
    graph = gtsam.NonlinearFactorGraph()
    nonlinear = []
    for fam in families:
        if fam.weight == 0:
            continue
        native = fam.native_factors(keys)
        if native is not None:
            for f in native:
                graph.add(f)
        else:
            nonlinear.append(fam)
    K = len(keys)
    ev = BatchEvaluator(nonlinear, keys, X0.shape[1])
    if not nonlinear:
        return graph, ev
    ev.evaluate(X0, jacobian=False)
    buckets: dict[int, list[_Member]] = {i: [] for i in range(K - 1)}
    for fi, fam in enumerate(nonlinear):
        scale = float(np.sqrt(fam.weight))
        for gi, grp in enumerate(fam.groups()):
            first = int(min(grp.min(), K - 2))
            slots = tuple(int(s - first) for s in grp)
            if max(slots) > 1:
                raise ValueError(f"{fam.name}: a group spans more than two consecutive states")
            buckets[first].append(_Member(fi, gi, slots, scale))
    for i, members in buckets.items():
        if members:
            graph.add(_fused_factor(ev, (i, i + 1), members))
    return graph, ev
