"""The reactive run's sensing loop: the simulated depth camera renders at its rate while the
robot moves, the perception side finds what is new against the static scene seen in the
first frame (`perception.change`), and what changed goes to the replanner.

Per frame the latency from the image's arrival to the new plan in hand is split into
perception (back-projection, change detection, clustering, tracking), update (the iSAM2
update) and check (the exact check of the updated plan); PyBullet's rendering is timed apart
and not counted (a real camera delivers the image). Times in seconds, root frame, metres.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from factorgraph_planner.perception.change import (
    ChangeDetector,
    ChangeParams,
    DepthBackground,
    ObstacleTracker,
    StaticWatch,
    TrackUpdate,
    within_spheres,
)
from factorgraph_planner.perception.pipeline import camera_pose, intrinsics, perceive
from factorgraph_planner.perception.pointcloud import depth_to_cloud
from factorgraph_planner.robot.kinematics import BatchedKinematics
from factorgraph_planner.robot.spheres import BodySpheres
from factorgraph_planner.scene import PerceptionSpec
from factorgraph_planner.sim.camera import depth_image


@dataclass
class FrameRecord:
    """One camera frame: its time `t` (s, the reach's clock), rendering (not counted), the
    perception's time, the new points and boxes it found; for a frame that changed the
    plan, the update's and the check's times, what changed, whether the answer verified on
    what the planner knows and on the true geometry."""

    t: float
    render_s: float
    perception_s: float
    new_points: int
    boxes: int
    update_s: float | None = None
    check_s: float | None = None
    change: str | None = None
    verified: bool | None = None
    true_verified: bool | None = None  # the answer checked against the true geometry of the moment
    handed: list | None = None  # the boxes handed to the planner: [name, centre (3,), size (3,)] (m)

    @property
    def latency_s(self) -> float:
        """Image to new plan in hand: perception, update and check (s)."""
        return self.perception_s + (self.update_s or 0.0) + (self.check_s or 0.0)

    def as_dict(self) -> dict:
        """JSON-ready dict, the latency included."""
        return asdict(self) | {"latency_s": self.latency_s}


class SensingLoop:
    """The camera and the perception of one reactive run in a running `Simulation`: the
    static scene perceived from the first frame (`pipeline.perceive`, the robot's points
    removed at its start) and its first three frames' per-pixel background
    (`DepthBackground`, the scene's obstacles owning their pixels), then per frame the
    changed region's new points (`ChangeDetector`), the tracked obstacles
    (`ObstacleTracker`) and the scene's obstacles seen gone (`StaticWatch`)."""

    def __init__(self, sim, spec: PerceptionSpec, world, spheres: BodySpheres, q_start: np.ndarray,
                 params: ChangeParams | None = None, noisy: bool = True):
        self.sim, self.spec, self.noisy = sim, spec, noisy
        self.params = params or ChangeParams()
        kin = BatchedKinematics(world.robot)
        joints, centres, radii = spheres.joint_ids, spheres.centres, spheres.radii
        self._frame = 0

        def body(q: np.ndarray):
            return kin.point_positions(np.atleast_2d(q), joints, centres)[0], radii

        t0 = time.perf_counter()
        first_depth = self._depth()
        more = [self._depth(), self._depth()]  # the background's other frames, before anything moves
        t1 = time.perf_counter()
        first = self._cloud(first_depth)
        static = perceive(first, spec, "static", world, q_start)
        self.static_models = static.models
        self.detector = ChangeDetector(static.models.sdf.distance, static.models.plane, spec.workspace, body,
                                       self.params, camera=np.asarray(spec.camera.position, float))
        self.tracker = ObstacleTracker(self.params)
        self.background = self._background(np.stack([first_depth] + more), body(q_start))
        for obs in world.obstacles:  # the scene's obstacles, watched for going
            self.background.own(obs.name, lambda x, o=obs: o.primitive.distance_and_gradient(x)[0])
        self.watch = StaticWatch(self.background, self.params)
        self.static_render_s, self.static_perception_s = t1 - t0, time.perf_counter() - t1

    def _background(self, depth: np.ndarray, body: tuple[np.ndarray, np.ndarray]) -> DepthBackground:
        """The first frames (F, H, W) as the static background, the robot's pixels (within its
        body spheres grown by the margin, at the start) marked."""
        noise = (self.spec.noise.sigma0, self.spec.noise.sigma_per_m2) if self.noisy else (0.0, 0.0)
        bg = DepthBackground(depth, intrinsics(self.spec.camera), camera_pose(self.spec.camera),
                             self.params.threshold, noise)
        pixels = np.flatnonzero(bg.seen)
        bg.leave_out(pixels[within_spheres(bg.points(bg.depth, pixels), *body, self.params.robot_margin)])
        return bg

    def _depth(self) -> np.ndarray:
        """The next frame's depth image (H, W) m, its noise drawn (the sensor's part)."""
        self._frame += 1
        noise = self.spec.noise.model_copy(update={"seed": self.spec.noise.seed + self._frame})
        return depth_image(self.sim, self.spec.model_copy(update={"noise": noise}), noisy=self.noisy)

    def _cloud(self, depth: np.ndarray):
        return depth_to_cloud(depth, intrinsics(self.spec.camera), camera_pose(self.spec.camera),
                              source="PyBullet depth camera")

    def frame(self, t: float, q: np.ndarray) -> tuple[FrameRecord, TrackUpdate]:
        """Render a frame at time t with the robot at configuration q (measured), find what
        changed; returns the frame's record (perception times: from the depth image on, its
        back-projection included) and the tracker's update."""
        t0 = time.perf_counter()
        depth = self._depth()
        t1 = time.perf_counter()
        change = self.detector.frame(self.background.changed_points(depth), q)
        upd = self.tracker.step(change.boxes, t)
        upd.remove += self.watch.step(depth)
        record = FrameRecord(t, t1 - t0, time.perf_counter() - t1, change.new_points, len(change.boxes))
        if upd.add:
            record.handed = [[o.name, list(o.position), list(o.size)] for o in upd.add]
        return record, upd


def latency_summary(frames: list[FrameRecord]) -> dict:
    """Medians and 95th percentiles (s) of the perception time over every frame and of the
    latency (perception, update, check) over the frames that changed the plan; the frame
    count, how many changed it, the rendering's median."""
    def stats(values: list[float]) -> dict:
        if not values:
            return {"median_s": None, "p95_s": None}
        return {"median_s": float(np.median(values)), "p95_s": float(np.percentile(values, 95))}

    updates = [f for f in frames if f.update_s is not None]
    return {"frames": len(frames), "updates": len(updates),
            "perception": stats([f.perception_s for f in frames]),
            "latency": stats([f.latency_s for f in updates]),
            "render_median_s": float(np.median([f.render_s for f in frames])) if frames else None}
