"""Analytic signed distance fields of primitive obstacles, for the obstacle factor.

Distances in metres (negative inside), gradients unit vectors in the root frame. Boxes,
spheres and cylinders are exact; a mesh obstacle is represented by its oriented bounding
box (conservative). Implements `factors.protocols.DistanceField`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin

from factorgraph_planner.geometry.sdf_kernels import KIND_CODES, tree_hinges, union_sdf
from factors.obstacle import SphereTree

Hinges = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # (b, s, h, gradient) of `tree_hinges`


def rpy_matrix(rpy: Sequence[float] | np.ndarray) -> np.ndarray:
    """The rotation (3, 3) of roll, pitch, yaw (rad, extrinsic x-y-z: Rz(yaw) Ry(pitch)
    Rx(roll)), by pinocchio (scipy's `from_euler` gives the same to 1e-15 but costs 20-40 us
    per call, which an update adding an obstacle pays)."""
    r, p, y = (float(v) for v in rpy)
    return pin.rpy.rpyToMatrix(r, p, y)


@dataclass(frozen=True)
class Primitive:
    """A primitive in the root frame: root_R_obj, root_p_obj and its kind's parameters."""

    name: str
    kind: str  # "box" | "sphere" | "cylinder"
    R: np.ndarray
    p: np.ndarray
    half_extents: np.ndarray  # box: half sizes; sphere: (r, r, r); cylinder: (r, r, L/2)

    @staticmethod
    def from_pose(name: str, kind: str, position, rpy, half_extents) -> Primitive:
        """Build from a position and roll-pitch-yaw (radians, extrinsic xyz)."""
        return Primitive(name, kind, rpy_matrix(rpy), np.asarray(position, float),
                         np.asarray(half_extents, float))

    def __post_init__(self):
        if self.kind not in KIND_CODES:
            raise ValueError(f"primitive {self.name!r}: unknown kind {self.kind!r}, expected one of "
                             f"{sorted(KIND_CODES)}")

    @cached_property
    def _field(self) -> PrimitiveField:
        return PrimitiveField([self])  # the compiled loop with this primitive alone

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (M,) of points (M, 3) in the root frame (no gradient: cheaper)."""
        return self._field.distance(points)

    def distance_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (M,) and gradient (M, 3) of points (M, 3) in the root frame."""
        return self._field.distance_and_gradient(points)


class FieldUnion:
    """The union of obstacle fields: minimum distance, gradient of the field attaining it."""

    def __init__(self, fields: list):
        self.fields = [f for f in fields if f is not None]

    def distance_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (M,) to the nearest obstacle of any field and its gradient (M, 3)."""
        points = np.asarray(points, float).reshape(-1, 3)
        if not self.fields:
            return np.full(len(points), np.inf), np.zeros_like(points)
        if len(self.fields) == 1:
            return self.fields[0].distance_and_gradient(points)
        ds, gs = zip(*(f.distance_and_gradient(points) for f in self.fields))
        D = np.stack(ds)
        k = D.argmin(axis=0)
        idx = np.arange(len(points))
        return D[k, idx], np.stack(gs)[k, idx]

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (M,) to the nearest obstacle of any field."""
        points = np.asarray(points, float).reshape(-1, 3)
        if not self.fields:
            return np.full(len(points), np.inf)
        if len(self.fields) == 1:
            return self.fields[0].distance(points)
        return np.min([f.distance(points) for f in self.fields], axis=0)

    def tree_hinges(self, JR: np.ndarray, Jp: np.ndarray, tree: SphereTree, epsilon: float) -> Hinges | None:
        """The compiled sphere-tree search of a union of one field that has it
        (`PrimitiveField.tree_hinges`), else None: the caller evaluates the spheres itself."""
        if len(self.fields) == 1 and hasattr(self.fields[0], "tree_hinges"):
            return self.fields[0].tree_hinges(JR, Jp, tree, epsilon)
        return None


class PrimitiveField(FieldUnion):
    """The union of primitives: minimum signed distance and the gradient of the closest
    (one compiled loop over points and primitives, `sdf_kernels.union_sdf`)."""

    def __init__(self, primitives: list[Primitive]):
        super().__init__(list(primitives))
        self.primitives = self.fields
        self._kinds = np.array([KIND_CODES[q.kind] for q in self.primitives], np.int64)
        self._R = np.array([q.R for q in self.primitives], float).reshape(-1, 3, 3)
        self._p = np.array([q.p for q in self.primitives], float).reshape(-1, 3)
        self._half = np.array([q.half_extents for q in self.primitives], float).reshape(-1, 3)
        self._capacity = 1024  # the output size of `tree_hinges`, grown when a pass needs more

    def __len__(self) -> int:
        return len(self.primitives)

    def distance_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (M,) to the nearest primitive and its gradient (M, 3)."""
        pts = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
        return union_sdf(pts, self._kinds, self._R, self._p, self._half, True)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (M,) to the nearest primitive."""
        pts = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
        return union_sdf(pts, self._kinds, self._R, self._p, self._half, False)[0]

    def tree_hinges(self, JR: np.ndarray, Jp: np.ndarray, tree: SphereTree, epsilon: float) -> Hinges:
        """The spheres of a `factors.obstacle.SphereTree` within `epsilon` (m) of the union at
        each configuration b of the joint frames (root_R_joint JR (B, nj, 3, 3), root_p_joint
        Jp (B, nj, 3)): (b, s, h = epsilon + r_s - d, root-frame gradient of d (A, 3)), in the
        order of configurations, groups, sub-groups and spheres; one compiled pass
        (`sdf_kernels.tree_hinges`), the same terms as testing the tree level by level."""
        args = (JR, Jp, *tree.arrays(), float(epsilon), self._kinds, self._R, self._p, self._half)
        while True:  # one more pass when the outputs were too short (their size is kept)
            cap = self._capacity
            out = (np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap), np.empty((cap, 3)))
            n = tree_hinges(*args, *out)
            if n <= cap:
                return tuple(a[:n] for a in out)
            self._capacity = n

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, list[str]]:
        """Distance to the nearest primitive and its name, per point."""
        ds = np.stack([p.distance(points) for p in self.primitives])
        k = ds.argmin(axis=0)
        return ds.min(axis=0), [self.primitives[i].name for i in k]
