"""Constant-velocity Gaussian-process motion prior (white-noise-on-acceleration) in numpy.

State per support time: x = [q; q_dot] (n joint positions in rad, n velocities in rad/s).
Qc is the power-spectral density of the acceleration noise per joint (rad^2 / s^3).
"""

from __future__ import annotations

import numpy as np


def transition(tau: float, n: int) -> np.ndarray:
    """Phi(tau): x(t + tau) = Phi x(t) for the noise-free motion (2n x 2n)."""
    phi = np.eye(2 * n)
    phi[:n, n:] = tau * np.eye(n)
    return phi


def process_covariance(tau: float, qc: np.ndarray) -> np.ndarray:
    """Q(tau): covariance accumulated over tau seconds (2n x 2n), Qc per joint."""
    qc = np.diag(np.asarray(qc, float))
    return np.block([[tau**3 / 3 * qc, tau**2 / 2 * qc], [tau**2 / 2 * qc, tau * qc]])


def interpolation_blocks(tau: np.ndarray, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint 2x2 blocks (M, 2, 2) of Lambda and Psi for offsets tau (M,) in intervals dt.

    Qc cancels in Psi = Q(tau) Phi(dt - tau)^T Q(dt)^-1 (joint by joint), so the blocks
    are the same for every joint and every Qc.
    """
    tau = np.atleast_1d(np.asarray(tau, float))
    dt = np.broadcast_to(np.asarray(dt, float), tau.shape)
    s = dt - tau
    # Psi = Q(tau) Phi(s)^T Q(dt)^-1 with Q(dt)^-1 = [[12/dt^3, -6/dt^2], [-6/dt^2, 4/dt]],
    # written out element by element (the same for every joint)
    a11, a12 = tau**3 / 3 + s * tau**2 / 2, tau**2 / 2
    a21, a22 = tau**2 / 2 + s * tau, tau
    i11, i12, i22 = 12 / dt**3, -6 / dt**2, 4 / dt
    psi = np.empty(tau.shape + (2, 2))
    psi[..., 0, 0] = a11 * i11 + a12 * i12
    psi[..., 0, 1] = a11 * i12 + a12 * i22
    psi[..., 1, 0] = a21 * i11 + a22 * i12
    psi[..., 1, 1] = a21 * i12 + a22 * i22
    # Lambda = Phi(tau) - Psi Phi(dt)
    lam = np.empty_like(psi)
    lam[..., 0, 0] = 1 - psi[..., 0, 0]
    lam[..., 0, 1] = tau - psi[..., 0, 0] * dt - psi[..., 0, 1]
    lam[..., 1, 0] = -psi[..., 1, 0]
    lam[..., 1, 1] = 1 - psi[..., 1, 0] * dt - psi[..., 1, 1]
    end = tau >= dt
    lam[end], psi[end] = 0.0, np.eye(2)
    start = tau <= 0
    lam[start], psi[start] = np.eye(2), 0.0
    return lam, psi


def per_joint(block: np.ndarray, n: int) -> np.ndarray:
    """The (2n x 2n) operator on a state [q; q_dot] of n joints that applies the 2x2 `block`
    to each joint's (q_j, q_dot_j): kron(block, I_n) (the same products, without np.kron's
    overhead on small blocks)."""
    return (block[:, None, :, None] * np.eye(n)[None, :, None, :]).reshape(2 * n, 2 * n)


def interpolation(tau: float, dt: float, qc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lambda, Psi (2n x 2n) with x(t_i + tau) = Lambda x_i + Psi x_{i+1} (GP posterior mean)."""
    lam, psi = interpolation_blocks(np.array([tau]), np.array([dt]))
    return per_joint(lam[0], len(qc)), per_joint(psi[0], len(qc))


def prior_whitener(dt: float, qc: np.ndarray) -> np.ndarray:
    """W with W^T W = Q(dt)^-1, so ||W (Phi x_i - x_{i+1})||^2 is the prior's Mahalanobis term."""
    info = np.linalg.inv(process_covariance(dt, qc))
    return np.linalg.cholesky(info).T


def interpolation_operator(times: np.ndarray, t: np.ndarray) -> np.ndarray:
    """W (2M, 2K) of the GP posterior mean at times t (M,) (s, clipped to the support
    times (K,)): [q(t); qd(t)] (2M, n) = W [q_1..q_K; qd_1..qd_K] (2K, n), the support
    positions stacked over their velocities. Linear in the states, so a fixed time grid's W
    is computed once and every trajectory on it is one matrix product (`interpolate`)."""
    times = np.asarray(times, float)
    t = np.clip(np.atleast_1d(np.asarray(t, float)), times[0], times[-1])
    K, M = len(times), len(t)
    seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, K - 2)
    lam, psi = interpolation_blocks(t - times[seg], times[seg + 1] - times[seg])
    W = np.zeros((2 * M, 2 * K))
    m = np.arange(M)
    for row in (0, 1):  # 0: positions, 1: velocities
        r = row * M + m
        W[r, seg] = lam[:, row, 0]
        W[r, K + seg] = lam[:, row, 1]
        W[r, seg + 1] = psi[:, row, 0]
        W[r, K + seg + 1] = psi[:, row, 1]
    return W


def apply_interpolation(W: np.ndarray, X: np.ndarray) -> np.ndarray:
    """States (M, 2n) = [q | qd] at the times of an `interpolation_operator` W (2M, 2K),
    from support states X (K, 2n)."""
    n = X.shape[1] // 2
    Y = W @ np.concatenate([X[:, :n], X[:, n:]])
    M = len(Y) // 2
    return np.concatenate([Y[:M], Y[M:]], axis=1)


def interpolate(times: np.ndarray, X: np.ndarray, t: np.ndarray, qc: np.ndarray) -> np.ndarray:
    """GP posterior mean of the state at times t (M,), from support states X (K, 2n) (Qc
    cancels in the constant-velocity prior's mean: `interpolation_blocks`)."""
    return apply_interpolation(interpolation_operator(times, t), X)
