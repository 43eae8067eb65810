"""From demonstrations to a distribution over hand paths: time alignment and a ProMP.

- `resample` puts a demonstration on a phase grid z in [0, 1] (z = t / duration).
- `align` time-aligns a set of demonstrations to a reference by dynamic time warping
  (dtaidistance's multi-dimensional DTW, its C library) and resamples them to the planner's phase.
- `ProMP` (probabilistic movement primitive, Paraschos et al. 2013): each demonstrated path
  is y(z) = Psi(z) w with normalized Gaussian basis functions; the weights w of the
  demonstrations are Gaussian, N(mu_w, Sigma_w). It gives the mean and covariance of the
  hand position at any phase, and conditions on a new start or target (root frame, m).
- `ReachPrimitive`: a ProMP learned in a reach frame. Each demonstration is first brought,
  by the similarity (minimal rotation and uniform scale) that maps its start to the origin
  and its start-to-end vector onto the demonstrations' mean one, into a common frame; a new
  reach maps the primitive back by the similarity onto its own start and target. People's
  paths differ mostly by where they start and end; Gaussian conditioning of a ProMP fitted
  on absolute positions moves the path only as far as the few demonstrations' covariance
  allows, while the reach frame carries their shape to any start and target.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.extras import load
from factorgraph_planner.learning.demos import Demonstration
from factorgraph_planner.planning.problem import PlanResult
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.trajectory import Trajectory

dtw_ndim = load("imitation", "dtaidistance.dtw_ndim", "learning from demonstrations")


def resample(demo: Demonstration, m: int) -> np.ndarray:
    """Hand positions (m, 3) at m evenly spaced phases of the demonstration."""
    z = (demo.t - demo.t[0]) / max(demo.duration, 1e-12)
    grid = np.linspace(0.0, 1.0, m)
    return np.stack([np.interp(grid, z, demo.hand[:, i]) for i in range(3)], axis=1)


def hand_path(robot: Robot, plan: PlanResult | Trajectory, m: int = 100) -> np.ndarray:
    """The end-effector path (m, 3) of a plan or a trajectory on m evenly spaced phases (root
    frame, m), to compare with demonstrations aligned on the same grid."""
    traj = plan.trajectory if isinstance(plan, PlanResult) else plan
    hand = np.array([robot.frame_position(q) for q in traj.q])
    return resample(Demonstration(traj.t, hand), m)


def path_rms(a: np.ndarray, b: np.ndarray) -> float:
    """RMS Euclidean distance (m) between two paths (m, 3) on the same phase grid."""
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def align(demos: list[Demonstration], m: int = 100, reference: int | None = None) -> np.ndarray:
    """DTW-aligned hand paths (D, m, 3) on a common phase grid.

    Each demonstration (resampled to m phases) is warped onto the reference (default: the
    one of median duration); a reference phase takes the mean of the samples warped to it.
    """
    paths = [resample(d, m) for d in demos]
    if reference is None:
        reference = int(np.argsort([d.duration for d in demos])[len(demos) // 2])
    ref = paths[reference]
    out = np.empty((len(paths), m, 3))
    for k, path in enumerate(paths):
        # the C implementation: the same path as the pure-Python one, 250x faster
        warp = np.asarray(dtw_ndim.warping_path(ref, path, use_c=True))
        acc = np.zeros((m, 3))
        cnt = np.zeros(m)
        np.add.at(acc, warp[:, 0], path[warp[:, 1]])
        np.add.at(cnt, warp[:, 0], 1)
        out[k] = acc / cnt[:, None]
    return out


def rbf_basis(z: np.ndarray, n_basis: int, width: float | None = None) -> np.ndarray:
    """Normalized Gaussian basis (len(z), n_basis) over the phase interval [0, 1]."""
    z = np.atleast_1d(np.asarray(z, float))
    centres = np.linspace(0.0, 1.0, n_basis)
    h = width if width is not None else (1.0 / (n_basis - 1)) ** 2 / 2
    phi = np.exp(-((z[:, None] - centres[None]) ** 2) / (2 * h))
    return phi / phi.sum(axis=1, keepdims=True)


@dataclass
class ProMP:
    """A Gaussian over basis weights of 3-D hand paths (root frame, metres)."""

    mean_w: np.ndarray  # (3 B,)  [x weights, y weights, z weights]
    cov_w: np.ndarray  # (3 B, 3 B)
    n_basis: int
    noise: float = 1e-3  # m, observation noise of a path sample

    @classmethod
    def fit(cls, paths: np.ndarray, n_basis: int = 12, ridge: float = 1e-8, prior_var: float = 1e-6) -> ProMP:
        """Fit to aligned paths (D, m, 3): ridge-regressed weights per demonstration, then
        their mean and covariance (plus `prior_var` on the diagonal, so one demonstration
        still gives a proper Gaussian)."""
        paths = np.asarray(paths, float)
        D, m, _ = paths.shape
        phi = rbf_basis(np.linspace(0, 1, m), n_basis)
        A = phi.T @ phi + ridge * np.eye(n_basis)
        W = np.stack([np.linalg.solve(A, phi.T @ p).T.ravel() for p in paths])  # (D, 3B)
        mean = W.mean(axis=0)
        cov = np.cov(W.T) if D > 1 else np.zeros((3 * n_basis, 3 * n_basis))
        cov = cov + prior_var * np.eye(3 * n_basis)
        residual = np.sqrt(np.mean([(paths[d] - phi @ W[d].reshape(3, n_basis).T) ** 2 for d in range(D)]))
        return cls(mean, cov, n_basis, noise=max(float(residual), 1e-4))

    def _psi(self, z: np.ndarray) -> np.ndarray:
        """(len(z), 3, 3 B) block rows mapping weights to positions."""
        phi = rbf_basis(z, self.n_basis)
        B = self.n_basis
        psi = np.zeros((len(phi), 3, 3 * B))
        for i in range(3):
            psi[:, i, i * B:(i + 1) * B] = phi
        return psi

    def distribution(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean (M, 3) and covariance (M, 3, 3) of the hand position at phases z (M,)."""
        psi = self._psi(np.atleast_1d(z))
        mean = psi @ self.mean_w
        cov = psi @ self.cov_w @ np.swapaxes(psi, 1, 2) + self.noise**2 * np.eye(3)
        return mean, cov

    def condition(self, z: float, position: np.ndarray, std: float = 1e-3) -> ProMP:
        """The ProMP given that the hand is at `position` (m) at phase z, within `std` m."""
        psi = self._psi(np.array([z]))[0]  # (3, 3B)
        S = psi @ self.cov_w @ psi.T + std**2 * np.eye(3)
        K = self.cov_w @ psi.T @ np.linalg.inv(S)
        mean = self.mean_w + K @ (np.asarray(position, float) - psi @ self.mean_w)
        cov = self.cov_w - K @ psi @ self.cov_w
        return ProMP(mean, 0.5 * (cov + cov.T), self.n_basis, self.noise)

    def for_reach(self, start: np.ndarray, target: np.ndarray, std: float = 1e-3) -> ProMP:
        """Conditioned on a new start (phase 0) and target (phase 1)."""
        return self.condition(0.0, start, std).condition(1.0, target, std)

    def transformed(self, M: np.ndarray, t: np.ndarray) -> ProMP:
        """The ProMP of the paths y' = M y + t (M 3x3 a similarity, t in m). The basis is a
        partition of unity, so the offset is exact: it is added to every weight of its axis."""
        B = self.n_basis
        K = np.kron(np.asarray(M, float), np.eye(B))
        mean = K @ self.mean_w + np.kron(np.asarray(t, float), np.ones(B))
        scale = float(np.cbrt(abs(np.linalg.det(M))))
        return ProMP(mean, K @ self.cov_w @ K.T, B, self.noise * scale)


