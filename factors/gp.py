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


def interpolation(tau: float, dt: float, qc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lambda, Psi (2n x 2n) with x(t_i + tau) = Lambda x_i + Psi x_{i+1} (GP posterior mean)."""
    lam, psi = interpolation_blocks(np.array([tau]), np.array([dt]))
    eye = np.eye(len(qc))
    return np.kron(lam[0], eye), np.kron(psi[0], eye)


def prior_whitener(dt: float, qc: np.ndarray) -> np.ndarray:
    """W with W^T W = Q(dt)^-1, so ||W (Phi x_i - x_{i+1})||^2 is the prior's Mahalanobis term."""
    info = np.linalg.inv(process_covariance(dt, qc))
    return np.linalg.cholesky(info).T


def interpolate(times: np.ndarray, X: np.ndarray, t: np.ndarray, qc: np.ndarray) -> np.ndarray:
    """GP posterior mean of the state at times t (M,), from support states X (K, 2n)."""
    t = np.clip(np.asarray(t, float), times[0], times[-1])
    seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    lam, psi = interpolation_blocks(t - times[seg], times[seg + 1] - times[seg])
    n = X.shape[1] // 2
    a, b = X[seg], X[seg + 1]
    out = np.empty((len(t), 2 * n))
    for row in (0, 1):
        out[:, row * n : (row + 1) * n] = (
            lam[:, row, 0, None] * a[:, :n]
            + lam[:, row, 1, None] * a[:, n:]
            + psi[:, row, 0, None] * b[:, :n]
            + psi[:, row, 1, None] * b[:, n:]
        )
    return out
