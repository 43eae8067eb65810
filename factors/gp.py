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


def interpolation(tau: float, dt: float, qc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lambda, Psi with x(t_i + tau) = Lambda x_i + Psi x_{i+1} (GP posterior mean)."""
    n = len(qc)
    if tau <= 0.0:
        return np.eye(2 * n), np.zeros((2 * n, 2 * n))
    if tau >= dt:
        return np.zeros((2 * n, 2 * n)), np.eye(2 * n)
    q_tau = process_covariance(tau, qc)
    q_dt_inv = np.linalg.inv(process_covariance(dt, qc))
    psi = q_tau @ transition(dt - tau, n).T @ q_dt_inv
    lam = transition(tau, n) - psi @ transition(dt, n)
    return lam, psi


def prior_whitener(dt: float, qc: np.ndarray) -> np.ndarray:
    """W with W^T W = Q(dt)^-1, so ||W (Phi x_i - x_{i+1})||^2 is the prior's Mahalanobis term."""
    info = np.linalg.inv(process_covariance(dt, qc))
    return np.linalg.cholesky(info).T


def interpolate(times: np.ndarray, X: np.ndarray, t: np.ndarray, qc: np.ndarray) -> np.ndarray:
    """GP posterior mean of the state at times t (M,), from support states X (K, 2n)."""
    t = np.clip(np.asarray(t, float), times[0], times[-1])
    seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    out = np.empty((len(t), X.shape[1]))
    for i in np.unique(seg):
        dt = times[i + 1] - times[i]
        for m in np.where(seg == i)[0]:
            lam, psi = interpolation(t[m] - times[i], dt, qc)
            out[m] = lam @ X[i] + psi @ X[i + 1]
    return out
