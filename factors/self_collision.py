"""Self-collision: hinge(eps + r_a + r_b - ||c_a - c_b||) for pairs of body spheres of links
that move relative to each other, at support and GP-interpolated points (root frame, m)."""

from __future__ import annotations

import numpy as np

from factors.interval import IntervalFamily
from factors.protocols import BodyPointKinematics


class SelfCollision(IntervalFamily):
    """Keeps the listed sphere pairs `epsilon` metres apart (one value or one per pair)."""

    name = "self_collision"

    def __init__(
        self,
        kinematics: BodyPointKinematics,
        sphere_joints: np.ndarray,
        sphere_centres: np.ndarray,
        sphere_radii: np.ndarray,
        pairs: np.ndarray,
        epsilon: float | np.ndarray = 0.01,
        weight: float = 1e5,
    ):
        super().__init__(weight)
        self.kin = kinematics
        self.sphere_joints = np.asarray(sphere_joints, int)
        self.sphere_centres = np.asarray(sphere_centres, float)
        self.sphere_radii = np.asarray(sphere_radii, float)
        self.pairs = np.asarray(pairs, int).reshape(-1, 2)
        self.epsilon = np.broadcast_to(np.asarray(epsilon, float), (len(self.pairs),)).copy()

    def hinge(self, S: np.ndarray, jacobian: bool):
        """h (P, pairs) and the active terms' dh/dS."""
        n = self.ctx.n_joints
        Q = S[:, :n]
        c = self.kin.point_positions(Q, self.sphere_joints, self.sphere_centres)
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        diff = c[:, a] - c[:, b]
        dist = np.linalg.norm(diff, axis=2)
        h = np.maximum(0.0, self.epsilon[None] + self.sphere_radii[a] + self.sphere_radii[b] - dist)
        if not jacobian:
            return h, None
        p_idx, k_idx = np.nonzero(h > 0)
        dh = np.zeros((len(p_idx), 2 * n))
        if len(p_idx):
            both = np.concatenate([a[k_idx], b[k_idx]])
            _, Jab = self.kin.point_jacobians(
                Q, self.sphere_joints, self.sphere_centres, (np.tile(p_idx, 2), both))
            Ja, Jb = Jab[: len(p_idx)], Jab[len(p_idx):]
            u = diff[p_idx, k_idx] / np.maximum(dist[p_idx, k_idx], 1e-12)[:, None]
            dh[:, :n] = -np.einsum("ai,aij->aj", u, Ja - Jb)
        return h, (p_idx, k_idx, dh)
