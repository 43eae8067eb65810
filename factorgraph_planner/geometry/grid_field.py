"""Distance fields for perceived obstacles: a voxel-grid SDF and convex polytopes.

`GridSDF` samples the exact signed distance to convex triangle meshes (distance from
Open3D's RaycastingScene, sign from the half-spaces) at the nodes of a regular grid and
interpolates trilinearly; its gradient is the exact derivative of that interpolant, so the
obstacle factor's Jacobians stay consistent.
`ConvexPolytope` is the half-space form of a convex hull: its value max_i(n_i.x + b_i) is
the exact signed distance inside and a lower bound outside, which is what the exact check
needs for pruning and penetration depth.
Frames: the robot's root frame; units metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import trimesh


@dataclass(frozen=True)
class GridSDF:
    """Signed distance samples on a regular grid: node (i, j, k) is at origin + spacing*(i, j, k).

    Outside the grid the distance is extrapolated as the border value plus the distance to
    the grid box (a lower bound of the true distance when the obstacles lie inside it)."""

    origin: np.ndarray  # (3,) root frame, metres
    spacing: float  # metres
    values: np.ndarray  # (nx, ny, nz) signed distance, metres

    @staticmethod
    def from_meshes(
        meshes: list[trimesh.Trimesh], lower: np.ndarray, upper: np.ndarray, spacing: float = 0.01
    ) -> GridSDF:
        """Sample the signed distance to the union of convex closed `meshes` (hulls, boxes)
        on the box [lower, upper]."""
        from factorgraph_planner.extras import load

        o3d = load("perception", "open3d", "point clouds and their obstacle models")
        lower, upper = np.asarray(lower, float), np.asarray(upper, float)
        if not meshes:
            raise ValueError("no meshes to build a distance field from")
        shape = np.maximum(np.ceil((upper - lower) / spacing).astype(int) + 1, 2)
        axes = [lower[i] + spacing * np.arange(shape[i]) for i in range(3)]
        nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        values = np.full(len(nodes), np.inf)
        for mesh in meshes:  # one scene per mesh: the signed distance of a union is the min
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(
                o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)),
            )
            # unsigned distance from Open3D, the sign from the half-spaces: exact for convex
            # meshes (the ray-parity sign of compute_signed_distance flips now and then
            # where a ray grazes an edge)
            d = scene.compute_distance(o3d.core.Tensor(nodes.astype(np.float32))).numpy().astype(float)
            d = np.where(ConvexPolytope.from_mesh("", mesh).distance(nodes) < 0, -d, d)
            values = np.minimum(values, d.astype(float))
        return GridSDF(lower, float(spacing), values.reshape(shape))

    @property
    def upper(self) -> np.ndarray:
        """The grid's far corner (root frame)."""
        return self.origin + self.spacing * (np.array(self.values.shape) - 1)

    def _corners(self, points: np.ndarray):
        """Cell corner values c[m, a, b, e], cell fractions (M, 3), distance beyond the grid
        (M,) and the clamped grid coordinates of each point."""
        shape = np.array(self.values.shape)
        u = (points - self.origin) / self.spacing
        inside = np.clip(u, 0.0, shape - 1 - 1e-9)
        beyond = np.sqrt((((u - inside) * self.spacing) ** 2).sum(axis=1))
        i0 = inside.astype(int)
        f = inside - i0
        ny, nz = shape[1], shape[2]
        base = (i0[:, 0] * ny + i0[:, 1]) * nz + i0[:, 2]
        offsets = np.array([(a * ny + b) * nz + e for a in (0, 1) for b in (0, 1) for e in (0, 1)])
        c = self.values.reshape(-1)[base[:, None] + offsets].reshape(-1, 2, 2, 2)
        return c, f, beyond, u, inside

    def distance_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Trilinear signed distance (M,) and its gradient (M, 3) at points (M, 3)."""
        points = np.asarray(points, float).reshape(-1, 3)
        c, f, beyond, u, inside = self._corners(points)
        fx, fy, fz = f[:, 0, None, None], f[:, 1, None], f[:, 2]
        cx = c[:, 0] + (c[:, 1] - c[:, 0]) * fx  # (M, 2, 2) interpolated along x
        cxy = cx[:, 0] + (cx[:, 1] - cx[:, 0]) * fy  # (M, 2) along y
        d = cxy[:, 0] + (cxy[:, 1] - cxy[:, 0]) * fz
        dx = c[:, 1] - c[:, 0]
        dxy = dx[:, 0] + (dx[:, 1] - dx[:, 0]) * fy
        dyx = cx[:, 1] - cx[:, 0]
        g = (
            np.stack(
                [
                    dxy[:, 0] + (dxy[:, 1] - dxy[:, 0]) * fz,
                    dyx[:, 0] + (dyx[:, 1] - dyx[:, 0]) * fz,
                    cxy[:, 1] - cxy[:, 0],
                ],
                axis=1,
            )
            / self.spacing
        )
        out = beyond > 0
        if out.any():  # beyond the grid: the border value plus the distance to the grid box
            clipped = u[out] != inside[out]
            away = (u[out] - inside[out]) * self.spacing / beyond[out, None]
            d[out] += beyond[out]
            g[out] = np.where(clipped, 0.0, g[out]) + away
        return d, g

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Trilinear signed distance (M,) at points (M, 3)."""
        points = np.asarray(points, float).reshape(-1, 3)
        c, f, beyond, _, _ = self._corners(points)
        cx = c[:, 0] + (c[:, 1] - c[:, 0]) * f[:, 0, None, None]
        cxy = cx[:, 0] + (cx[:, 1] - cx[:, 0]) * f[:, 1, None]
        return cxy[:, 0] + (cxy[:, 1] - cxy[:, 0]) * f[:, 2] + beyond


@dataclass(frozen=True)
class ConvexPolytope:
    """A convex body {x : normals @ x + offsets <= 0} (unit outward normals, root frame)."""

    name: str
    normals: np.ndarray  # (F, 3)
    offsets: np.ndarray  # (F,)

    @staticmethod
    def from_mesh(name: str, mesh: trimesh.Trimesh) -> ConvexPolytope:
        """The half-spaces of a convex mesh's faces (outward normals)."""
        normals = np.asarray(mesh.face_normals, float)
        offsets = -np.einsum("ij,ij->i", normals, mesh.triangles_center)
        return ConvexPolytope(name, normals, offsets)

    def distance_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """max_i(n_i.x + b_i): exact signed distance inside, a lower bound outside (M,), and
        the normal of the attaining face (M, 3)."""
        s = np.asarray(points, float).reshape(-1, 3) @ self.normals.T + self.offsets
        k = s.argmax(axis=1)
        return s[np.arange(len(s)), k], self.normals[k]

    def distance(self, points: np.ndarray) -> np.ndarray:
        """max_i(n_i.x + b_i) (M,)."""
        return (np.asarray(points, float).reshape(-1, 3) @ self.normals.T + self.offsets).max(axis=1)
