"""Analytic signed distance fields of primitive obstacles, for the obstacle factor.

Distances in metres (negative inside), gradients unit vectors in the root frame. Boxes,
spheres and cylinders are exact; a mesh obstacle is represented by its oriented bounding
box (conservative). Implements `factors.protocols.DistanceField`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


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
        R = Rotation.from_euler("xyz", rpy).as_matrix()
        return Primitive(name, kind, R, np.asarray(position, float), np.asarray(half_extents, float))

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (M,) of points (M, 3) in the root frame (no gradient: cheaper)."""
        local = (points - self.p) @ self.R
        h = self.half_extents
        if self.kind == "sphere":
            return np.sqrt((local**2).sum(axis=1)) - h[0]
        if self.kind == "box":
            q = np.abs(local) - h
            outside = np.sqrt((np.maximum(q, 0.0) ** 2).sum(axis=1))
            return outside + np.minimum(q.max(axis=1), 0.0)
        return self.distance_and_gradient(points)[0]

    def distance_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (M,) and gradient (M, 3) of points (M, 3) in the root frame."""
        local = (points - self.p) @ self.R  # coordinates in the object frame
        h = self.half_extents
        if self.kind == "sphere":
            n = np.linalg.norm(local, axis=1)
            safe = np.where(n > 1e-12, n, 1.0)
            g = np.where(n[:, None] > 1e-12, local / safe[:, None], np.array([0, 0, 1.0]))
            d = n - h[0]
        elif self.kind == "box":
            d, g = _box_sdf(local, h)
        elif self.kind == "cylinder":
            d, g = _cylinder_sdf(local, h[0], h[2])
        else:
            raise ValueError(f"unknown primitive kind {self.kind!r}")
        return d, g @ self.R.T


def _box_sdf(x: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q = np.abs(x) - h
    sign = np.where(x >= 0, 1.0, -1.0)
    outside = np.maximum(q, 0.0)
    n_out = np.linalg.norm(outside, axis=1)
    inside = n_out <= 0.0
    d = np.where(inside, q.max(axis=1), n_out)
    g = np.zeros_like(x)
    out_idx = ~inside
    g[out_idx] = outside[out_idx] * sign[out_idx] / n_out[out_idx, None]
    if inside.any():
        axis = q[inside].argmax(axis=1)
        gi = np.zeros((inside.sum(), 3))
        gi[np.arange(len(axis)), axis] = sign[inside][np.arange(len(axis)), axis]
        g[inside] = gi
    return d, g


def _cylinder_sdf(x: np.ndarray, r: float, half_len: float) -> tuple[np.ndarray, np.ndarray]:
    rho = np.linalg.norm(x[:, :2], axis=1)
    radial = np.where(rho[:, None] > 1e-12, x[:, :2] / np.maximum(rho, 1e-12)[:, None], [1.0, 0.0])
    a = rho - r
    b = np.abs(x[:, 2]) - half_len
    sz = np.where(x[:, 2] >= 0, 1.0, -1.0)
    out = np.stack([np.maximum(a, 0), np.maximum(b, 0)], axis=1)
    n_out = np.linalg.norm(out, axis=1)
    inside = n_out <= 0
    d = np.where(inside, np.maximum(a, b), n_out)
    g2 = np.where(
        inside[:, None],
        np.where((a > b)[:, None], [1.0, 0.0], [0.0, 1.0]),
        out / np.maximum(n_out, 1e-300)[:, None],
    )
    g = np.concatenate([radial * g2[:, :1], (sz * g2[:, 1])[:, None]], axis=1)
    return d, g


class FieldUnion:
    """The union of obstacle fields: minimum distance, gradient of the field attaining it."""

    def __init__(self, fields: list):
        self.fields = [f for f in fields if f is not None]

    def distance_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (M,) to the nearest obstacle of any field and its gradient (M, 3)."""
        points = np.asarray(points, float).reshape(-1, 3)
        if not self.fields:
            return np.full(len(points), np.inf), np.zeros_like(points)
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
        return np.min([f.distance(points) for f in self.fields], axis=0)


class PrimitiveField(FieldUnion):
    """The union of primitives: minimum signed distance and the gradient of the closest."""

    def __init__(self, primitives: list[Primitive]):
        super().__init__(list(primitives))
        self.primitives = self.fields

    def __len__(self) -> int:
        return len(self.primitives)

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, list[str]]:
        """Distance to the nearest primitive and its name, per point."""
        ds = np.stack([p.distance_and_gradient(points)[0] for p in self.primitives])
        k = ds.argmin(axis=0)
        return ds.min(axis=0), [self.primitives[i].name for i in k]
