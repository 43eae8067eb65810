"""Grasps of a scene's object (`target.object`): candidate hand poses, their analytic score,
and the reach scene that plans one.

A candidate is a grasp from above: the mk3 hand (`sim.hand`) comes down along its approach
direction a (unit, root frame: straight down, or tilted towards the robot or sideways),
palm first, until its grasp centre (`hand.GRASP_FRAME_XYZ`, between the closed fingers and
the thumb) is `GRASP_DEPTH` below the object's top; the fingers and the thumb then close
across the object from opposite sides, along the hand's closing axis (`hand.CLOSING_AXIS`).
For a cylinder or a sphere every roll about a closes on the same width, so the roll is left
to the planner (and, for the neighbours' sake, also named: `ROUND_ROLLS_DEG`); a box's
candidate fixes it (`target.closing`): the hand closes across the
box's narrow side, its long side along the fingers' spread.

The analytic score (the baseline the learned scorer is compared with) multiplies the
width's fit to the hand's opening (best at `BEST_WIDTH`, zero from the shape's
`MAX_WIDTH`), the alignment of the contact normals (1 for the antipodal points of a
cylinder, a sphere or a box closed across its narrow side) and the approach's tilt from the
vertical. Frames: root frame; metres, radians.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.robot.hand import (
    CLOSING_AXIS,
    GRASP_FRAME_NAME,
    GRASP_FRAME_XYZ,
    MOUNT_PARENT,
    PALM_NORMAL,
)

if TYPE_CHECKING:
    from factorgraph_planner.planning.problem import PlanResult, TrajectoryProblem
from factorgraph_planner.scene import BoxObstacle, CylinderObstacle, FrameSpec, Scene, SphereObstacle

GRASP_DEPTH = 0.024  # m: the grasp centre below the object's top (the palm 5 mm above it)
PREGRASP_DISTANCE = 0.06  # m back along the approach: where the reach ends
APPROACH_DURATION = 1.5  # s
BEST_WIDTH = 0.045  # m: the width the hand's fingers and thumb close on best
# m per shape: from this width on the top grasp does not hold (measured: cylinders of 3.5
# cm radius fall, spheres of 4 cm radius are held)
MAX_WIDTH = {"cylinder": 0.065, "box": 0.065, "sphere": 0.085}
# the approach's tilts from straight down, each tilted one at AZIMUTHS azimuths evenly round
# the vertical (among neighbours a steeper tilt from another side may pass where the others
# clash; BENCHMARKS.md, eleventh session)
TILTS_DEG = (0.0, 20.0, 35.0)
AZIMUTHS = 8
MIN_PROBABILITY = 0.2  # the learned scorer's: a candidate less likely to hold is not tried
# why a candidate was not planned (its verdict's "skipped"), and the reason it gives
UNREACHABLE, CLASH, WIDE_ROLL = "pregrasp_unreachable", "approach_clash", "free_roll_too_wide"
UNREACHABLE_PREGRASP = "no collision-free IK solution at the pre-grasp pose"
SIDE_SCORE = 0.8  # a side grasp's score against the same top grasp's
FREE_ROLL_SCORE = 0.5  # a box's grasp from above with the roll free, against one closing across a side
# m of a side grasp's centre above the object's base: the hand's pinky side reaches 3.2 cm below it
SIDE_MIN_HEIGHT = 0.04
BOX_ELEVATIONS_DEG = (0.0, 20.0, 40.0, 60.0, 75.0, 90.0)  # a box's approaches from straight down
SIDE_AZIMUTHS_DEG = (0.0, -30.0, 30.0)  # a cylinder's side approaches, from the robot's direction
# A round object's grasps from above also name these rolls (the closing direction's angle
# from the root's x axis, degrees; the mk3 reaches -45 to 45 straight down), each tried after
# the free roll of the same approach: among neighbours the roll the arm would take may put a
# finger or the thumb into one, and another roll passes between them.
ROUND_ROLLS_DEG = (-40.0, -20.0, 0.0, 20.0, 40.0)


@dataclass(frozen=True)
class GraspCandidate:
    """A grasp of `object`: the grasp centre `position` (root frame, m), the unit `approach`
    direction the hand moves in at the end (root frame), the unit direction the hand closes
    along (`closing`, root frame, either sense; None: any roll about the approach), the
    `width` it closes on (m) and its analytic `score` in [0, 1]."""

    object: str
    position: np.ndarray
    approach: np.ndarray
    width: float
    score: float
    closing: np.ndarray | None = None

    def describe(self) -> dict:
        """JSON-ready: position, approach, tilt (degrees), closing (or None), width, score."""
        tilt = float(np.degrees(np.arccos(np.clip(-self.approach[2], -1.0, 1.0))))
        closing = None if self.closing is None else np.round(self.closing, 5).tolist()
        return {"object": self.object, "position": np.round(self.position, 5).tolist(),
                "approach": np.round(self.approach, 5).tolist(), "tilt_deg": round(tilt, 2),
                "closing": closing, "width_m": round(self.width, 5), "score": round(self.score, 5)}


def shape_of(obj) -> tuple[np.ndarray, float, list[tuple[float, np.ndarray | None]]]:
    """An upright box or cylinder or a sphere: its centre (root frame), height (m) and the
    widths a grasp may close on, each with the horizontal direction it closes along (root
    frame; None for a cylinder or a sphere, whose every horizontal direction is one; a box's
    horizontal sides, narrow first)."""
    c = np.asarray(obj.position, float)
    R = Rotation.from_euler("xyz", obj.rpy).as_matrix()
    if isinstance(obj, SphereObstacle):
        return c, 2 * obj.radius, [(2 * obj.radius, None)]
    if isinstance(obj, CylinderObstacle):
        if abs(R[2, 2]) < np.cos(np.radians(10)):
            raise PlannerInputError(f"{obj.name!r} lies on its side: only upright cylinders are grasped",
                                    field="target.object")
        return c, obj.length, [(2 * obj.radius, None)]
    if isinstance(obj, BoxObstacle):
        up = int(np.argmax(np.abs(R[2])))
        if abs(R[2, up]) < np.cos(np.radians(10)):
            raise PlannerInputError(f"{obj.name!r} is tilted: only boxes standing on a face are grasped",
                                    field="target.object")
        sides = sorted((i for i in range(3) if i != up), key=lambda i: obj.size[i])
        widths = []
        for i in sides:
            across = R[:, i] - R[2, i] * np.array([0.0, 0.0, 1.0])
            widths.append((float(obj.size[i]), across / np.linalg.norm(across)))
        return c, float(obj.size[up]), widths
    raise PlannerInputError(f"{obj.name!r} is a {obj.type}: only boxes, cylinders and spheres are grasped",
                            field="target.object")


def analytic_score(shape: str, width: float, tilt: float) -> float:
    """The baseline's score in [0, 1] of a grasp of a `shape` ("box", "cylinder", "sphere")
    closing across `width` (m) at its antipodal points, its approach `tilt` (rad) from
    straight down: the cosine of the tilt, at least `SIDE_SCORE` (a side grasp's)."""
    if width >= MAX_WIDTH[shape]:
        return 0.0
    fit = float(np.exp(-(((width - BEST_WIDTH) / 0.02) ** 2)))
    return fit * max(float(np.cos(tilt)), SIDE_SCORE)


def _top_candidates(name: str, shape: str, centre: np.ndarray, height: float, width: float,
                    azimuth0: float) -> list[GraspCandidate]:
    """A cylinder's or a sphere's from above (any roll): straight down and tilted by
    `TILTS_DEG` at `AZIMUTHS` azimuths (the first from azimuth0's side), the grasp centre
    `GRASP_DEPTH` below the top."""
    grasp_centre = centre + [0.0, 0.0, height / 2 - min(GRASP_DEPTH, 0.5 * height)]
    out = []
    for tilt_deg in TILTS_DEG:
        tilt = np.radians(tilt_deg)
        for k in range(AZIMUTHS if tilt_deg else 1):
            az = azimuth0 + 2 * np.pi * k / AZIMUTHS
            # the hand moves down and away from the azimuth's side: it comes from there
            approach = np.array([-np.sin(tilt) * np.cos(az), -np.sin(tilt) * np.sin(az), -np.cos(tilt)])
            score = analytic_score(shape, width, tilt)
            out.append(GraspCandidate(name, grasp_centre, approach, width, score))
            if shape != "box":
                out += [GraspCandidate(name, grasp_centre, approach, width, score, closing)
                        for closing in _rolls_across(approach)]
    return out


def _rolls_across(approach: np.ndarray) -> list[np.ndarray]:
    """The closing directions of `ROUND_ROLLS_DEG` (root frame, unit) made perpendicular to
    the unit `approach`."""
    out = []
    for roll in np.radians(ROUND_ROLLS_DEG):
        c = np.array([np.cos(roll), np.sin(roll), 0.0])
        c -= (c @ approach) * approach
        out.append(c / np.linalg.norm(c))
    return out


def _cylinder_side_candidates(name: str, centre: np.ndarray, height: float, width: float,
                              azimuth0: float) -> list[GraspCandidate]:
    """A cylinder's from the side: the hand horizontal from the robot's side and
    `SIDE_AZIMUTHS_DEG` either way of it, closing across the approach (horizontal), the grasp
    centre on the axis `GRASP_DEPTH` below the top; none when that is below
    `SIDE_MIN_HEIGHT` (the hand's side beside the thumb would reach the table)."""
    z = centre[2] + height / 2 - min(GRASP_DEPTH, 0.5 * height)
    if z < centre[2] - height / 2 + SIDE_MIN_HEIGHT:
        return []
    out = []
    for offset in SIDE_AZIMUTHS_DEG:
        az = azimuth0 + np.radians(offset)
        approach = -np.array([np.cos(az), np.sin(az), 0.0])  # away from the robot's side
        out.append(GraspCandidate(name, np.array([centre[0], centre[1], z]), approach, width,
                                  analytic_score("cylinder", width, np.pi / 2),
                                  np.cross(approach, [0.0, 0.0, 1.0])))
    return out


def _box_candidates(name: str, centre: np.ndarray, height: float,
                    widths: list[tuple[float, np.ndarray | None]], azimuth0: float) -> list[GraspCandidate]:
    """A box's, closing across one horizontal side (each narrower than the hand's limit):
    the approach in the vertical plane across the closing, `BOX_ELEVATIONS_DEG` from
    straight down (90: from the side) from the end of the other side facing the robot, and
    up to 60 degrees from the other end. The grasp centre is where the approach line through the box's upper
    point C (on its vertical axis, `GRASP_DEPTH` below the top) enters the box, moved
    `GRASP_DEPTH` in along it (C itself from straight down); a side grasp's C at least
    `SIDE_MIN_HEIGHT` above the base."""
    towards = np.array([np.cos(azimuth0), np.sin(azimuth0), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    depth = min(GRASP_DEPTH, 0.5 * height)
    upper = centre + [0.0, 0.0, height / 2 - depth]
    out = []
    for (width, across), (length, _) in zip(widths, widths[::-1], strict=True):
        along = np.cross(up, across)
        along = along if along @ towards >= 0 else -along  # towards the robot's end
        half = np.array([0.5 * length, 0.5 * height])  # the box in the (along, up) plane
        for side in (1.0, -1.0):  # the hand comes from the robot's end, then from the other
            for elevation_deg in BOX_ELEVATIONS_DEG:
                if side < 0 and (elevation_deg == 0 or elevation_deg > 60):
                    continue  # straight down once; the palm towards the body is out of the arm's reach
                if elevation_deg == 90 and upper[2] < centre[2] - height / 2 + SIDE_MIN_HEIGHT:
                    continue
                e = np.radians(elevation_deg)
                approach = -np.cos(e) * up - side * np.sin(e) * along
                # back from C against the approach to the box's surface, in the plane
                d = -np.array([approach @ along, approach[2]])
                p = np.array([0.0, upper[2] - centre[2]])
                steps = [(half[i] - p[i] * np.sign(d[i])) / abs(d[i]) for i in range(2) if abs(d[i]) > 1e-9]
                back = max(min(steps) - depth, 0.0)
                out.append(GraspCandidate(name, upper - back * approach, approach, width,
                                          analytic_score("box", width, e), across))
    return out


def box_width_along(widths: list[tuple[float, np.ndarray | None]],
                    closing: np.ndarray) -> tuple[float, float]:
    """What a box (`shape_of`'s widths: its horizontal sides and their directions) presents
    to a hand closing along `closing` (root frame): the extent of its footprint along the
    closing's horizontal part (m) and that part's |cos| to the nearest side's direction
    (1: across a face, as `grasp_features` measures the alignment)."""
    d = np.array([closing[0], closing[1], 0.0])
    d /= max(float(np.linalg.norm(d)), 1e-12)
    extent = sum(w * abs(float(d @ a)) for w, a in widths)
    return float(extent), max(abs(float(d @ a)) for _, a in widths)


def realized_roll(grasp: GraspCandidate, widths: list[tuple[float, np.ndarray | None]],
                  closing: np.ndarray, scorer=None, scene: Scene | None = None) -> GraspCandidate:
    """A box's grasp with the roll free (`grasp.closing` None) as the arm takes it: closing
    along `closing` (root frame: the hand's closing axis where the arm puts it), on the width
    the box presents along it (`box_width_along`), scored again: by `scorer` (the learned
    probability of the named roll, on `scene`'s object) or analytically (the width's fit and
    the tilt times the alignment); 0 from the hand's width limit `MAX_WIDTH` on, whatever
    the scorer says (the benchmark's free rolls that closed across 7.9 and 9.9 cm of a box
    slipped out of the hand). The free roll's score assumed the narrow side."""
    closing = np.asarray(closing, float) / np.linalg.norm(closing)
    width, alignment = box_width_along(widths, closing)
    named = replace(grasp, closing=closing, width=width)
    if width >= MAX_WIDTH["box"]:
        return replace(named, score=0.0)
    if scorer is not None:
        return scorer.rank(scene, [named])[0]
    tilt = float(np.arccos(np.clip(-grasp.approach[2], -1.0, 1.0)))
    return replace(named, score=analytic_score("box", width, tilt) * alignment)


def grasp_candidates(scene: Scene, robot_base: np.ndarray | None = None) -> list[GraspCandidate]:
    """The analytic candidates of the scene's `target.object` from its known geometry, best
    score first (`_box_candidates`, or `_top_candidates` and a cylinder's `_cylinder_side_candidates`), the
    azimuths counted from the direction towards `robot_base` (default the root frame's
    origin); among equal scores, the closing nearest the robot's direction first (the left
    hand's fingers point away from the body, a wrist roll the arm reaches best)."""
    name = scene.target.object
    if name is None:
        raise PlannerInputError("the scene names no object to grasp", file=scene.source_file,
                                field="target.object")
    scene.check_grasp_object()
    obj = next(o for o in scene.obstacles if o.name == name)
    centre, height, widths = shape_of(obj)
    base = np.zeros(3) if robot_base is None else np.asarray(robot_base, float)
    towards = base[:2] - centre[:2]
    azimuth0 = float(np.arctan2(towards[1], towards[0]))
    if obj.type == "box":
        out = _box_candidates(name, centre, height, widths, azimuth0)
        # and from above with the roll free, as a cylinder: the arm may reach a roll no
        # candidate names, but may close across the long side or a diagonal
        out += [replace(g, score=FREE_ROLL_SCORE * g.score)
                for g in _top_candidates(name, "box", centre, height, widths[0][0], azimuth0)]
    else:
        out = _top_candidates(name, obj.type, centre, height, widths[0][0], azimuth0)
        if obj.type == "cylinder":
            out += _cylinder_side_candidates(name, centre, height, widths[0][0], azimuth0)
    direction = np.append(towards / max(np.linalg.norm(towards), 1e-9), 0.0)

    def order(g: GraspCandidate) -> tuple[float, bool, float]:
        named = g.closing is not None and obj.type != "box"  # a round object's named roll: after the free one
        return -round(g.score, 9), named, 0.0 if g.closing is None else -abs(float(g.closing @ direction))

    return sorted(out, key=order)


def grasp_scene(scene: Scene, grasp: GraspCandidate) -> Scene:
    """The reach scene of one grasp: the end effector the hand's grasp centre (the frame
    `hand.GRASP_FRAME_NAME`, added to the robot), its approach axis the palm's normal, the
    target the grasp centre with the candidate's approach (`PREGRASP_DISTANCE` back along it,
    `APPROACH_DURATION` long) and closing direction (the roll, for a box) and the object
    named, so that the check lets the hand touch it in the approach segment."""
    robot = scene.robot
    frames = dict(robot.frames)
    frames[GRASP_FRAME_NAME] = FrameSpec(parent=MOUNT_PARENT, position=GRASP_FRAME_XYZ)
    robot = robot.model_copy(update={"frames": frames, "end_effector": GRASP_FRAME_NAME,
                                     "approach_axis": PALM_NORMAL, "closing_axis": CLOSING_AXIS,
                                     "hand": "mk3"})
    target = scene.target.model_copy(update={
        "position": tuple(float(x) for x in grasp.position), "object": grasp.object,
        "approach": tuple(float(x) for x in grasp.approach), "approach_distance": PREGRASP_DISTANCE,
        "approach_duration": APPROACH_DURATION,
        "closing": None if grasp.closing is None else tuple(float(x) for x in grasp.closing)})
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
    before it (`tried`, it included), each candidate's verdict (those the goal IK did not
    reach are not planned: `planned` false), and the time spent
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
            return "no candidate fits the hand (none scored high enough to be tried)"
        skipped = [v for v in self.verdicts if not v["planned"]]
        clashing = sum(v.get("skipped") == CLASH for v in skipped)
        wide = sum(v.get("skipped") == WIDE_ROLL for v in skipped)
        reasons = "; ".join(str(v["reason"]) for v in self.verdicts if v["planned"])
        head = f"no grasp verified ({self.tried} planned"
        if len(skipped) - clashing - wide:
            head += f", {len(skipped) - clashing - wide} not reachable collision-free at their pre-grasp pose"
        if clashing:
            head += f", {clashing} whose approach comes within the clearance of an obstacle"
        if wide:
            head += f", {wide} whose free roll the arm takes closes across a side too wide"
        head += ")"
        if not reasons and clashing:  # none planned: say where the first approach clashed
            reasons = next(str(v["reason"]) for v in skipped if v.get("skipped") == CLASH)
        return head + (f": {reasons}" if reasons else "")


def plan_grasp(scene: Scene, max_candidates: int = 5,
               progress: Callable[[str], None] | None = None, scorer=None, primitive=None,
               demo_weight: float | None = None, seen: Scene | None = None) -> GraspPlan:
    """Plan the scene's grasp (`target.object`): its candidates best score first
    (`grasp_candidates`; with a `scorer`, `learning.grasp_scorer.GraspScorer`, ranked by
    its probability, those below `MIN_PROBABILITY` dropped, instead of the analytic score),
    each whose hand keeps the clearance on its approach line (`ApproachMove.hand_clash`, no
    IK), whose pre-grasp pose the goal IK reaches collision-free
    (`TrajectoryProblem.goal_pose_reachable`) and whose approach from there keeps the
    clearance (`TrajectoryProblem.approach_end_clash`: the arm may come among the
    neighbours too) planned (`TrajectoryProblem` of `grasp_scene`:
    reach, approach, exact check) until one verifies, at most `max_candidates` planned. The
    candidates share one robot (with the hand and its grasp frame) and one exact world. With
    a `primitive` (`learning.imitation.learn_reach_primitive` of human reaches) each reach
    gets its demo prior (`TrajectoryProblem.add_demo_prior`, at `demo_weight`): the reach to
    the pre-grasp point imitates the demonstrations (imitation-based grasping). With `seen`
    (the scene with the object as the camera sees it: `sim.grasp_perception`) the candidates
    and their features are made on that object; the reaches are planned and checked in
    `scene`."""
    from factorgraph_planner.geometry.world import World
    from factorgraph_planner.planning.approach import ApproachMove
    from factorgraph_planner.planning.problem import TrajectoryProblem, describe_clash

    t0 = time.perf_counter()
    shaped = scene if seen is None else seen
    every = grasp_candidates(shaped)
    if scorer is not None:  # the learned probabilities rank them (`learning.grasp_scorer`)
        every = scorer.rank(shaped, every)
        candidates = [g for g in every if g.score >= MIN_PROBABILITY]
    else:
        candidates = [g for g in every if g.score > 0]
    verdicts: list[dict] = []
    if not candidates:
        return GraspPlan(None, None, None, None, 0, verdicts, time.perf_counter() - t0, every)
    first = grasp_scene(scene, candidates[0])
    robot, spheres = _grasp_robot(first.robot.model_dump_json(), first)
    base = World(first, robot)
    shaped_obj = next(o for o in shaped.obstacles if o.name == scene.target.object)
    widths = shape_of(shaped_obj)[2]
    floor = MIN_PROBABILITY if scorer is not None else 1e-9  # what a candidate's score must reach

    def as_taken(grasp: GraspCandidate, q: np.ndarray) -> GraspCandidate:
        """A box's free-roll grasp with the roll the arm takes at configuration q."""
        closing = robot.frame_placement(q).rotation @ np.asarray(CLOSING_AXIS, float)
        return realized_roll(grasp, widths, closing, scorer, shaped)

    clearance = scene.planning.clearance
    hand_world = base.ignoring(scene.target.object, base.rigid_with(robot.end_effector))  # as the check's
    planned = 0
    for i, grasp in enumerate(candidates):
        if planned >= max_candidates:
            break
        gs = grasp_scene(scene, grasp)
        # the hand alone on its approach line first (no IK, no problem built), then the
        # arm's pre-grasp pose and its approach from there
        alone = ApproachMove.of(gs).hand_clash(hand_world, robot.end_effector, clearance)
        clash = None if alone is None else describe_clash(*alone, clearance)
        if clash is None:
            problem = TrajectoryProblem.from_scene(gs, robot=robot, world=base.with_scene(gs),
                                                   spheres=spheres)
            if primitive is not None:
                problem.add_demo_prior(primitive, weight=demo_weight)
            if not problem.goal_pose_reachable():
                verdicts.append(grasp.describe() | {"verified": False, "planned": False,
                                                    "skipped": UNREACHABLE, "reason": UNREACHABLE_PREGRASP})
                continue
            clash = problem.approach_end_clash()
            if clash is None and grasp.closing is None and shaped_obj.type == "box":
                # the roll the arm takes at the pre-grasp pose decides the side it closes across
                taken = as_taken(grasp, problem.goal_configuration()[0])
                if taken.score < floor:
                    verdicts.append(grasp.describe() | {
                        "verified": False, "planned": False, "skipped": WIDE_ROLL,
                        "reason": f"the arm's roll closes across {taken.width * 100:.1f} cm of the box "
                                  f"(score {taken.score:.2f})"})
                    continue
        if clash:
            verdicts.append(grasp.describe() | {"verified": False, "planned": False, "skipped": CLASH,
                                                "reason": f"the approach clashes: {clash}"})
            continue
        planned += 1
        if progress:
            progress(f"candidate {i + 1}/{len(candidates)}: {grasp.describe()['tilt_deg']} deg tilt, "
                     f"score {grasp.score:.2f}")
        result = problem.solve()
        verified, reason = bool(result.success), result.report.reason
        if grasp.closing is None and shaped_obj.type == "box" and result.trajectory is not None:
            taken = as_taken(grasp, result.trajectory.q[-1])  # the roll the plan ends in
            if verified and taken.score < floor:
                verified = False
                reason = (f"the plan's roll closes across {taken.width * 100:.1f} cm of the box "
                          f"(score {taken.score:.2f})")
            grasp = taken
        verdicts.append(grasp.describe() | {"verified": verified, "planned": True, "reason": reason})
        if verified:
            return GraspPlan(grasp, gs, problem, result, planned, verdicts, time.perf_counter() - t0, every)
    return GraspPlan(None, None, None, None, planned, verdicts, time.perf_counter() - t0, every)
