"""Self-collision: hinge(eps + r_a + r_b - ||c_a - c_b||) for pairs of body spheres of links
that move relative to each other, at support and GP-interpolated points (root frame, m)."""

from __future__ import annotations

import numpy as np

from factors.interval import IntervalFamily
from factors.obstacle import bounding_groups
from factors.protocols import BodyPointKinematics
from factors.sphere_pairs import PairRuns, PlacedSpheres, penetrating_pairs
from factors.weights import DEFAULT_WEIGHTS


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
        weight: float = DEFAULT_WEIGHTS["self_collision"],
        sphere_groups: np.ndarray | None = None,
        fixed: np.ndarray | None = None,
    ):
        """`sphere_groups` (S,) labels the spheres of one link (default: one per joint); the
        groups' bounding spheres are tested first, then each sphere against the other
        group's bounding sphere, and only then the sphere pairs (`sphere_pairs.PairRuns`).
        `fixed` (S,) marks spheres that no planned joint moves (on links rigidly attached to
        the root): their centres are placed once, not at every pass (the others are placed
        from the joint frames inside the sweep, `sphere_pairs.penetrating_pairs`). The
        family keeps the spheres of at least one pair only, those that move first
        (`sphere_*` and `pairs` are in that order)."""
        super().__init__(weight)
        self.kin = kinematics
        pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
        fixed = np.zeros(len(sphere_radii), bool) if fixed is None else np.asarray(fixed, bool)
        used = np.unique(pairs)
        keep = used[np.argsort(fixed[used], kind="stable")]  # moving, then fixed
        new_index = np.full(len(sphere_radii), -1, np.int64)
        new_index[keep] = np.arange(len(keep))
        self.sphere_joints = np.asarray(sphere_joints, int)[keep]
        self.sphere_centres = np.asarray(sphere_centres, float)[keep]
        self.sphere_radii = np.asarray(sphere_radii, float)[keep]
        self.n_moving = int((~fixed[keep]).sum())
        self.pairs = np.ascontiguousarray(new_index[pairs])
        self.epsilon = np.broadcast_to(np.asarray(epsilon, float), (len(self.pairs),)).copy()
        labels = (np.asarray(sphere_joints) if sphere_groups is None else np.asarray(sphere_groups))[keep]
        _, group_of = np.unique(labels, return_inverse=True)
        self.group_joint, self.group_centre, self.group_radius = bounding_groups(
            self.sphere_joints, self.sphere_centres, self.sphere_radii, group_of
        )
        self.runs = PairRuns.build(self.pairs, group_of, self.epsilon, self.sphere_radii, self.group_radius)
        m = self.n_moving  # the fixed spheres' root-frame centres, the same at any configuration
        fixed_centres = kinematics.point_positions(
            np.zeros((1, kinematics.n_joints)), self.sphere_joints[m:], self.sphere_centres[m:])[0]
        self.placed = PlacedSpheres(np.ascontiguousarray(self.sphere_joints, np.int64),
                                    np.ascontiguousarray(self.sphere_centres, float), m,
                                    np.ascontiguousarray(fixed_centres, float))
        self.placed_groups = PlacedSpheres.moving(self.group_joint, self.group_centre)

    def hinge_terms(self, S: np.ndarray, jacobian: bool):
        """The penetrating sphere pairs at states S (P, d): (p_idx, pair_idx, h, dh/dS, pairs)."""
        n = self.ctx.n_joints
        Q = S[:, :n]
        E = len(self.pairs)
        if not E:
            return np.zeros(0, int), np.zeros(0, int), np.zeros(0), np.zeros((0, self.ctx.state_dim)), 0
        p_idx, k_idx, hv, u = penetrating_pairs(self.kin.joint_frames(Q), self.placed, self.placed_groups,
                                                self.runs)
        if not jacobian:
            return p_idx, k_idx, hv, None, E
        # dh/dq = -u^T d(c_a - c_b)/dq, u the unit vector from c_b to c_a (0 on the velocities)
        dh = self.kin.directional_jacobians(Q, self.sphere_joints, self.sphere_centres,
                                            (p_idx, self.pairs[k_idx, 0]), u, minus=self.pairs[k_idx, 1],
                                            width=self.ctx.state_dim, scale=-1.0)
        return p_idx, k_idx, hv, dh, E
