"""The time grid and dimensions every factor family of one trajectory problem shares."""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np

from factors.arrays import same_array
from factors.gp import interpolation_blocks


@numba.njit(cache=True)
def interpolate_points(idx, lam, psi, X):
    """States (P, 2n) at checked points p in interval idx[p] from support states X (K, 2n):
    per joint, lam[p] (q, q_dot)_i + psi[p] (q, q_dot)_{i+1} with the 2x2 blocks (P, 2, 2)."""
    n = X.shape[1] // 2
    S = np.empty((len(idx), 2 * n))
    for p in range(len(idx)):
        i = idx[p]
        for r in range(2):
            for j in range(n):
                a = lam[p, r, 0] * X[i, j] + lam[p, r, 1] * X[i, n + j]
                b = psi[p, r, 0] * X[i + 1, j] + psi[p, r, 1] * X[i + 1, n + j]
                S[p, r * n + j] = a + b
    return S


@dataclass(frozen=True)
class TrajectoryContext:
    """Support times (seconds), joint count and the GP's Qc, plus interpolation operators.

    `interp_per_interval` points (including the interval's start) are checked between two
    support states by families that look between them (obstacles, limits); the last
    interval also includes its end.
    """

    times: np.ndarray
    n_joints: int
    qc: np.ndarray
    interp_per_interval: int = 6
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def n_states(self) -> int:
        """Number of support states K."""
        return len(self.times)

    @property
    def state_dim(self) -> int:
        """Dimension of one support state: positions and velocities, 2 n."""
        return 2 * self.n_joints

    def interval_taus(self, i: int, m: int | None = None) -> np.ndarray:
        """Offsets (s) from t_i of the m points (default `interp_per_interval`) checked in
        interval i; the last interval also includes its end."""
        dt = self.times[i + 1] - self.times[i]
        m = m or self.interp_per_interval
        last = i == self.n_states - 2
        return np.linspace(0.0, dt, m + 1)[: m + (1 if last else 0)]

    def interval_blocks(self, m: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(interval index (P,), Lambda's and Psi's per-joint 2x2 blocks (P, 2, 2)) of all
        checked points, m per interval (default `interp_per_interval`): the interpolated
        state's (q_j, q_dot_j) is lam (q_j, q_dot_j)_i + psi (q_j, q_dot_j)_{i+1} for every
        joint j (`interpolation_blocks`)."""
        m = m or self.interp_per_interval
        key = ("blocks", m)
        if key not in self._cache:
            per_interval = [self.interval_taus(i, m) for i in range(self.n_states - 1)]
            taus = np.concatenate(per_interval)
            idx = np.repeat(np.arange(self.n_states - 1), [len(t) for t in per_interval])
            lam, psi = interpolation_blocks(taus, self.times[idx + 1] - self.times[idx])
            self._cache[key] = (idx, lam, psi)
        return self._cache[key]

    def interval_states(self, X: np.ndarray, m: int | None = None) -> np.ndarray:
        """States (P, 2n) at all checked points, from support states X (K, 2n)."""
        last = self._cache.get("states")  # the families of one pass ask for the same X
        if last is not None and last[0] == m and same_array(last[1], X):
            return last[2]
        idx, lam, psi = self.interval_blocks(m)
        S = interpolate_points(idx, lam, psi, np.ascontiguousarray(X, float))
        S.flags.writeable = False
        self._cache["states"] = (m, X.copy(), S)
        return S