def reach_similarity(
    a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(M, t) with x -> M x + t mapping a0 to b0 and a1 to b1: the minimal rotation of the
    vector a1 - a0 onto b1 - b0 times the ratio of their lengths (any frame, m)."""
    a = np.asarray(a1, float) - np.asarray(a0, float)
    b = np.asarray(b1, float) - np.asarray(b0, float)
    la, lb = np.linalg.norm(a), np.linalg.norm(b)
    if la < 1e-6 or lb < 1e-6:
        raise ValueError(f"a reach of length {min(la, lb) * 100:.2g} cm has no direction to map a path onto")
    rot = Rotation.align_vectors(b[None] / lb, a[None] / la)[0].as_matrix()
    M = (lb / la) * rot
    return M, np.asarray(b0, float) - M @ np.asarray(a0, float)


@dataclass
class ReachPrimitive:
    """A ProMP over hand paths expressed in a common reach frame: each path starts at the
    origin and ends at `reach` (m; the demonstrations' mean start-to-end vector, so the
    frame keeps the root frame's orientation up to a small rotation)."""

    promp: ProMP
    reach: np.ndarray  # (3,) m

    @classmethod
    def fit(cls, paths: np.ndarray, n_basis: int = 12, **fit_args) -> ReachPrimitive:
        """Fit to aligned paths (D, m, 3) in the root frame (m)."""
        paths = np.asarray(paths, float)
        reach = (paths[:, -1] - paths[:, 0]).mean(axis=0)
        canonical = []
        for p in paths:
            M, t = reach_similarity(p[0], p[-1], np.zeros(3), reach)
            canonical.append(p @ M.T + t)
        return cls(ProMP.fit(np.array(canonical), n_basis=n_basis, **fit_args), reach)

    def for_reach(self, start: np.ndarray, target: np.ndarray, std: float = 1e-3) -> ProMP:
        """The ProMP (root frame) for a reach from `start` to `target` (m): the primitive
        mapped onto them, then conditioned on both (within `std` m)."""
        M, t = reach_similarity(np.zeros(3), self.reach, start, target)
        return self.promp.transformed(M, t).for_reach(start, target, std)


def learn_reach_primitive(demos, n_basis: int = 12, phases: int = 100) -> ReachPrimitive:
    """The reach primitive of a set of demonstrations (hand paths in the root frame, metres):
    aligned by DTW on `phases` phases, a ProMP of `n_basis` radial basis functions fitted in
    the reach frame. `TrajectoryProblem.add_demo_prior` maps it onto a problem's reach."""
    if not demos:
        raise PlannerInputError("no demonstrations given for the demo prior", field="demos")
    return ReachPrimitive.fit(align(list(demos), phases), n_basis=n_basis)
