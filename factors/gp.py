"""Gaussian-process motion priors on joint space: white noise on acceleration or on jerk.

The prior's `order` o is the number of derivatives in a support state:
- o = 2, constant velocity (white noise on acceleration, GPMP2's prior): x = [q; qd];
  its mean between support states is a cubic, C1 (the acceleration jumps at every state);
- o = 3, constant acceleration (white noise on jerk; Tang, Yoon and Barfoot 2019):
  x = [q; qd; qdd]; its mean is a quintic, C2 (the jerk is bounded).

A state of n joints is the o blocks of n stacked: [q (rad); qd (rad/s); qdd (rad/s^2)].
Qc is the power-spectral density of the white noise per joint (rad^2 / s^3 for o = 2,
rad^2 / s^5 for o = 3). Each joint's motion is independent, so every operator is a small
o x o block per joint (`per_joint` spreads it over the n joints), and Qc cancels in the
interpolation (the GP's posterior mean between two states).
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np

PRIORS = {"constant_velocity": 2, "constant_acceleration": 3}
"""The selectable priors (the scene's `planning.prior`) and their state orders."""


def prior_order(prior: str) -> int:
    """The state order o of a prior named in `PRIORS`."""
    if prior not in PRIORS:
        raise ValueError(f"unknown GP prior {prior!r}; one of {sorted(PRIORS)}")
    return PRIORS[prior]


def transition_block(tau: float, order: int = 2) -> np.ndarray:
    """One joint's Phi(tau) (o x o): the noise-free motion over tau seconds,
    Phi[r, c] = tau^(c - r) / (c - r)! for c >= r."""
    phi = np.zeros((order, order))
    for r in range(order):
        for c in range(r, order):
            phi[r, c] = tau ** (c - r) / math.factorial(c - r)
    return phi


def covariance_block(tau: float, order: int = 2) -> np.ndarray:
    """One joint's Q(tau) / Qc (o x o): the covariance the white noise on the o-th derivative
    accumulates over tau seconds, Q[r, c] = tau^(2o - 1 - r - c) / ((2o - 1 - r - c) (o-1-r)! (o-1-c)!)."""
    Q = np.zeros((order, order))
    for r in range(order):
        for c in range(order):
            p = 2 * order - 1 - r - c
            Q[r, c] = tau**p / (p * math.factorial(order - 1 - r) * math.factorial(order - 1 - c))
    return Q


def transition(tau: float, n: int, order: int = 2) -> np.ndarray:
    """Phi(tau) (o n x o n): x(t + tau) = Phi x(t) for the noise-free motion of n joints."""
    return per_joint(transition_block(tau, order), n)


def process_covariance(tau: float, qc: np.ndarray, order: int = 2) -> np.ndarray:
    """Q(tau) (o n x o n): the covariance accumulated over tau seconds, Qc (n,) per joint."""
    qc = np.asarray(qc, float)
    return per_joint(covariance_block(tau, order), len(qc)) * np.tile(qc, order)[:, None]


def interpolation_blocks(tau: np.ndarray, dt: np.ndarray, order: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint o x o blocks (M, o, o) of Lambda and Psi for offsets tau (M,) in intervals dt.

    Qc cancels in Psi = Q(tau) Phi(dt - tau)^T Q(dt)^-1 (joint by joint), so the blocks
    are the same for every joint and every Qc.
    """
    tau = np.atleast_1d(np.asarray(tau, float))
    dt = np.ascontiguousarray(np.broadcast_to(np.asarray(dt, float), tau.shape))
    if order == 2:
        return _interpolation_blocks(np.ascontiguousarray(tau), dt)
    if order == 3:
        return _interpolation_blocks_ca(np.ascontiguousarray(tau), dt)
    raise ValueError(f"GP prior order must be 2 or 3, got {order}")


@numba.njit(cache=True)
def _interpolation_blocks(tau, dt):
    """`interpolation_blocks` of the constant-velocity prior, offset by offset (compiled: an
    update asks for one time's blocks, where numpy's per-call overhead on these few
    products was 40 us)."""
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


@numba.njit(cache=True)
def _ca_phi(t):
    """One joint's constant-acceleration Phi(t) (3 x 3)."""
    phi = np.eye(3)
    phi[0, 1] = phi[1, 2] = t
    phi[0, 2] = 0.5 * t * t
    return phi


@numba.njit(cache=True)
def _interpolation_blocks_ca(tau, dt):
    """`interpolation_blocks` of the constant-acceleration prior (3 x 3 blocks), with
    Q(dt)^-1 in closed form: [[720/h^5, -360/h^4, 60/h^3], [-360/h^4, 192/h^3, -36/h^2],
    [60/h^3, -36/h^2, 9/h]] (Qc = 1)."""
    lam = np.zeros((len(tau), 3, 3))
    psi = np.zeros((len(tau), 3, 3))
    Qt = np.empty((3, 3))
    Qi = np.empty((3, 3))
    for m in range(len(tau)):
        t, h = tau[m], dt[m]
        if t <= 0 or t >= h:
            at = lam if t <= 0 else psi
            for r in range(3):
                at[m, r, r] = 1.0
            continue
        t2, t3 = t * t, t * t * t
        Qt[0, 0], Qt[0, 1], Qt[0, 2] = t3 * t2 / 20, t2 * t2 / 8, t3 / 6
        Qt[1, 1], Qt[1, 2], Qt[2, 2] = t3 / 3, t2 / 2, t
        Qt[1, 0], Qt[2, 0], Qt[2, 1] = Qt[0, 1], Qt[0, 2], Qt[1, 2]
        h2, h3 = h * h, h * h * h
        Qi[0, 0], Qi[0, 1], Qi[0, 2] = 720 / (h3 * h2), -360 / (h2 * h2), 60 / h3
        Qi[1, 1], Qi[1, 2], Qi[2, 2] = 192 / h3, -36 / h2, 9 / h
        Qi[1, 0], Qi[2, 0], Qi[2, 1] = Qi[0, 1], Qi[0, 2], Qi[1, 2]
        P = Qt @ _ca_phi(h - t).T @ Qi
        psi[m] = P
        lam[m] = _ca_phi(t) - P @ _ca_phi(h)
    return lam, psi


def per_joint(block: np.ndarray, n: int) -> np.ndarray:
    """The (o n x o n) operator on a state [q; qd; ...] of n joints that applies the o x o
    `block` to each joint's (q_j, qd_j, ...): kron(block, I_n) (the same products, without
    np.kron's overhead on small blocks). A block of o x 2o (an interval's [Lambda, Psi]
    rows) gives o n x 2 o n the same way."""
    r, c = block.shape
    return (block[:, None, :, None] * _eye(n)[None, :, None, :]).reshape(r * n, c * n)


@functools.lru_cache(maxsize=8)
def _eye(n: int) -> np.ndarray:
    eye = np.eye(n)
    eye.flags.writeable = False
    return eye


def interpolation(tau: float, dt: float, qc: np.ndarray, order: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Lambda, Psi (o n x o n) with x(t_i + tau) = Lambda x_i + Psi x_{i+1} (GP posterior mean)."""
    lam, psi = interpolation_blocks(np.array([tau]), np.array([dt]), order)
    return per_joint(lam[0], len(qc)), per_joint(psi[0], len(qc))


def prior_whitener(dt: float, qc: np.ndarray, order: int = 2) -> np.ndarray:
    """W with W^T W = Q(dt)^-1, so ||W (Phi x_i - x_{i+1})||^2 is the prior's Mahalanobis term."""
    info = np.linalg.inv(process_covariance(dt, qc, order))
    info = 0.5 * (info + info.T)
    return np.linalg.cholesky(info).T


def interpolation_operator(times: np.ndarray, t: np.ndarray, order: int = 2) -> np.ndarray:
    """W (o M, o K) of the GP posterior mean at times t (M,) (s, clipped to the support
    times (K,)): [q(t); qd(t); ...] (o M, n) = W [q_1..q_K; qd_1..qd_K; ...] (o K, n), the
    support positions stacked over their velocities (and accelerations). Linear in the
    states, so a fixed time grid's W is computed once and every trajectory on it is one
    matrix product (`interpolate`)."""
    times = np.ascontiguousarray(times, float)
    t = np.ascontiguousarray(np.clip(np.atleast_1d(np.asarray(t, float)), times[0], times[-1]))
    K = len(times)
    seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, K - 2)
    lam, psi = interpolation_blocks(t - times[seg], times[seg + 1] - times[seg], order)
    return _interpolation_operator(seg, lam, psi, K)


@numba.njit(cache=True)
def _interpolation_operator(seg, lam, psi, K):
    """`interpolation_operator` from each time's interval and blocks, in one compiled pass
    (an update builds the one of its t_now)."""
    M, o = len(seg), lam.shape[1]
    W = np.zeros((o * M, o * K))
    for row in range(o):  # 0: positions, 1: velocities, 2: accelerations
        for m in range(M):
            r, i = row * M + m, seg[m]
            for c in range(o):
                W[r, c * K + i] = lam[m, row, c]
                W[r, c * K + i + 1] = psi[m, row, c]
    return W


def interpolated_parts(W: np.ndarray, X: np.ndarray) -> list[np.ndarray]:
    """The o parts (M, n) each, positions, velocities (and accelerations), at the times of an
    `interpolation_operator` W (o M, o K), from support states X (K, o n)."""
    K = len(X)
    o = W.shape[1] // K
    n = X.shape[1] // o
    Y = W @ np.concatenate([X[:, c * n : (c + 1) * n] for c in range(o)])
    M = len(Y) // o
    return [Y[c * M : (c + 1) * M] for c in range(o)]


def apply_interpolation(W: np.ndarray, X: np.ndarray) -> np.ndarray:
    """States (M, o n) = [q | qd | ...] at the times of an `interpolation_operator` W
    (o M, o K), from support states X (K, o n)."""
    return np.concatenate(interpolated_parts(W, X), axis=1)


def interpolate(times: np.ndarray, X: np.ndarray, t: np.ndarray, qc: np.ndarray) -> np.ndarray:
    """GP posterior mean of the state at times t (M,), from support states X (K, o n); the
    order o is that of X (X.shape[1] / len(qc)); Qc cancels in the mean
    (`interpolation_blocks`)."""
    order = X.shape[1] // len(qc)
    return apply_interpolation(interpolation_operator(times, t, order), X)


def prior_mean_through(times: np.ndarray, t_way: np.ndarray, q_way: np.ndarray, order: int = 2,
                       start_derivatives: np.ndarray | None = None) -> np.ndarray:
    """Support states (K, o n) at `times` of the GP prior's mean through the positions q_way
    (W, n) at times t_way (W,), at rest (every derivative zero) at the first and the last
    (which must be times[0] and times[-1]; `start_derivatives` (o - 1, n): the first's
    velocity (and acceleration) instead, for a start in motion): the support states
    minimizing the prior's cost
    sum_i ||Phi(dt) x_i - x_{i+1}||^2 over Q(dt) subject to those positions, the positions
    between support states read through the GP interpolation. For order 3 it is the
    minimum-jerk motion through the waypoints (quintic pieces), for order 2 the
    minimum-acceleration one (cubic pieces). Joints are independent and share the blocks:
    one KKT solve with n right-hand sides."""
    times = np.asarray(times, float)
    t_way, q_way = np.asarray(t_way, float), np.atleast_2d(np.asarray(q_way, float))
    if not (np.isclose(t_way[0], times[0]) and np.isclose(t_way[-1], times[-1])):
        raise ValueError("the first and last waypoints must be at the first and last support times")
    K, o, n = len(times), order, q_way.shape[1]
    gain = _mean_through_gain(tuple(times.tolist()), tuple(t_way[1:-1].tolist()), o)
    c = np.zeros((2 * o + len(t_way) - 2, n))
    c[0], c[o] = q_way[0], q_way[-1]  # the end positions (their derivatives 0)
    if start_derivatives is not None:
        c[1:o] = np.asarray(start_derivatives, float).reshape(o - 1, n)
    c[2 * o:] = q_way[1:-1]
    x = gain @ c
    return x.reshape(K, o, n).reshape(K, o * n)  # state k's part r at row k o + r


@functools.lru_cache(maxsize=32)
def _mean_through_gain(times: tuple[float, ...], inner: tuple[float, ...], o: int) -> np.ndarray:
    """The map from `prior_mean_through`'s constraint values c (the ends' states, the inner
    waypoints) to its states, (K o, 2 o + len(inner)), for support times `times`, the inner
    waypoint times `inner` and order o: the states' block of the inverse of its KKT matrix
    [[G^T G, C^T], [C, 0]], whose right-hand side is (0, c). The same for every waypoint set on
    those times (the initializations ask for it once per candidate): solved once."""
    times_a, inner_a = np.array(times), np.array(inner)
    K = len(times)
    N = K * o
    G = np.zeros(((K - 1) * o, N))  # the prior's whitened rows, one joint's
    for i in range(K - 1):
        dt = times_a[i + 1] - times_a[i]
        W = prior_whitener(dt, np.ones(1), o)  # one joint, unit Qc (the mean does not depend on Qc)
        G[i * o:(i + 1) * o, i * o:(i + 1) * o] = W @ transition(dt, 1, o)
        G[i * o:(i + 1) * o, (i + 1) * o:(i + 2) * o] = -W
    C = np.zeros((2 * o + len(inner), N))
    C[:o, :o] = np.eye(o)  # the first state: position, then derivatives 0
    C[o:2 * o, (K - 1) * o:] = np.eye(o)  # the last
    if len(inner):
        seg = np.clip(np.searchsorted(times_a, inner_a, side="right") - 1, 0, K - 2)
        lam, psi = interpolation_blocks(inner_a - times_a[seg], times_a[seg + 1] - times_a[seg], o)
        for m, s in enumerate(seg):
            C[2 * o + m, s * o:(s + 1) * o] = lam[m, 0]
            C[2 * o + m, (s + 1) * o:(s + 2) * o] = psi[m, 0]
    kkt = np.block([[G.T @ G, C.T], [C, np.zeros((len(C), len(C)))]])
    rhs = np.vstack([np.zeros((N, len(C))), np.eye(len(C))])
    return np.linalg.solve(kkt, rhs)[:N]
