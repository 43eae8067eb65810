"""Tabletop segmentation with Open3D: the table plane and the objects standing on it.

Steps, all on root-frame points (metres): crop to the workspace box, voxel downsample,
remove the robot's own points (a mask from `robot_filter`), statistical outlier removal,
RANSAC for the dominant plane (seeded, `_ransac_inliers`; the table, refitted by least
squares on its inliers until they stop changing), then
the points above it are clustered with DBSCAN.
Plain Euclidean clustering merges objects that touch (a box stacked on another), so before
DBSCAN the points on concave creases are set aside: a pair of neighbours whose normals
differ by more than `crease_angle_deg` and turn inwards ((n_i - n_j).(p_i - p_j) < 0, the
convexity test of LCCP, Stein et al. CVPR 2014) marks both points; creases are where two
objects meet, while the convex edges of one box stay connected. The crease points join
their nearest cluster afterwards.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from factorgraph_planner.errors import PlannerInputError

PLANE_SEED = 0  # the table plane's RANSAC samples (`_ransac_inliers`)
PLANE_SCORE_POINTS = 4000  # points each RANSAC hypothesis is scored on, at most
PLANE_POLISH_ROUNDS = 20  # least-squares refits of the table plane after RANSAC, at most


@dataclass(frozen=True)
class SegmentationParams:
    """Parameters of `segment_tabletop` (metres, degrees)."""

    voxel: float = 0.01
    outlier_neighbours: int = 10
    outlier_std_ratio: float = 2.0
    plane_threshold: float = 0.012
    plane_iterations: int = 200
    min_height: float = 0.012  # above the plane: object points start here
    normal_radius: float = 0.02
    crease_angle_deg: float = 30.0
    cluster_eps_voxels: float = 1.8
    min_cluster_points: int = 20  # downsampled points
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None


@dataclass
class TabletopSegmentation:
    """The result: plane (a, b, c, d) with unit normal pointing to the camera's side, the
    downsampled table inliers (K, 3), one (Ni, 3) array per object, and bookkeeping."""

    plane: np.ndarray
    table_points: np.ndarray
    objects: list[np.ndarray]
    counts: dict[str, int] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed height (M,) of root-frame points above the table plane (metres)."""
        return np.asarray(points, float) @ self.plane[:3] + self.plane[3]

    def table_mask(self, points: np.ndarray, threshold: float | None = None) -> np.ndarray:
        """Which points (M,) lie on the table plane (|height| <= threshold) and within the
        extent of its inliers."""
        threshold = self.counts.get("plane_threshold_mm", 12) / 1000 if threshold is None else threshold
        points = np.asarray(points, float)
        on = np.abs(self.height(points)) <= threshold
        lo, hi = self.table_points.min(axis=0) - 0.02, self.table_points.max(axis=0) + 0.02
        return on & np.all((points >= lo) & (points <= hi), axis=1)


def _refit_plane(points: np.ndarray) -> np.ndarray:
    """Total least-squares plane (a, b, c, d), unit normal, through points (K, 3)."""
    centre = points.mean(axis=0)
    normal = np.linalg.svd(points - centre, full_matrices=False)[2][-1]
    return np.append(normal, -normal @ centre)


def _crease_points(points: np.ndarray, normals: np.ndarray, radius: float, angle_deg: float) -> np.ndarray:
    """Mask (N,) of points with a neighbour across a concave crease sharper than angle_deg."""
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    crease = np.zeros(len(points), bool)
    if len(pairs) == 0:
        return crease
    i, j = pairs[:, 0], pairs[:, 1]
    turn = np.einsum("ij,ij->i", normals[i] - normals[j], points[i] - points[j])
    sharp = np.einsum("ij,ij->i", normals[i], normals[j]) < np.cos(np.radians(angle_deg))
    concave = sharp & (turn < 0)
    crease[i[concave]] = True
    crease[j[concave]] = True
    return crease


def _ransac_inliers(Q: np.ndarray, threshold: float, iterations: int) -> np.ndarray:
    """Indices of the points Q (N, 3) within `threshold` (m) of the plane through three of
    them that has the most such points, of `iterations` triples drawn with a fixed seed
    (`PLANE_SEED`): RANSAC, all hypotheses scored in one matrix product on at most
    `PLANE_SCORE_POINTS` of the points, the inliers then taken from all. Open3D's
    `segment_plane` draws its samples in parallel threads and differs from run to run on
    the same cloud; this one does not, so a benchmark on perceived scenes repeats."""
    rng = np.random.default_rng(PLANE_SEED)
    a, b, c = (Q[i] for i in rng.integers(0, len(Q), (3, iterations)))
    normal = np.cross(b - a, c - a)
    length = np.linalg.norm(normal, axis=1)
    ok = length > 1e-12  # three distinct, not collinear points
    normal, a = normal[ok] / length[ok, None], a[ok]
    if not len(normal):
        return np.arange(len(Q))
    # each hypothesis scored on the same random `PLANE_SCORE_POINTS` of the points (all of
    # them when fewer): the table's plane holds most of a tabletop cloud, a few thousand
    # points tell it from the others, and the scoring is the algorithm's cost
    scored = Q if len(Q) <= PLANE_SCORE_POINTS else Q[rng.choice(len(Q), PLANE_SCORE_POINTS, replace=False)]
    support = (np.abs(scored @ normal.T - np.einsum("ij,ij->i", normal, a)) <= threshold).sum(axis=0)
    best = int(np.argmax(support))  # the first of the best
    return np.flatnonzero(np.abs((Q - a[best]) @ normal[best]) <= threshold)


