"""Grasps of a scene's object (`target.object`): candidate hand poses, their analytic score,
and the reach scene that plans one.

A candidate is a grasp from above: the mk3 hand (`sim.hand`) comes down along its approach
direction a (unit, root frame: straight down, or tilted towards the robot or sideways),
palm first, until its grasp centre (`hand.GRASP_FRAME_XYZ`, between the closed fingers and
the thumb) is `GRASP_DEPTH` below the object's top; the fingers and the thumb then close
across the object from opposite sides. The roll about a is left to the planner, so a
candidate's width is the object's smallest horizontal extent (a cylinder's or sphere's
diameter; a box's graspable width is only certain when it is its smaller side and the
other is below the hand's span, which the score prices).

The analytic score (the baseline the learned scorer is compared with) multiplies the
width's fit to the hand's opening (best at `BEST_WIDTH`, zero beyond `MAX_WIDTH`), the
alignment of the contact normals (1 for a cylinder's or sphere's antipodal points, lower for
a box whose long side may be the one closed on) and the approach's tilt from the vertical.
Frames: root frame; metres, radians.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.robot.hand import GRASP_FRAME_NAME, GRASP_FRAME_XYZ, MOUNT_PARENT, PALM_NORMAL

if TYPE_CHECKING:
    from factorgraph_planner.planning.problem import PlanResult, TrajectoryProblem
from factorgraph_planner.scene import BoxObstacle, CylinderObstacle, FrameSpec, Scene, SphereObstacle

GRASP_DEPTH = 0.024  # m: the grasp centre below the object's top (the palm 5 mm above it)
PREGRASP_DISTANCE = 0.06  # m back along the approach: where the reach ends
APPROACH_DURATION = 1.5  # s
BEST_WIDTH = 0.045  # m: the width the hand's fingers and thumb close on best
MAX_WIDTH = 0.065  # m: wider objects slip out of the top grasp (measured: radius 3.5 cm falls)
HAND_SPAN = 0.08  # m: a box's long side beyond this cannot be closed on from above
TILTS_DEG = (0.0, 20.0)  # the approach's tilts from straight down
AZIMUTHS = 4  # tilted approaches, evenly round the vertical


@dataclass(frozen=True)
class GraspCandidate:
    """A grasp of `object`: the grasp centre `position` (root frame, m), the unit `approach`
    direction the hand moves in at the end (root frame), the `width` it closes on (m) and
    its analytic `score` in [0, 1]."""

    object: str
    position: np.ndarray
    approach: np.ndarray
    width: float
    score: float

    def describe(self) -> dict:
        """JSON-ready: position, approach, tilt (degrees), width, score."""
        tilt = float(np.degrees(np.arccos(np.clip(-self.approach[2], -1.0, 1.0))))
        return {"object": self.object, "position": np.round(self.position, 5).tolist(),
                "approach": np.round(self.approach, 5).tolist(), "tilt_deg": round(tilt, 2),
                "width_m": round(self.width, 5), "score": round(self.score, 5)}


def _top_and_width(obj) -> tuple[np.ndarray, float, float, float]:
    """The object's top centre (root frame), its smallest and largest horizontal extent
    (m) and its height (m), for an upright box or cylinder or a sphere."""
    c = np.asarray(obj.position, float)
    R = Rotation.from_euler("xyz", obj.rpy).as_matrix()
    if isinstance(obj, SphereObstacle):
        return c + [0, 0, obj.radius], 2 * obj.radius, 2 * obj.radius, 2 * obj.radius
    if isinstance(obj, CylinderObstacle):
        if abs(R[2, 2]) < np.cos(np.radians(10)):
            raise PlannerInputError(f"{obj.name!r} lies on its side: only upright cylinders are grasped",
                                    field="target.object")
        return c + [0, 0, obj.length / 2], 2 * obj.radius, 2 * obj.radius, obj.length
    if isinstance(obj, BoxObstacle):
        up = int(np.argmax(np.abs(R[2])))
        if abs(R[2, up]) < np.cos(np.radians(10)):
            raise PlannerInputError(f"{obj.name!r} is tilted: only boxes standing on a face are grasped",
                                    field="target.object")
        sides = [obj.size[i] for i in range(3) if i != up]
        return c + [0, 0, obj.size[up] / 2], min(sides), max(sides), obj.size[up]
    raise PlannerInputError(f"{obj.name!r} is a {obj.type}: only boxes, cylinders and spheres are grasped",
                            field="target.object")


def analytic_score(width: float, long_side: float, tilt: float) -> float:
    """The baseline's score in [0, 1] of a top grasp closing on `width` (m) of an object
    whose other horizontal side is `long_side` (m), approached `tilt` (rad) from vertical."""
    if width >= MAX_WIDTH:
        return 0.0
    fit = float(np.exp(-(((width - BEST_WIDTH) / 0.02) ** 2)))
    # a box may be closed on across its long side (the roll is free): fails if beyond the span
    alignment = 1.0 if long_side <= width + 1e-9 else (0.5 if long_side < HAND_SPAN else 0.25)
    return fit * alignment * float(np.cos(tilt))


def grasp_candidates(scene: Scene, robot_base: np.ndarray | None = None) -> list[GraspCandidate]:
    """The analytic top-grasp candidates of the scene's `target.object` from its known
    geometry, best score first: straight down and tilted by `TILTS_DEG` at `AZIMUTHS`
    azimuths (the first towards `robot_base`, default the root frame's origin)."""
    name = scene.target.object
    if name is None:
        raise PlannerInputError("the scene names no object to grasp", file=scene.source_file,
                                field="target.object")
    scene.check_grasp_object()
    obj = next(o for o in scene.obstacles if o.name == name)
    top, width, long_side, height = _top_and_width(obj)
    depth = min(GRASP_DEPTH, 0.5 * height)
    base = np.zeros(3) if robot_base is None else np.asarray(robot_base, float)
    towards = base[:2] - top[:2]
    azimuth0 = float(np.arctan2(towards[1], towards[0]))
    out = []
    for tilt_deg in TILTS_DEG:
        tilt = np.radians(tilt_deg)
        for k in range(AZIMUTHS if tilt_deg else 1):
            az = azimuth0 + 2 * np.pi * k / AZIMUTHS
            # the hand moves down and away from the azimuth's side: it comes from there
            approach = np.array([-np.sin(tilt) * np.cos(az), -np.sin(tilt) * np.sin(az), -np.cos(tilt)])
            centre = top - depth * np.array([0.0, 0.0, 1.0])
            out.append(GraspCandidate(name, centre, approach, width, analytic_score(width, long_side, tilt)))
    return sorted(out, key=lambda g: -g.score)


def grasp_scene(scene: Scene, grasp: GraspCandidate) -> Scene:
    """The reach scene of one grasp: the end effector the hand's grasp centre (the frame
    `hand.GRASP_FRAME_NAME`, added to the robot), its approach axis the palm's normal, the
    target the grasp centre with the candidate's approach (`PREGRASP_DISTANCE` back along it,
    `APPROACH_DURATION` long) and the object named, so that the check lets the hand touch
    it in the approach segment."""
    robot = scene.robot
    frames = dict(robot.frames)
    frames[GRASP_FRAME_NAME] = FrameSpec(parent=MOUNT_PARENT, position=GRASP_FRAME_XYZ)
    robot = robot.model_copy(update={"frames": frames, "end_effector": GRASP_FRAME_NAME,
                                     "approach_axis": PALM_NORMAL, "hand": "mk3"})
    target = scene.target.model_copy(update={
        "position": tuple(float(x) for x in grasp.position), "object": grasp.object,
        "approach": tuple(float(x) for x in grasp.approach), "approach_distance": PREGRASP_DISTANCE,
        "approach_duration": APPROACH_DURATION})
    return scene.model_copy(update={"robot": robot, "target": target})


_ROBOTS: dict[str, tuple] = {}  # robot spec (JSON) -> (Robot, BodySpheres), see `_grasp_robot`


def _grasp_robot(spec_json: str, scene: Scene):
    """The robot (with the hand and its grasp frame) and body spheres of a grasp scene,
    kept per robot spec (`spec_json`; the last two): the scenes of a session share one, and
    so its meshes' BVHs, which the exact check builds on first use (0.4 s with the hand)."""
    from factorgraph_planner.robot.model import Robot
    from factorgraph_planner.robot.spheres import fit_body_spheres

    if spec_json not in _ROBOTS:
        robot = Robot.from_spec(scene.robot, scene.source)
        while len(_ROBOTS) >= 2:
            _ROBOTS.pop(next(iter(_ROBOTS)))
        _ROBOTS[spec_json] = (robot, fit_body_spheres(robot))
    return _ROBOTS[spec_json]


@dataclass
class GraspPlan:
    """The chosen grasp and its verified reach (`result`, a `PlanResult` of `problem`, a
    `TrajectoryProblem` of the grasp's scene `scene`), how many candidates were planned
    before it (`tried`, it included), each tried candidate's verdict, and the time spent
    choosing and planning (s). `grasp` is None when no candidate verified. `candidates` are
    all the object's, scored or not (what the grasp picture draws)."""

    grasp: GraspCandidate | None
    scene: Scene | None
    problem: TrajectoryProblem | None
    result: PlanResult | None
    tried: int
    verdicts: list[dict]
    selection_time_s: float
    candidates: list[GraspCandidate]

    def reason(self) -> str | None:
        """Why no grasp was chosen (None when one was): no candidate fits the hand, or each
        planned candidate's reason."""
        if self.grasp is not None:
            return None
        if not self.verdicts:
            return "no candidate fits the hand"
        reasons = "; ".join(str(v["reason"]) for v in self.verdicts)
        return f"no grasp verified ({self.tried} planned): {reasons}"


def plan_grasp(scene: Scene, max_candidates: int = 5,
               progress: Callable[[str], None] | None = None) -> GraspPlan:
    """Plan the scene's grasp (`target.object`): its candidates best score first
    (`grasp_candidates`), each planned (`TrajectoryProblem` of `grasp_scene`: reach,
    approach, exact check) until one verifies, at most `max_candidates`. The candidates
    share one robot (with the hand and its grasp frame) and one exact world."""
    from factorgraph_planner.geometry.world import World
    from factorgraph_planner.planning.problem import TrajectoryProblem

    t0 = time.perf_counter()
    every = grasp_candidates(scene)
    candidates = [g for g in every if g.score > 0][:max_candidates]
    verdicts: list[dict] = []
    if not candidates:
        return GraspPlan(None, None, None, None, 0, verdicts, time.perf_counter() - t0, every)
    first = grasp_scene(scene, candidates[0])
    robot, spheres = _grasp_robot(first.robot.model_dump_json(), first)
    base = World(first, robot)
    for i, grasp in enumerate(candidates):
        gs = grasp_scene(scene, grasp)
        if progress:
            progress(f"candidate {i + 1}/{len(candidates)}: {grasp.describe()['tilt_deg']} deg tilt, "
                     f"score {grasp.score:.2f}")
        problem = TrajectoryProblem.from_scene(gs, robot=robot, world=base.with_scene(gs), spheres=spheres)
        result = problem.solve()
        verdicts.append(grasp.describe() | {"verified": bool(result.success), "reason": result.report.reason})
        if result.success:
            return GraspPlan(grasp, gs, problem, result, i + 1, verdicts, time.perf_counter() - t0, every)
    return GraspPlan(None, None, None, None, len(candidates), verdicts, time.perf_counter() - t0, every)
