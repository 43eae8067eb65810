"""The object to grasp as the depth camera sees it: its segment and the primitive fitted to it.

The scene's depth camera (`perception.camera`, its noise) renders the scene in PyBullet with
the robot at its start, and the tabletop segmentation splits the objects
(`sim.camera.segment_scene`: no obstacle models or distance field are built). The scene
names the object to grasp (`target.object`); of the segments, the one whose centroid lies
nearest that object's position (horizontally) is taken as it, the cloud's full-resolution
points within a voxel of that segment's (downsampled) points are gathered, and a primitive
is fitted to them (`perception.object_fit.fit_primitive`). The candidates are then made on
that primitive instead of the scene's exact shape; the mass and friction are the scene's (a
camera does not see them). Root frame, metres.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.spatial import cKDTree

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.perception.object_fit import fit_primitive
from factorgraph_planner.scene import Scene
from factorgraph_planner.sim.camera import segment_scene

MATCH_M = 0.1  # m: a segment's centroid farther than this from the named object is not it


def perceived_object_scene(scene: Scene, robot=None) -> tuple[Scene, dict, np.ndarray]:
    """The scene with its `target.object` replaced by the primitive fitted to what the
    camera sees of it, a report (the fitted shape, its centre's distance from the true one,
    the points, the times) and the object's points (N, 3)."""
    scene.check_grasp_object()
    name = scene.target.object
    true = next(o for o in scene.obstacles if o.name == name)
    t0 = time.perf_counter()
    # the simulator draws a target: put it inside the object (the camera does not render it)
    looked = scene.model_copy(update={"target": scene.target.model_copy(update={"position": true.position})})
    cloud, seg, seen_report = segment_scene(looked, robot)
    if not seg.objects:
        raise PlannerInputError(f"the camera sees no object on the table where {name!r} is",
                                file=scene.source_file, field="target.object")
    centroids = np.array([o.mean(axis=0) for o in seg.objects])
    gap = np.linalg.norm(centroids[:, :2] - np.asarray(true.position[:2]), axis=1)
    k = int(np.argmin(gap))
    if gap[k] > MATCH_M:
        raise PlannerInputError(f"no segment of the camera's lies within {MATCH_M * 100:.0f} cm of "
                                f"{name!r} (nearest {gap[k] * 100:.1f} cm)", file=scene.source_file,
                                field="target.object")
    raw = cloud.in_root()
    height = raw @ seg.plane[:3] + seg.plane[3]
    near, _ = cKDTree(seg.objects[k]).query(raw, distance_upper_bound=scene.perception.voxel)
    points = raw[np.isfinite(near) & (height > 0.012)]
    fitted = fit_primitive(points, seg.plane, name) | {"mass": true.mass, "friction": true.friction}
    obstacles = [fitted if o.name == name else o.model_dump(mode="json", exclude_none=True)
                 for o in scene.obstacles]
    raw_scene = scene.model_dump(mode="json", exclude_none=True) | {"obstacles": obstacles}
    perceived = Scene.from_dict(raw_scene, source=scene.source)
    error = float(np.linalg.norm(np.asarray(fitted["position"]) - np.asarray(true.position)))
    report = {"fitted": fitted, "true_type": true.type, "points": int(len(points)),
              "centre_error_m": round(error, 5),
              "render_s": round(seen_report["render_s"], 4),
              "perceive_s": round(seen_report["perceive_s"], 4),
              "total_s": round(time.perf_counter() - t0, 4)}
    return perceived, report, points
