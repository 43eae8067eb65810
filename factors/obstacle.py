"""Obstacle clearance: hinge(eps + r_s - d(c_s(q))) for every body sphere s, at the support
states and at GP-interpolated points between them (GPMP2's obstacle factor with
interpolation). d is a signed distance field (metres), c_s the sphere centre (root frame).

Distances first, Jacobians only for active hinges: spheres are grouped (one group per
link) and each group is cut into sub-groups of a few neighbouring spheres; a group's
bounding sphere is tested first, then those of its sub-groups, and only the spheres of
sub-groups that may be within epsilon of an obstacle are evaluated. A field that can search
this `SphereTree` itself in compiled code (the union of primitives) does it in one pass from
the joint frames; the level-by-level search here serves every other field.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from factors.arrays import remembered
from factors.interval import IntervalFamily
from factors.protocols import BodyPointKinematics, DistanceField
from factors.weights import DEFAULT_WEIGHTS

SUBGROUP_SIZE = 4  # spheres per sub-group (the bounding test between a link's and a sphere's)


def split_groups(centres: np.ndarray, group_of: np.ndarray, size: int = SUBGROUP_SIZE) -> np.ndarray:
    """A sub-group label per sphere: each group's spheres ordered along the principal axis of
    their centres and cut into runs of at most `size` (deterministic, labels 0..)."""
    sub_of = np.empty(len(group_of), int)
    label = 0
    for g in np.unique(group_of):
        m = np.flatnonzero(group_of == g)
        c = centres[m] - centres[m].mean(axis=0)
        axis = np.linalg.svd(c, full_matrices=False)[2][0] if len(m) > 1 else np.zeros(3)
        for run in np.array_split(m[np.argsort(c @ axis, kind="stable")], int(np.ceil(len(m) / size))):
            sub_of[run] = label
            label += 1
    return sub_of


@remembered(maxsize=16)
def bounding_groups(
    joint_ids: np.ndarray, centres: np.ndarray, radii: np.ndarray, group_of: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per group (spheres sharing a joint and a label): joint id, centre, radius covering
    all of its spheres (metres, in that joint's frame). Kept for the last few sphere sets
    (`arrays.remembered`)."""
    groups = np.unique(group_of)
    gj, gc, gr = [], [], []
    for g in groups:
        m = group_of == g
        if len(np.unique(joint_ids[m])) != 1:
            raise ValueError("spheres of one group must share a joint")
        c = centres[m].mean(axis=0)
        gj.append(joint_ids[m][0])
        gc.append(c)
        gr.append(float((np.linalg.norm(centres[m] - c, axis=1) + radii[m]).max()))
    return np.array(gj), np.array(gc), np.array(gr)


