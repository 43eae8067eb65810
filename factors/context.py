"""The time grid and dimensions every factor family of one trajectory problem shares."""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np

from factors.arrays import same_array
from factors.gp import interpolation_blocks


@numba.njit(cache=True)
def interpolate_points(idx, lam, psi, X):
    """States (P, o n) at checked points p in interval idx[p] from support states X (K, o n):
    per joint, lam[p] (q, qd, ...)_i + psi[p] (q, qd, ...)_{i+1} with the o x o blocks
    (P, o, o)."""
    o = lam.shape[1]
    n = X.shape[1] // o
    S = np.empty((len(idx), o * n))
    for p in range(len(idx)):
        i = idx[p]
        for r in range(o):
            for j in range(n):
                v = 0.0
                for c in range(o):
                    v += lam[p, r, c] * X[i, c * n + j] + psi[p, r, c] * X[i + 1, c * n + j]
                S[p, r * n + j] = v
    return S


@dataclass(frozen=True)
class TrajectoryContext:
    """Support times (seconds), joint count, the GP's Qc and its order, plus interpolation
    operators.

    `order` is the number of derivatives in a state (`factors.gp`): 2 for the
    constant-velocity prior (x = [q; qd]), 3 for the constant-acceleration prior
    (x = [q; qd; qdd]).

    `interp_per_interval` points (including the interval's start) are checked between two
    support states by families that look between them (obstacles, limits); the last
    interval also includes its end.
    """

    times: np.ndarray
    n_joints: int
    qc: np.ndarray
    interp_per_interval: int = 6
    order: int = 2
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def n_states(self) -> int:
        """Number of support states K."""
        return len(self.times)

    @property
    def state_dim(self) -> int:
        """Dimension of one support state: o n (positions, velocities and, for order 3,
        accelerations)."""
        return self.order * self.n_joints

    def part(self, k: int) -> slice:
        """The columns of a state's k-th part: 0 positions, 1 velocities, 2 accelerations."""
        if not 0 <= k < self.order:
            raise ValueError(f"a state of order {self.order} has no part {k}")
        n = self.n_joints
        return slice(k * n, (k + 1) * n)

    def interval_taus(self, i: int, m: int | None = None) -> np.ndarray:
        """Offsets (s) from t_i of the m points (default `interp_per_interval`) checked in
        interval i; the last interval also includes its end."""
        dt = self.times[i + 1] - self.times[i]
        m = m or self.interp_per_interval
        last = i == self.n_states - 2
        return np.linspace(0.0, dt, m + 1)[: m + (1 if last else 0)]

    def interval_blocks(self, m: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(interval index (P,), Lambda's and Psi's per-joint o x o blocks (P, o, o)) of all
        checked points, m per interval (default `interp_per_interval`): the interpolated
        state's (q_j, qd_j, ...) is lam (q_j, qd_j, ...)_i + psi (q_j, qd_j, ...)_{i+1} for
        every joint j (`interpolation_blocks`)."""
        m = m or self.interp_per_interval
        key = ("blocks", m)
        if key not in self._cache:
            per_interval = [self.interval_taus(i, m) for i in range(self.n_states - 1)]
            taus = np.concatenate(per_interval)
            idx = np.repeat(np.arange(self.n_states - 1), [len(t) for t in per_interval])
            lam, psi = interpolation_blocks(taus, self.times[idx + 1] - self.times[idx], self.order)
            self._cache[key] = (idx, lam, psi)
        return self._cache[key]

    def interval_states(self, X: np.ndarray, m: int | None = None) -> np.ndarray:
        """States (P, o n) at all checked points, from support states X (K, o n)."""
        last = self._cache.get("states")  # the families of one pass ask for the same X
        if last is not None and last[0] == m and same_array(last[1], X):
            return last[2]
        idx, lam, psi = self.interval_blocks(m)
        S = interpolate_points(idx, lam, psi, np.ascontiguousarray(X, float))
        S.flags.writeable = False
        self._cache["states"] = (m, X.copy(), S)
        return S
