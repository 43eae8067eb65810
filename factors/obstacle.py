"""Obstacle clearance: hinge(eps + r_s - d(c_s(q))) for every body sphere s, at the support
states and at GP-interpolated points between them (GPMP2's obstacle factor with
interpolation). d is a signed distance field (metres), c_s the sphere centre (root frame).
"""

from __future__ import annotations

import numpy as np

from factors.interval import IntervalFamily
from factors.protocols import BodyPointKinematics, DistanceField


class ObstacleClearance(IntervalFamily):
    """Keeps every body sphere at least `epsilon` metres from the obstacles."""

    name = "obstacle"

    def __init__(
        self,
        kinematics: BodyPointKinematics,
        field: DistanceField,
        sphere_joints: np.ndarray,
        sphere_centres: np.ndarray,
        sphere_radii: np.ndarray,
        epsilon: float = 0.03,
        weight: float = 1e4,
    ):
        super().__init__(weight)
        self.kin = kinematics
        self.field = field
        self.sphere_joints = np.asarray(sphere_joints, int)
        self.sphere_centres = np.asarray(sphere_centres, float)
        self.sphere_radii = np.asarray(sphere_radii, float)
        self.epsilon = float(epsilon)

    def hinge(self, S: np.ndarray, jacobian: bool):
        """h (P, spheres) and the active terms' dh/dS."""
        n = self.ctx.n_joints
        Q = S[:, :n]
        c = self.kin.point_positions(Q, self.sphere_joints, self.sphere_centres)
        P, Sn = c.shape[:2]
        dist, grad = self.field.distance_and_gradient(c.reshape(-1, 3))
        h = np.maximum(0.0, self.epsilon + self.sphere_radii[None] - dist.reshape(P, Sn))
        if not jacobian:
            return h, None
        p_idx, s_idx = np.nonzero(h > 0)
        if not len(p_idx):
            return h, (p_idx, s_idx, np.zeros((0, 2 * n)))
        _, Jc = self.kin.point_jacobians(Q, self.sphere_joints, self.sphere_centres, (p_idx, s_idx))
        g = grad.reshape(P, Sn, 3)[p_idx, s_idx]
        dh = np.zeros((len(p_idx), 2 * n))
        dh[:, :n] = -np.einsum("ai,aij->aj", g, Jc)
        return h, (p_idx, s_idx, dh)
