"""Self-collision: hinge(eps + r_a + r_b - ||c_a - c_b||) for pairs of body spheres of links
that move relative to each other, at support and GP-interpolated points (root frame, m)."""

from __future__ import annotations

import numpy as np

from factors.interval import IntervalFamily
from factors.obstacle import bounding_groups, index_ranges, member_index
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
        sphere_groups: np.ndarray | None = None,
    ):
        """`sphere_groups` (S,) labels the spheres of one link (default: one per joint); the
        groups' bounding spheres are tested first, and only pairs of groups that may be
        within epsilon have their sphere pairs evaluated."""
        super().__init__(weight)
        self.kin = kinematics
        self.sphere_joints = np.asarray(sphere_joints, int)
        self.sphere_centres = np.asarray(sphere_centres, float)
        self.sphere_radii = np.asarray(sphere_radii, float)
        self.pairs = np.asarray(pairs, int).reshape(-1, 2)
        self.epsilon = np.broadcast_to(np.asarray(epsilon, float), (len(self.pairs),)).copy()
        labels = self.sphere_joints if sphere_groups is None else np.asarray(sphere_groups)
        _, group_of = np.unique(labels, return_inverse=True)
        self.group_joint, self.group_centre, self.group_radius = bounding_groups(
            self.sphere_joints, self.sphere_centres, self.sphere_radii, group_of
        )
        gp = np.sort(group_of[self.pairs], axis=1)
        self.group_pairs, pair_group = np.unique(gp, axis=0, return_inverse=True)
        pair_group = pair_group.ravel()
        members = [np.where(pair_group == k)[0] for k in range(len(self.group_pairs))]
        self.member_flat, self.member_start, self.member_count = member_index(members)
        self.group_eps = np.array([self.epsilon[m].max() for m in members]) if members else np.zeros(0)

    def hinge(self, S: np.ndarray, jacobian: bool):
        """h (P, pairs) and the active terms' dh/dS."""
        n = self.ctx.n_joints
        Q = S[:, :n]
        P = len(Q)
        h = np.zeros((P, len(self.pairs)))
        empty = (np.zeros(0, int), np.zeros(0, int), np.zeros((0, 2 * n)))
        if not len(self.pairs):
            return h, (None if not jacobian else empty)
        gc = self.kin.point_positions(Q, self.group_joint, self.group_centre)
        ga, gb = self.group_pairs[:, 0], self.group_pairs[:, 1]
        ggap = (
            np.sqrt(((gc[:, ga] - gc[:, gb]) ** 2).sum(axis=2))
            - self.group_radius[ga]
            - self.group_radius[gb]
        )
        p_g, k_g = np.nonzero(ggap < self.group_eps[None])
        if not len(p_g):
            return h, (None if not jacobian else empty)
        p_idx = np.repeat(p_g, self.member_count[k_g])
        k_idx = self.member_flat[index_ranges(self.member_start[k_g], self.member_count[k_g])]
        a, b = self.pairs[k_idx, 0], self.pairs[k_idx, 1]
        c = self.kin.point_positions(Q, self.sphere_joints, self.sphere_centres)
        Sn = c.shape[1]
        c_flat = c.reshape(-1, 3)
        row = p_idx * Sn  # gathering rows of the flat array is faster than 2-D fancy indexing
        diff = np.take(c_flat, row + a, axis=0) - np.take(c_flat, row + b, axis=0)
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        hv = np.maximum(0.0, self.epsilon[k_idx] + self.sphere_radii[a] + self.sphere_radii[b] - dist)
        h[p_idx, k_idx] = hv
        if not jacobian:
            return h, None
        act = hv > 0
        p_idx, k_idx, a, b, diff, dist = p_idx[act], k_idx[act], a[act], b[act], diff[act], dist[act]
        dh = np.zeros((len(p_idx), 2 * n))
        if len(p_idx):
            _, Jab = self.kin.point_jacobians(
                Q, self.sphere_joints, self.sphere_centres, (np.tile(p_idx, 2), np.concatenate([a, b]))
            )
            Ja, Jb = Jab[: len(p_idx)], Jab[len(p_idx) :]
            u = diff / np.maximum(dist, 1e-12)[:, None]
            dh[:, :n] = -np.einsum("ai,aij->aj", u, Ja - Jb)
        return h, (p_idx, k_idx, dh)
