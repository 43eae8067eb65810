"""From a sensor to obstacle models: the depth camera's model (pose, intrinsics, noise), the
robot self-filter and the perception pipeline that scene point-cloud obstacles and `fgplan
perceive` run (`sim.camera` renders the images in PyBullet).

The camera's optical frame: z forward, x right, y down; its pose `root_T_camera` is in the
robot's root frame. Depth is metres along the optical axis; no return is NaN.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from factorgraph_planner.geometry.perceived import PerceivedModels
from factorgraph_planner.geometry.world import World
from factorgraph_planner.perception.pointcloud import Cloud, Intrinsics, read_cloud
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.scene import CameraSpec, DepthNoiseSpec, PerceptionSpec, PointCloudObstacle, Scene

if TYPE_CHECKING:  # segmentation and modelling (scipy's k-d trees, trimesh) load when a cloud is perceived
    from factorgraph_planner.perception.segmentation import TabletopSegmentation


def camera_pose(spec: CameraSpec) -> np.ndarray:
    """root_T_camera (4x4) of a camera at spec.position looking at spec.look_at, root z up."""
    eye, at = np.asarray(spec.position, float), np.asarray(spec.look_at, float)
    z = at - eye
    z /= np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = eye
    return T


def intrinsics(spec: CameraSpec) -> Intrinsics:
    """The camera's pinhole intrinsics."""
    return Intrinsics.from_fov(spec.width, spec.height, spec.vertical_fov_deg)


def add_depth_noise(depth: np.ndarray, noise: DepthNoiseSpec) -> np.ndarray:
    """Time-of-flight-like noise: Gaussian, sigma0 + sigma_per_m2 * z^2, and dropouts (NaN)."""
    rng = np.random.default_rng(noise.seed)
    sigma = noise.sigma0 + noise.sigma_per_m2 * np.nan_to_num(depth) ** 2
    noisy = depth + rng.standard_normal(depth.shape) * sigma
    noisy[rng.random(depth.shape) < noise.dropout] = np.nan
    return noisy


def robot_filter(world, q: np.ndarray, margin: float):
    """A mask function: root-frame points within `margin` metres of the robot's link meshes
    at configuration q (Open3D raycasting distance to the posed meshes)."""
    from factorgraph_planner.extras import load

    o3d = load("perception", "open3d", "point clouds and their obstacle models")
    R, p = world.kin.joint_frames(np.atleast_2d(q))
    scene = o3d.t.geometry.RaycastingScene()
    for link in world.links:
        j = link.joint_id
        verts = link.vertices @ R[0, j].T + p[0, j]
        scene.add_triangles(
            o3d.core.Tensor(verts.astype(np.float32)), o3d.core.Tensor(np.asarray(link.faces, np.uint32))
        )

    def mask(points: np.ndarray) -> np.ndarray:
        if len(points) == 0:
            return np.zeros(0, bool)
        d = scene.compute_distance(o3d.core.Tensor(np.asarray(points, np.float32))).numpy()
        return d <= margin

    return mask


@dataclass
class Perception:
    """A perceived scene: the cloud (valid points), the segmentation and the models."""

    cloud: Cloud
    segmentation: TabletopSegmentation
    models: PerceivedModels

    def summary(self) -> dict:
        """Counts and timings, JSON-ready."""
        seg = self.segmentation
        return {
            "source": self.cloud.source,
            "dropped_invalid_points": self.cloud.dropped_invalid,
            "counts": seg.counts,
            "seconds": {k: round(v, 4) for k, v in seg.seconds.items()},
            "objects": len(seg.objects),
            "models": self.models.names,
            "plane": seg.plane.tolist(),
            "uncertainty": self.uncertainty(),
        }

    def uncertainty(self) -> dict | None:
        """The models' position uncertainty from the sensor's noise (`perception.uncertainty`):
        the table plane's offset, height and tilt standard deviations and each model's position
        standard deviation along its most uncertain direction (m); None without a noise model."""
        m = self.models
        if m.position_covs is None:
            return None
        return {"table": m.plane_uncertainty,
                "position_std_m": {name: float(np.sqrt(max(np.linalg.eigvalsh(c)[-1], 0.0)))
                                   for name, c in zip(m.names, m.position_covs)}}


