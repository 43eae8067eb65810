"""Obstacle models from a tabletop segmentation: what the planner and the exact check use.

Each object becomes the convex hull of its points together with their projections onto the
table plane (objects stand on the table: the space under their visible surface is taken as
occupied, the usual single-view assumption); the table becomes a thin box whose top face is
the fitted plane and whose outline is the inliers' minimum-area rectangle. The obstacle
factor gets a `GridSDF` sampled from these meshes; the exact check gets the meshes
themselves (python-fcl) and their half-spaces. Root frame, metres.
"""

from __future__ import annotations

import numpy as np
import trimesh

from factorgraph_planner.geometry.grid_field import GridSDF
from factorgraph_planner.geometry.perceived import PerceivedModels
from factorgraph_planner.perception.segmentation import TabletopSegmentation
from factorgraph_planner.perception.uncertainty import model_covariances
from factorgraph_planner.scene import DepthNoiseSpec


def _plane_frame(normal: np.ndarray) -> np.ndarray:
    """Rotation whose third column is `normal` (first two span the plane)."""
    a = np.array([1.0, 0, 0]) if abs(normal[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(normal, a)
    u /= np.linalg.norm(u)
    return np.column_stack([u, np.cross(normal, u), normal])


def table_box(seg: TabletopSegmentation, thickness: float) -> trimesh.Trimesh:
    """The table as a box: top face on the plane, outline the inliers' min-area rectangle."""
    n = seg.plane[:3]
    R = _plane_frame(n)
    local = seg.table_points @ R
    to_2d, extents = trimesh.bounds.oriented_bounds_2D(local[:, :2])
    centre_2d = -to_2d[:2, :2].T @ to_2d[:2, 2]
    rot2 = to_2d[:2, :2].T
    frame = R.copy()
    frame[:, :2] = R[:, :2] @ rot2
    top = -seg.plane[3]  # plane: n.x + d = 0 -> the plane's offset along n
    centre = R[:, :2] @ centre_2d + n * (top - thickness / 2)
    T = np.eye(4)
    T[:3, :3] = frame
    if np.linalg.det(frame) < 0:
        T[:3, 0] *= -1
    T[:3, 3] = centre
    return trimesh.creation.box(extents=[extents[0], extents[1], thickness], transform=T)


def object_hull(seg: TabletopSegmentation, points: np.ndarray) -> trimesh.Trimesh:
    """Convex hull of an object's points and their projections onto the table plane."""
    h = seg.height(points)
    foot = points - h[:, None] * seg.plane[:3]
    return trimesh.convex.convex_hull(np.vstack([points, foot]))


SDF_MARGIN = 0.15  # metres of grid around the models; beyond it the SDF is a lower bound


def build_models(
    seg: TabletopSegmentation, prefix: str, table_thickness: float = 0.03, sdf_spacing: float = 0.01,
    camera_origin: np.ndarray | None = None, noise: DepthNoiseSpec | None = None,
) -> PerceivedModels:
    """Meshes for the table and each object, and their SDF sampled on the models' bounding
    box grown by SDF_MARGIN; with the camera's centre (root frame) and its noise, each
    model's position covariance (`uncertainty.model_covariances`)."""
    names = [f"{prefix}/table"]
    meshes = [table_box(seg, table_thickness)]
    for k, pts in enumerate(seg.objects):
        if len(pts) >= 4:
            names.append(f"{prefix}/object{k + 1}")
            meshes.append(object_hull(seg, pts))
    covs, plane = (None, None) if camera_origin is None or noise is None else model_covariances(
        seg, names, camera_origin, noise)
    return PerceivedModels(names, meshes, sdf_of(meshes, sdf_spacing), seg.plane, covs,
                           None if plane is None else plane.as_dict())


def sdf_of(meshes: list[trimesh.Trimesh], spacing: float) -> GridSDF:
    """The grid SDF of the union of `meshes`, sampled at `spacing` m on their bounding box
    grown by SDF_MARGIN."""
    lo = np.min([m.bounds[0] for m in meshes], axis=0) - SDF_MARGIN
    hi = np.max([m.bounds[1] for m in meshes], axis=0) + SDF_MARGIN
    return GridSDF.from_meshes(meshes, lo, hi, spacing)
