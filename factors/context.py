"""The time grid and dimensions every factor family of one trajectory problem shares."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from factors.gp import interpolation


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

    def interval_operators(self, m: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(interval index (P,), Lambda (P, 2n, 2n), Psi (P, 2n, 2n)) of all checked points,
        m per interval (default `interp_per_interval`)."""
        m = m or self.interp_per_interval
        if m not in self._cache:
            idx, lam, psi = [], [], []
            for i in range(self.n_states - 1):
                dt = self.times[i + 1] - self.times[i]
                for tau in self.interval_taus(i, m):
                    a, b = interpolation(tau, dt, self.qc)
                    idx.append(i)
                    lam.append(a)
                    psi.append(b)
            self._cache[m] = (np.array(idx), np.array(lam), np.array(psi))
        return self._cache[m]

    def interval_states(self, X: np.ndarray, m: int | None = None) -> np.ndarray:
        """States (P, 2n) at all checked points, from support states X (K, 2n)."""
        last = self._cache.get("states")  # the families of one pass ask for the same X
        if last is not None and last[0] == m and last[1].shape == X.shape and np.array_equal(last[1], X):
            return last[2]
        idx, lam, psi = self.interval_operators(m)
        S = np.einsum("pij,pj->pi", lam, X[idx]) + np.einsum("pij,pj->pi", psi, X[idx + 1])
        S.flags.writeable = False
        self._cache["states"] = (m, X.copy(), S)
        return S
