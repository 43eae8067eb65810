"""The simulated depth camera: PyBullet renders the scene's camera (`perception.pipeline`
models it: pose, intrinsics, noise), and `perceive_scene` runs the whole chain from the
rendered image to the perceived scene and its pictures.

The camera's optical frame: z forward, x right, y down; its pose `root_T_camera` is in the
robot's root frame. Depth is metres along the optical axis; no return is NaN.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from factorgraph_planner.extras import load
from factorgraph_planner.outputs import write_json, write_text
from factorgraph_planner.perception.pipeline import (
    add_depth_noise,
    camera_pose,
    intrinsics,
    scene_world,
    sdf_error,
    segment,
    with_models,
)
from factorgraph_planner.perception.pointcloud import Cloud, camera_pose_vector, depth_to_cloud, write_cloud
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.scene import CameraSpec, PerceptionSpec, PointCloudObstacle
from factorgraph_planner.sim.figures import save_perception_plot
from factorgraph_planner.sim.simulation import Simulation

pb = load("sim", "pybullet", "simulation in PyBullet")


def render_depth(client: int, spec: CameraSpec, world_offset: np.ndarray) -> np.ndarray:
    """Depth image (H, W) metres, NaN where nothing is hit, from PyBullet's renderer.

    `world_offset` is the root frame's origin in PyBullet's world frame."""
    T = camera_pose(spec)
    eye = T[:3, 3] + world_offset
    view = pb.computeViewMatrix(
        eye.tolist(), (eye + T[:3, 2]).tolist(), (-T[:3, 1]).tolist(), physicsClientId=client
    )
    proj = pb.computeProjectionMatrixFOV(
        spec.vertical_fov_deg, spec.width / spec.height, spec.near, spec.far, physicsClientId=client
    )
    _, _, _, zbuf, _ = pb.getCameraImage(
        spec.width, spec.height, view, proj, renderer=pb.ER_TINY_RENDERER, physicsClientId=client
    )
    zbuf = np.reshape(np.asarray(zbuf, float), (spec.height, spec.width))
    depth = spec.far * spec.near / (spec.far - (spec.far - spec.near) * zbuf)
    return np.where(zbuf >= 1.0 - 1e-7, np.nan, depth)


def depth_image(sim, spec: PerceptionSpec, noisy: bool = True) -> np.ndarray:
    """The depth image (H, W) m a depth camera takes in a running `Simulation`, with the
    sensor's noise when `noisy`. The target marker (a visual-only ball) is moved out of
    sight while rendering."""
    pos, orn = pb.getBasePositionAndOrientation(sim.target_body, physicsClientId=sim.client)
    pb.resetBasePositionAndOrientation(sim.target_body, [0, 0, -100], orn, physicsClientId=sim.client)
    try:
        depth = render_depth(sim.client, spec.camera, sim.offset)
    finally:
        pb.resetBasePositionAndOrientation(sim.target_body, pos, orn, physicsClientId=sim.client)
    return add_depth_noise(depth, spec.noise) if noisy else depth


def capture(sim, spec: PerceptionSpec, noisy: bool = True) -> Cloud:
    """The cloud a depth camera sees in a running `Simulation` (root frame pose attached;
    `depth_image` back-projected)."""
    return depth_to_cloud(
        depth_image(sim, spec, noisy), intrinsics(spec.camera), camera_pose(spec.camera),
        source="PyBullet depth camera",
    )


def _seen_and_segmented(scene, robot, noisy: bool):
    """`scene` rendered by its depth camera in PyBullet (robot at the start configuration)
    and the tabletop segmented, the robot's own points removed: (the scene's exact World,
    the cloud, the segmentation, {"render_s", "perceive_s"})."""
    robot = robot or Robot.from_spec(scene.robot, scene.source)
    true_world = scene_world(scene, robot)
    t0 = time.perf_counter()
    with Simulation(scene, robot) as sim:
        cloud = capture(sim, scene.perception, noisy=noisy)
    t1 = time.perf_counter()
    seg = segment(cloud, scene.perception, true_world, np.asarray(scene.robot.start))
    return true_world, cloud, seg, {"render_s": t1 - t0, "perceive_s": time.perf_counter() - t1}


def segment_scene(scene, robot=None, noisy: bool = True):
    """See `scene` with its depth camera in PyBullet (robot at the start configuration) and
    segment the tabletop only (`perception.pipeline.segment`: the robot's points removed, no
    obstacle models or distance field, which a grasp's perception does not use). Returns
    (the cloud, the segmentation, {"render_s", "perceive_s"})."""
    _, cloud, seg, times = _seen_and_segmented(scene, robot, noisy)
    return cloud, seg, times


_SESSION: tempfile.TemporaryDirectory | None = None


def _session_directory() -> str:
    """A temporary directory for this process's clouds written without an output folder
    (the perceived scene names its cloud file): removed when the interpreter exits."""
    global _SESSION
    if _SESSION is None:
        _SESSION = tempfile.TemporaryDirectory(prefix="fgp_perceived_")
    return _SESSION.name


def perceive_scene(scene, robot=None, out: Path | None = None, noisy: bool = True):
    """See `scene` with its depth camera in PyBullet (robot at the start configuration),
    perceive it, and return (perception, the scene with its obstacles replaced by the seen
    cloud, a report with counts, timings and the SDF's error against the true obstacles).
    With `out`, write cloud.pcd, perceived_scene.yaml, perceived.png and perception.json;
    without, the cloud the perceived scene names goes to a temporary directory removed when
    the process exits."""
    import yaml

    true_world, cloud, seg, times = _seen_and_segmented(scene, robot, noisy)
    t0 = time.perf_counter()
    seen = with_models(cloud, seg, scene.perception, "camera")
    report = seen.summary() | {"render_s": times["render_s"],
                               "perceive_s": times["perceive_s"] + time.perf_counter() - t0, "noisy": noisy}
    if true_world.obstacles:
        lo, hi = (np.asarray(c, float) for c in scene.perception.workspace)
        report["sdf_error"] = sdf_error(seen.models.sdf, true_world.field, lo, hi)
    out_dir = Path(out) if out is not None else Path(tempfile.mkdtemp(dir=_session_directory()))
    cloud_file = write_cloud(cloud, out_dir / "cloud.pcd")
    obstacle = PointCloudObstacle(
        name="camera",
        type="pointcloud",
        file=cloud_file.resolve(),
        camera_pose=camera_pose_vector(cloud.root_T_camera),
    )
    perceived = scene.model_copy(update={"obstacles": [obstacle], "name": f"{scene.name}_perceived"})
    if out is not None:
        data = perceived.model_dump(mode="json", exclude={"source"})
        data["obstacles"][0]["file"] = "cloud.pcd"
        write_text(out_dir / "perceived_scene.yaml", yaml.safe_dump(data, sort_keys=False))
        report["files"] = {
            "cloud": str(cloud_file),
            "scene": str(out_dir / "perceived_scene.yaml"),
            "picture": str(save_perception_plot(out_dir / "perceived.png", seen)),
        }
        write_json(out_dir / "perception.json", report)
    return seen, perceived, report