def segment(cloud: Cloud, spec: PerceptionSpec, world=None, q=None):
    """The tabletop segmentation of a cloud (`segmentation.segment_tabletop` with the spec's
    voxel and workspace): the table plane and the objects' points, no models. With `world`
    and `q` the robot's own points (at configuration q) are removed first."""
    from factorgraph_planner.perception.segmentation import SegmentationParams, segment_tabletop

    params = SegmentationParams(voxel=spec.voxel, workspace=spec.workspace)
    mask = robot_filter(world, q, spec.robot_margin) if world is not None and q is not None else None
    return segment_tabletop(cloud.in_root(), cloud.root_T_camera[:3, 3], params, mask, source=cloud.source)


def with_models(cloud: Cloud, seg, spec: PerceptionSpec, prefix: str = "perceived") -> Perception:
    """The perception of a segmented cloud: its obstacle models (table box, hulls, grid SDF;
    `models.build_models`, names prefixed by `prefix`) built from the segmentation `seg`."""
    from factorgraph_planner.perception.models import build_models

    return Perception(cloud, seg, build_models(seg, prefix, spec.table_thickness, spec.sdf_spacing,
                                               cloud.root_T_camera[:3, 3], spec.noise))


def perceive(cloud: Cloud, spec: PerceptionSpec, prefix: str = "perceived", world=None, q=None) -> Perception:
    """Segment a cloud (`segment`) and build the obstacle models (`with_models`). With `world`
    and `q` the robot's own points (at configuration q) are removed first."""
    return with_models(cloud, segment(cloud, spec, world, q), spec, prefix)


_CACHE: dict[tuple, Perception] = {}
_CACHE_SIZE = 16


def perceive_obstacle(obs: PointCloudObstacle, spec: PerceptionSpec, world=None, q=None) -> Perception:
    """Perceive a scene's point-cloud obstacle (cached per file, pose, settings, robot and
    configuration: replanning and repeated checks do not redo it). The robot's points are
    removed at configuration q when `world` and `q` are given."""
    file = Path(obs.file)
    key = (
        str(file),
        file.stat().st_mtime if file.is_file() else 0.0,
        None if obs.camera_pose is None else tuple(obs.camera_pose),
        spec.model_dump_json(),
        obs.name,
        None if world is None else id(world.robot),
        None if q is None else tuple(np.asarray(q, float).tolist()),
    )
    if key not in _CACHE:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        cloud = read_cloud(file, obs.camera_pose)
        _CACHE[key] = perceive(cloud, spec, obs.name, world, q)
    return _CACHE[key]


def sdf_error(
    sdf,
    true_field,
    lower: np.ndarray,
    upper: np.ndarray,
    band: float = 0.10,
    samples: int = 200_000,
    seed: int = 0,
) -> dict:
    """Absolute error of a perceived SDF against the true distance at random free-space points
    of the box [lower, upper] within `band` metres of the true surfaces (metres)."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(lower, upper, (samples, 3))
    truth = true_field.distance(X)
    near = (truth > 0) & (truth <= band)
    err = np.abs(sdf.distance(X[near]) - truth[near])
    return {
        "points": int(near.sum()),
        "band_m": band,
        "median_m": float(np.median(err)),
        "p95_m": float(np.percentile(err, 95)),
        "max_m": float(err.max()),
    }


def scene_world(scene: Scene, robot: Robot) -> World:
    """The exact `World` of `scene` for `robot`, its point-cloud obstacles perceived
    (`perceive_obstacle`, the robot's own points removed at the scene's start)."""
    return World(scene, robot, perceive=perceive_obstacle)