def _polished_plane(Q: np.ndarray, inliers: np.ndarray, threshold: float) -> np.ndarray:
    """The plane (a, b, c, d) of points Q (N, 3) refitted by least squares on RANSAC's
    inliers, then again on the points within `threshold` (m) of the last fit until that set
    stops changing (at most `PLANE_POLISH_ROUNDS`): the plane of the table's points, not of
    the three RANSAC drew."""
    plane = _refit_plane(Q[inliers])
    mask = np.zeros(len(Q), bool)
    for _ in range(PLANE_POLISH_ROUNDS):
        near = np.abs(Q @ plane[:3] + plane[3]) <= threshold
        if np.array_equal(near, mask) or near.sum() < 3:
            break
        mask = near
        plane = _refit_plane(Q[mask])
    return plane


def segment_tabletop(
    points: np.ndarray,
    camera_position: np.ndarray,
    params: SegmentationParams | None = None,
    robot_filter: Callable[[np.ndarray], np.ndarray] | None = None,
    source: str = "<cloud>",
) -> TabletopSegmentation:
    """Find the table plane and the objects on it in root-frame points (N, 3).

    `camera_position` (root frame) orients the plane normal and the surface normals;
    `robot_filter(points) -> mask` marks the robot's own points, which are removed."""
    from factorgraph_planner.extras import load

    o3d = load("perception", "open3d", "point clouds and their obstacle models")
    p = params or SegmentationParams()
    t0 = time.perf_counter()
    seconds: dict[str, float] = {}
    points = np.asarray(points, float).reshape(-1, 3)
    counts = {"input": len(points), "plane_threshold_mm": int(round(p.plane_threshold * 1000))}
    if p.workspace is not None:
        lo, hi = np.asarray(p.workspace[0]), np.asarray(p.workspace[1])
        points = points[np.all((points >= lo) & (points <= hi), axis=1)]
    counts["in_workspace"] = len(points)
    if len(points) == 0:
        raise PlannerInputError(
            "no point of the cloud lies in the workspace: is the camera pose right?", file=source
        )
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud = cloud.voxel_down_sample(p.voxel)
    counts["downsampled"] = len(cloud.points)
    if robot_filter is not None:
        kept = np.asarray(cloud.points)
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(kept[~robot_filter(kept)]))
    counts["without_robot"] = len(cloud.points)
    cloud, _ = cloud.remove_statistical_outlier(p.outlier_neighbours, p.outlier_std_ratio)
    counts["after_outliers"] = len(cloud.points)
    seconds["filter"] = time.perf_counter() - t0
    if len(cloud.points) < 3:
        raise PlannerInputError("fewer than 3 points left after filtering: no table to find", file=source)
    Q = np.asarray(cloud.points)
    plane = _polished_plane(Q, _ransac_inliers(Q, p.plane_threshold, p.plane_iterations), p.plane_threshold)
    if plane[:3] @ np.asarray(camera_position, float) + plane[3] < 0:
        plane = -plane
    table = Q[np.abs(Q @ plane[:3] + plane[3]) <= p.plane_threshold]
    counts["table_inliers"] = len(table)
    seconds["plane"] = time.perf_counter() - t0 - seconds["filter"]
    above = Q[Q @ plane[:3] + plane[3] > p.min_height]
    objects: list[np.ndarray] = []
    if len(above) >= p.min_cluster_points:
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(above))
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(p.normal_radius, 30))
        pc.orient_normals_towards_camera_location(np.asarray(camera_position, float))
        eps = p.cluster_eps_voxels * p.voxel
        crease = _crease_points(above, np.asarray(pc.normals), eps, p.crease_angle_deg)
        core = np.nonzero(~crease)[0]
        labels = np.full(len(above), -1)
        if len(core):
            core_pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(above[core]))
            labels[core] = np.asarray(core_pc.cluster_dbscan(eps, 3))
        sizes = np.bincount(labels[labels >= 0], minlength=1)
        labels = np.where((labels >= 0) & (sizes[np.maximum(labels, 0)] >= p.min_cluster_points), labels, -1)
        kept = np.nonzero(labels >= 0)[0]
        if len(kept):  # crease (and small-cluster) points join the nearest kept cluster
            dist, nn = cKDTree(above[kept]).query(above[labels < 0], distance_upper_bound=2 * eps)
            joined = np.full(len(nn), -1)
            hit = np.isfinite(dist)
            joined[hit] = labels[kept[nn[hit]]]
            labels[labels < 0] = joined
        objects = [above[labels == k] for k in np.unique(labels[labels >= 0])]
        objects.sort(key=len, reverse=True)
    counts["object_points"] = int(sum(len(o) for o in objects))
    seconds["objects"] = time.perf_counter() - t0 - seconds["filter"] - seconds["plane"]
    seconds["total"] = time.perf_counter() - t0
    return TabletopSegmentation(plane, table, objects, counts, seconds)
