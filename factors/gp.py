"""Constant-velocity Gaussian-process motion prior (white-noise-on-acceleration).

State per support time: x = [q; q_dot] (n joint positions in rad, n velocities in rad/s).
Qc is the power-spectral density of the acceleration noise per joint (rad^2 / s^3).
"""

from __future__ import annotations

import functools

import numba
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
    dt = np.ascontiguousarray(np.broadcast_to(np.asarray(dt, float), tau.shape))
    return _interpolation_blocks(np.ascontiguousarray(tau), dt)


@numba.njit(cache=True)
def _interpolation_blocks(tau, dt):
    """`interpolation_blocks` offset by offset (compiled: an update asks for one time's
    blocks, where numpy's per-call overhead on these few products was 40 us)."""
    lam = np.empty((len(tau), 2, 2))
    psi = np.empty((len(tau), 2, 2))
    for m in range(len(tau)):
        t, h = tau[m], dt[m]
        if t <= 0 or t >= h:  # the interval's start (x_i) or its end (x_{i+1})
            lam[m] = 0.0
            psi[m] = 0.0
            at = lam if t <= 0 else psi
            at[m, 0, 0] = at[m, 1, 1] = 1.0
            continue
        # Psi = Q(tau) Phi(s)^T Q(dt)^-1 with Q(dt)^-1 = [[12/dt^3, -6/dt^2], [-6/dt^2, 4/dt]],
        # written out element by element
        s = h - t
        a11, a12 = t * t * t / 3 + s * t * t / 2, t * t / 2
        a21, a22 = t * t / 2 + s * t, t
        i11, i12, i22 = 12 / (h * h * h), -6 / (h * h), 4 / h
        p00, p01 = a11 * i11 + a12 * i12, a11 * i12 + a12 * i22
        p10, p11 = a21 * i11 + a22 * i12, a21 * i12 + a22 * i22
        psi[m, 0, 0], psi[m, 0, 1], psi[m, 1, 0], psi[m, 1, 1] = p00, p01, p10, p11
        # Lambda = Phi(tau) - Psi Phi(dt)
        lam[m, 0, 0] = 1 - p00
        lam[m, 0, 1] = t - p00 * h - p01
        lam[m, 1, 0] = -p10
        lam[m, 1, 1] = 1 - p10 * h - p11
    return lam, psi


def per_joint(block: np.ndarray, n: int) -> np.ndarray:
    """The (2n x 2n) operator on a state [q; q_dot] of n joints that applies the 2x2 `block`
    to each joint's (q_j, q_dot_j): kron(block, I_n) (the same products, without np.kron's
    overhead on small blocks)."""
    return (block[:, None, :, None] * _eye(n)[None, :, None, :]).reshape(2 * n, 2 * n)


@functools.lru_cache(maxsize=8)
def _eye(n: int) -> np.ndarray:
    eye = np.eye(n)
    eye.flags.writeable = False
    return eye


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
    times = np.ascontiguousarray(times, float)
    t = np.ascontiguousarray(np.clip(np.atleast_1d(np.asarray(t, float)), times[0], times[-1]))
    return _interpolation_operator(times, t)


@numba.njit(cache=True)
def _interpolation_operator(times, t):
    """`interpolation_operator` in one compiled pass (an update builds the one of its t_now)."""
    K, M = len(times), len(t)
    seg = np.searchsorted(times, t, side="right") - 1
    for m in range(M):
        seg[m] = min(max(seg[m], 0), K - 2)
    lam, psi = _interpolation_blocks(t - times[seg], times[seg + 1] - times[seg])
    W = np.zeros((2 * M, 2 * K))
    for row in range(2):  # 0: positions, 1: velocities
        for m in range(M):
            r, i = row * M + m, seg[m]
            W[r, i] = lam[m, row, 0]
            W[r, K + i] = lam[m, row, 1]
            W[r, i + 1] = psi[m, row, 0]
            W[r, K + i + 1] = psi[m, row, 1]
    return W


def interpolated_parts(W: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities (M, n) each at the times of an `interpolation_operator` W
    (2M, 2K), from support states X (K, 2n)."""
    n = X.shape[1] // 2
    Y = W @ np.concatenate([X[:, :n], X[:, n:]])
    M = len(Y) // 2
    return Y[:M], Y[M:]


def apply_interpolation(W: np.ndarray, X: np.ndarray) -> np.ndarray:
    """States (M, 2n) = [q | qd] at the times of an `interpolation_operator` W (2M, 2K),
    from support states X (K, 2n)."""
    return np.concatenate(interpolated_parts(W, X), axis=1)


def interpolate(times: np.ndarray, X: np.ndarray, t: np.ndarray, qc: np.ndarray) -> np.ndarray:
    """GP posterior mean of the state at times t (M,), from support states X (K, 2n) (Qc
    cancels in the constant-velocity prior's mean: `interpolation_blocks`)."""
    return apply_interpolation(interpolation_operator(times, t), X)