@dataclass(frozen=True)
class SphereTree:
    """The obstacle family's spheres as a three-level tree, for a field's compiled search
    (`DistanceField.tree_hinges`): groups (joint id, centre in that joint's frame, radius
    covering their spheres), their sub-groups (the same, CSR lists of each group's
    sub-groups and each sub-group's spheres) and the spheres. Metres, int64 indices."""

    group_joint: np.ndarray
    group_centre: np.ndarray
    group_radius: np.ndarray
    sub_start: np.ndarray
    sub_count: np.ndarray
    sub_flat: np.ndarray
    sub_joint: np.ndarray
    sub_centre: np.ndarray
    sub_radius: np.ndarray
    member_start: np.ndarray
    member_count: np.ndarray
    member_flat: np.ndarray
    sphere_joint: np.ndarray
    sphere_centre: np.ndarray
    sphere_radius: np.ndarray

    def __post_init__(self):
        for f in fields(self):  # contiguous, as compiled loops take them
            kind = np.int64 if f.name.endswith(("joint", "start", "count", "flat")) else float
            object.__setattr__(self, f.name, np.ascontiguousarray(getattr(self, f.name), kind))
        # the compiled search takes them at every pass: the tuple is made once
        object.__setattr__(self, "_arrays", tuple(getattr(self, f.name) for f in fields(self)))

    def arrays(self) -> tuple[np.ndarray, ...]:
        """The arrays in field order."""
        return self._arrays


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
        weight: float = DEFAULT_WEIGHTS["obstacle"],
        sphere_groups: np.ndarray | None = None,
        name: str | None = None,
    ):
        """`sphere_groups` (S,) labels spheres of one link (default: one group per joint);
        `name` lets a second instance price another margin (`preferred_clearance`)."""
        super().__init__(weight, name)
        self.kin = kinematics
        self.field = field
        self.sphere_joints = np.asarray(sphere_joints, int)
        self.sphere_centres = np.asarray(sphere_centres, float)
        self.sphere_radii = np.asarray(sphere_radii, float)
        self.epsilon = float(epsilon)
        groups = self.sphere_joints if sphere_groups is None else np.asarray(sphere_groups)
        _, self.group_of = np.unique(groups, return_inverse=True)
        self.tree = sphere_tree(self.sphere_joints, self.sphere_centres, self.sphere_radii, self.group_of)
        t = self.tree
        self.group_joint, self.group_centre, self.group_radius = t.group_joint, t.group_centre, t.group_radius
        self.sub_joint, self.sub_centre, self.sub_radius = t.sub_joint, t.sub_centre, t.sub_radius
        self.sub_flat, self.sub_start, self.sub_count = t.sub_flat, t.sub_start, t.sub_count
        self.member_flat, self.member_start, self.member_count = t.member_flat, t.member_start, t.member_count

    def _distance(self, points: np.ndarray) -> np.ndarray:
        dist = getattr(self.field, "distance", None)
        return dist(points) if dist is not None else self.field.distance_and_gradient(points)[0]

    def hinge_terms(self, S: np.ndarray, jacobian: bool):
        """The active sphere terms at states S (P, d): (p_idx, sphere_idx, h, dh/dS, spheres).
        A field with a compiled search of the sphere tree (`tree_hinges`, the union of
        primitives) finds them in one pass from the joint frames; otherwise the tree is
        tested level by level here (the same terms, in the same order)."""
        n = self.ctx.n_joints
        Q = S[:, :n]
        Sn = len(self.sphere_radii)
        search = getattr(self.field, "tree_hinges", None)
        found = None if search is None else search(*self.kin.joint_frames(Q), self.tree, self.epsilon)
        if found is None:
            p_idx, s_idx, hv, c = self._active_spheres(Q)
            grad = None
        else:
            p_idx, s_idx, hv, grad = found
        if not jacobian:
            return p_idx, s_idx, hv, None, Sn
        if grad is None:  # gradients only where the hinge is active (a grid field's cost more)
            grad = self.field.distance_and_gradient(c)[1] if len(p_idx) else np.zeros((0, 3))
        # dh/dq = -grad d^T dc/dq (0 on the velocities)
        dh = self.kin.directional_jacobians(Q, self.sphere_joints, self.sphere_centres, (p_idx, s_idx), grad,
                                            width=self.ctx.state_dim, scale=-1.0)
        return p_idx, s_idx, hv, dh, Sn

    def _active_spheres(self, Q: np.ndarray):
        """The tree tested level by level at configurations Q (P, n), for any field: the
        active terms (p_idx, sphere_idx, h) and the spheres' root-frame centres (A, 3)."""
        P = len(Q)
        gc = self.kin.point_positions(Q, self.group_joint, self.group_centre)
        gd = self._distance(gc.reshape(-1, 3))
        p_g, g_idx = np.nonzero(gd.reshape(P, -1) - self.group_radius[None] < self.epsilon)
        p_k = np.repeat(p_g, self.sub_count[g_idx])  # the sub-groups of the groups within reach
        k_idx = self.sub_flat[index_ranges(self.sub_start[g_idx], self.sub_count[g_idx])]
        kc = self.kin.point_positions_at(Q, self.sub_joint, self.sub_centre, (p_k, k_idx))
        near = self._distance(kc) - self.sub_radius[k_idx] < self.epsilon
        p_k, k_idx = p_k[near], k_idx[near]
        p_idx = np.repeat(p_k, self.member_count[k_idx])
        s_idx = self.member_flat[index_ranges(self.member_start[k_idx], self.member_count[k_idx])]
        c = self.kin.point_positions_at(Q, self.sphere_joints, self.sphere_centres, (p_idx, s_idx))
        hv = self.epsilon + self.sphere_radii[s_idx] - self._distance(c)
        act = hv > 0
        return p_idx[act], s_idx[act], hv[act], c[act]


def index_ranges(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Concatenation of arange(s, s + c) for each (s, c), without a Python loop."""
    total = int(counts.sum())
    offsets = np.repeat(starts - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    return np.arange(total) + offsets


@remembered()
def sphere_tree(sphere_joints: np.ndarray, sphere_centres: np.ndarray, sphere_radii: np.ndarray,
                group_of: np.ndarray) -> SphereTree:
    """The `SphereTree` of spheres (joint ids (S,), centres in their joints' frames (S, 3) and
    radii (S,), m) in groups `group_of` (S,): each group's bounding sphere, its sub-groups of
    `SUBGROUP_SIZE` (`split_groups`) and theirs. Kept for the last few sphere sets
    (`arrays.remembered`): every problem of one robot builds the same tree."""
    spheres = (sphere_joints, sphere_centres, sphere_radii)
    group_joint, group_centre, group_radius = bounding_groups(*spheres, group_of)
    sub_of = split_groups(sphere_centres, group_of)
    sub_joint, sub_centre, sub_radius = bounding_groups(*spheres, sub_of)
    sub_group = group_of[np.unique(sub_of, return_index=True)[1]]  # each sub-group's group
    sub_flat, sub_start, sub_count = member_index(
        [np.flatnonzero(sub_group == g) for g in range(len(group_joint))])
    member_flat, member_start, member_count = member_index(
        [np.flatnonzero(sub_of == k) for k in range(len(sub_joint))])
    return SphereTree(group_joint, group_centre, group_radius, sub_start, sub_count, sub_flat, sub_joint,
                      sub_centre, sub_radius, member_start, member_count, member_flat, sphere_joints,
                      sphere_centres, sphere_radii)


def member_index(members: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSR form (flat, start, count) of a list of index arrays."""
    count = np.array([len(m) for m in members], dtype=int)
    start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(int)
    flat = np.concatenate(members).astype(int) if members else np.zeros(0, int)
    return flat, start, count
