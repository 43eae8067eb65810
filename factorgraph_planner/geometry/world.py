"""The exact world: scene obstacles and the robot's link meshes in python-fcl.

`distance(q)` gives the smallest robot-obstacle distance with the pair attaining it;
`check(t, q)` verifies a dense trajectory: clearance at every step (and between steps where
the motion is large), self-collision of the moving links with the rest of the body, joint
and velocity limits, the start, and the final end-effector error. A plan is successful
only when this check says so; the sphere model of the factors only guides the optimizer.
Frames: the robot's root frame; units metres, radians, seconds.
"""

from __future__ import annotations

import bisect
import copy
import dataclasses
import hashlib
import json
import weakref
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING, NamedTuple

import fcl
import numpy as np

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.geometry.check_kernels import overlapping_pairs, relative_motion, slabs_meet
from factorgraph_planner.geometry.distance_field import FieldUnion, Primitive, PrimitiveField, rpy_matrix
from factorgraph_planner.geometry.grid_field import ConvexPolytope
from factorgraph_planner.geometry.perceived import PerceivedModels
from factorgraph_planner.outputs import write_json
from factorgraph_planner.paths import cache_file
from factorgraph_planner.robot import kinematics_kernels
from factorgraph_planner.robot.dynamics import RobotDynamics
from factorgraph_planner.robot.kinematics import BatchedKinematics
from factorgraph_planner.robot.kinodynamic import KinodynamicReport, check_kinodynamics
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.scene import (
    BoxObstacle,
    CylinderObstacle,
    MeshObstacle,
    PerceptionSpec,
    PointCloudObstacle,
    Scene,
    SphereObstacle,
)

if TYPE_CHECKING:  # a mesh obstacle's file is read with trimesh, imported then
    import trimesh

    from factorgraph_planner.robot.link_geometry import LinkGeometry


def _bvh(mesh: trimesh.Trimesh | LinkGeometry) -> fcl.BVHModel:
    """An fcl BVH of a mesh's triangles (anything with `vertices` and `faces`)."""
    model = fcl.BVHModel()
    model.beginModel(len(mesh.vertices), len(mesh.faces))
    model.addSubModel(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, int))
    model.endModel()
    return model


def _convex_hull(vertices: np.ndarray, faces: np.ndarray) -> fcl.Convex:
    """A convex hull (vertices, triangles) as an fcl shape (GJK: far cheaper to query than
    the mesh)."""
    flat = np.hstack([np.full((len(faces), 1), 3), faces]).ravel()
    return fcl.Convex(np.asarray(vertices, float), len(faces), flat)


SLABS = 4  # spheres per link in the check's second bound (`slab_spheres`)


def slab_spheres(vertices: np.ndarray, faces: np.ndarray,
                 count: int = SLABS) -> tuple[np.ndarray, np.ndarray]:
    """Spheres (centres (count, 3), radii (count,), the hull's frame, m) whose union contains
    the convex hull (vertices, triangles): the hull cut into `count` slabs of equal width
    across its principal axis, each slab's piece in the sphere round its corners (the
    hull's vertices in the slab and its edges' crossings of the slab's two planes, which
    span that piece). For a long link they are far tighter than its one bounding sphere."""
    v = np.asarray(vertices, float)
    axis = np.linalg.svd(v - v.mean(axis=0), full_matrices=False)[2][0]
    t = v @ axis
    faces = np.asarray(faces, np.int64)
    edges = np.vstack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    ta, tb = t[edges[:, 0]], t[edges[:, 1]]
    cuts = np.linspace(t.min(), t.max(), count + 1)
    centres, radii = np.zeros((count, 3)), np.zeros(count)
    for s in range(count):
        lo, hi = cuts[s], cuts[s + 1]
        corners = [v[(t >= lo) & (t <= hi)]]
        for c in (lo, hi):
            cross = (np.minimum(ta, tb) < c) & (np.maximum(ta, tb) > c)
            a, b = v[edges[cross, 0]], v[edges[cross, 1]]
            f = ((c - ta[cross]) / (tb[cross] - ta[cross]))[:, None]
            corners.append(a + f * (b - a))
        pts = np.vstack(corners)
        centres[s] = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        radii[s] = np.linalg.norm(pts - centres[s], axis=1).max() + 1e-9
    return centres, radii


class LinkShapes:
    """The fcl shapes of `robot.links`, in each link's joint frame: the convex hulls, built
    at once, and the meshes' BVHs, each built the first time a query needs it (a link that
    never comes near an obstacle or another link never needs its mesh; building all of the
    iCub's takes a second); the spheres covering each hull (`slab_spheres`, (L, SLABS, 3) and
    (L, SLABS))."""

    def __init__(self, robot: Robot):
        self.links = robot.links
        self.hulls = [_convex_hull(lk.hull_vertices, lk.hull_faces) for lk in self.links]
        self._meshes: list[fcl.BVHModel | None] = [None] * len(self.links)
        slabs = [slab_spheres(lk.hull_vertices, lk.hull_faces) for lk in self.links]
        self.slab_centres = np.array([c for c, _ in slabs])
        self.slab_radii = np.array([r for _, r in slabs])

    def mesh(self, i: int) -> fcl.BVHModel:
        """Link i's mesh as an fcl BVH."""
        if self._meshes[i] is None:
            self._meshes[i] = _bvh(self.links[i])
        return self._meshes[i]


_LINK_SHAPES: weakref.WeakKeyDictionary[Robot, LinkShapes] = weakref.WeakKeyDictionary()


def link_shapes(robot: Robot) -> LinkShapes:
    """The robot's `LinkShapes`, one per robot, shared by every World of it (a shape never
    changes); each World places its own CollisionObjects of them."""
    if robot not in _LINK_SHAPES:
        _LINK_SHAPES[robot] = LinkShapes(robot)
    return _LINK_SHAPES[robot]


# m beyond the clearance: the pairs whose bound the slab spheres tighten (those a check may
# need to settle: below the clearance, or near the smallest distance it reports)
SLAB_REACH = 0.03
HULL_TOLERANCE_M = 1e-5  # GJK's convergence slack: a hull distance minus this is a lower bound


def _hull_lower_bound(hull: fcl.CollisionObject, other: fcl.CollisionObject) -> float:
    """A lower bound (m) on the distance between a convex hull and another placed object
    (non-positive when they touch): GJK's distance less its convergence slack."""
    return float(fcl.distance(hull, other, fcl.DistanceRequest(), fcl.DistanceResult())) - HULL_TOLERANCE_M


def _ascending(values: np.ndarray, cut: float, limit: Callable[[], float]) -> Iterator[int]:
    """The indices of `values` in ascending order as far as a loop that stops at its first
    value >= max(cut, limit()) reads them: those below `cut` first, then, when the loop gets
    there, those in [cut, limit()) (limit() read then; it only decreases), without sorting
    the many values above both."""
    below = np.flatnonzero(values < cut)
    yield from below[np.argsort(values[below], kind="stable")].tolist()
    rest = np.flatnonzero((values >= cut) & (values < limit()))
    yield from rest[np.argsort(values[rest], kind="stable")].tolist()


_PAIRS_VERSION = 1  # of the cached link-pair classification (`World._self_collision_pairs`)
EXACT_RUN = 3  # self-collision: configurations tested on the meshes after the hulls overlap


@dataclass
class ObstacleModel:
    """One obstacle: exact fcl geometry, its primitive for the factors, a bounding sphere, and
    the covariance (3, 3) of its position in m^2, root frame, where it is uncertain (a scene
    obstacle's `position_std`, a perceived one's from its points and the sensor's noise)."""

    name: str
    obj: fcl.CollisionObject
    primitive: Primitive
    centre: np.ndarray
    radius: float
    position_cov: np.ndarray | None = None


def perceived_obstacle_models(models: PerceivedModels) -> list[ObstacleModel]:
    """fcl meshes and half-space bodies of perceived obstacles (root frame)."""
    covs = models.position_covs or [None] * len(models.names)
    return [mesh_obstacle_model(name, mesh, cov)
            for name, mesh, cov in zip(models.names, models.meshes, covs)]


def mesh_obstacle_model(name: str, mesh: trimesh.Trimesh, position_cov: np.ndarray | None = None
                        ) -> ObstacleModel:
    """The model of a closed convex mesh (root frame): its BVH, its half-spaces, its bounding
    sphere."""
    sphere = mesh.bounding_sphere.primitive
    obj = fcl.CollisionObject(_bvh(mesh), fcl.Transform())
    return ObstacleModel(name, obj, ConvexPolytope.from_mesh(name, mesh), sphere.center, sphere.radius,
                         position_cov)


def obstacle_field(obstacles: list[ObstacleModel], perceived: list[PerceivedModels]) -> FieldUnion:
    """The factors' distance field: analytic primitives plus the perceived obstacles' SDFs."""
    analytic = [o.primitive for o in obstacles if isinstance(o.primitive, Primitive)]
    return FieldUnion([PrimitiveField(analytic) if analytic else None, *(m.sdf for m in perceived)])


def obstacle_model(obs) -> ObstacleModel:
    """fcl geometry and factor primitive of one scene obstacle (root frame); point-cloud
    obstacles go through `perceived_obstacle_models`."""
    R = rpy_matrix(obs.rpy)
    p = np.asarray(obs.position, float)
    if isinstance(obs, BoxObstacle):
        half = np.asarray(obs.size) / 2
        geom = fcl.Box(*obs.size)
        prim = Primitive(obs.name, "box", R, p, half)
        radius = float(np.linalg.norm(half))
    elif isinstance(obs, SphereObstacle):
        geom = fcl.Sphere(obs.radius)
        prim = Primitive(obs.name, "sphere", R, p, np.full(3, obs.radius))
        radius = obs.radius
    elif isinstance(obs, CylinderObstacle):
        geom = fcl.Cylinder(obs.radius, obs.length)
        prim = Primitive(obs.name, "cylinder", R, p, np.array([obs.radius, obs.radius, obs.length / 2]))
        radius = float(np.hypot(obs.radius, obs.length / 2))
    elif isinstance(obs, MeshObstacle):
        mesh = _read_mesh(obs.file)
        mesh.apply_scale(obs.scale if isinstance(obs.scale, float) else np.asarray(obs.scale))
        geom = _bvh(mesh)
        obb = mesh.bounding_box_oriented
        oR, op = obb.primitive.transform[:3, :3], obb.primitive.transform[:3, 3]
        prim = Primitive(obs.name, "box", R @ oR, p + R @ op, np.asarray(obb.primitive.extents) / 2)
        radius = float(np.linalg.norm(obb.primitive.extents) / 2)
        p = p + R @ op
    else:  # pragma: no cover - the scene schema admits no other type
        raise PlannerInputError(f"unsupported obstacle type {type(obs).__name__}")
    if isinstance(obs, MeshObstacle):
        obj = fcl.CollisionObject(geom, fcl.Transform(R, np.asarray(obs.position, float)))
    else:
        obj = fcl.CollisionObject(geom, fcl.Transform(R, p))
    std = getattr(obs, "position_std", None)
    return ObstacleModel(obs.name, obj, prim, p, radius, None if std is None else np.diag(np.square(std)))


def _read_mesh(path) -> trimesh.Trimesh:
    """A mesh obstacle's triangles, or an input error saying why the file gives none."""
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many kinds on a file that is not a mesh
        raise PlannerInputError(f"not a mesh trimesh can read ({type(exc).__name__}: {exc})",
                                file=str(path)) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise PlannerInputError("the mesh has no triangles", file=str(path))
    if not np.isfinite(mesh.vertices).all():
        raise PlannerInputError("the mesh has non-finite vertices", file=str(path))
    return mesh


class Failure(StrEnum):
    """What a check found wrong, a code beside each sentence (`Finding`): for code that
    decides on a failure without reading sentences."""

    NON_FINITE = "non_finite"
    CLEARANCE = "clearance"
    SELF_COLLISION = "self_collision"
    JOINT_LIMIT = "joint_limit"
    VELOCITY_LIMIT = "velocity_limit"
    ACCELERATION_LIMIT = "acceleration_limit"
    TORQUE_LIMIT = "torque_limit"
    START = "start"
    TARGET = "target"
    SOLVER = "solver"  # the optimizer gave up (the replanner's iSAM2 could not eliminate)


class Finding(NamedTuple):
    """One thing a check found wrong: its code and its sentence."""

    failure: Failure
    reason: str


@dataclass
class CheckReport:
    """The exact verification of a trajectory. `success` only if every check passed;
    `findings` are what failed, each a code and a sentence (`failures`, `reasons`)."""

    success: bool
    min_clearance_m: float
    min_clearance_pair: tuple[str, str]
    min_clearance_step: int
    colliding_steps: int
    colliding_obstacles: list[str]
    self_collision_steps: int
    self_collision_pairs: list[tuple[str, str]]
    final_position_error_m: float
    max_joint_velocity: float
    joint_limit_violation_rad: float
    velocity_limit_ratio: float
    checked_configurations: int
    extra: dict = field(default_factory=dict)
    # degrees between the end effector's approach axis and `target.approach` at the end
    # (None: the scene asks for no approach)
    final_approach_error_deg: float | None = None
    # the approach segment (`target.approach_distance`; None without one): the hand's largest
    # distance from the straight line pre-grasp -> target over the segment's time (m), its
    # distance from the pre-grasp point when the segment begins (m)
    approach_line_error_m: float | None = None
    pregrasp_error_m: float | None = None
    kinodynamics: KinodynamicReport | None = None  # accelerations and torques (None: not checked)
    findings: list[Finding] = field(default_factory=list)

    @property
    def reasons(self) -> list[str]:
        """What failed, in words, one sentence per finding."""
        return [f.reason for f in self.findings]

    @property
    def failures(self) -> list[Failure]:
        """What failed, as codes, one per finding."""
        return [f.failure for f in self.findings]

    def add(self, failure: Failure, reason: str, first: bool = False) -> None:
        """Record a failure found after the check (at the front with `first`)."""
        self.findings.insert(0 if first else len(self.findings), Finding(failure, reason))
        self.success = False

    def as_dict(self) -> dict:
        """JSON-ready dict."""
        return {
            "success": self.success,
            "reason": "; ".join(self.reasons) if self.reasons else None,
            "min_clearance_m": self.min_clearance_m,
            "min_clearance_pair": list(self.min_clearance_pair),
            "min_clearance_step": self.min_clearance_step,
            "colliding_steps": self.colliding_steps,
            "colliding_obstacles": self.colliding_obstacles,
            "self_collision_steps": self.self_collision_steps,
            "self_collision_pairs": [list(p) for p in self.self_collision_pairs],
            "final_position_error_m": self.final_position_error_m,
            "final_approach_error_deg": self.final_approach_error_deg,
            "approach_line_error_m": self.approach_line_error_m,
            "pregrasp_error_m": self.pregrasp_error_m,
            "max_joint_velocity": self.max_joint_velocity,
            "joint_limit_violation_rad": self.joint_limit_violation_rad,
            "velocity_limit_ratio": self.velocity_limit_ratio,
            "checked_configurations": self.checked_configurations,
            "failures": [f.value for f in self.failures],
        } | (self.kinodynamics.as_dict() if self.kinodynamics else {})


START_TOLERANCE_RAD = 1e-4  # how far the trajectory's first configuration may be from the start


@dataclass
class ObstacleContacts:
    """What a check found between links and obstacles: the smallest distance (m), its
    (link, obstacle) pair and trajectory step, and the steps and obstacles closer than the
    clearance."""

    min_d: float = float("inf")
    min_pair: tuple[str, str] = ("", "")
    min_step: int = -1
    colliding: set[int] = field(default_factory=set)
    colliding_obs: set[str] = field(default_factory=set)


ObstaclePerceiver = Callable[[PointCloudObstacle, PerceptionSpec, "World", np.ndarray], object]
"""Models a scene's point-cloud obstacle (its `PerceptionSpec`), with the robot's own points
removed at the given configuration; returns an object whose `models` are
`PerceivedModels`. `perception.pipeline.perceive_obstacle` is the package's."""


class World:
    """Exact geometry of a scene for one robot, in python-fcl, plus the factors' SDF.

    Point-cloud obstacles need `perceive` (the perception layer above this one models them;
    `perception.pipeline.scene_world` builds a World with it)."""

    def __init__(self, scene: Scene, robot: Robot, perceive: ObstaclePerceiver | None = None):
        self.scene = scene
        self.robot = robot
        self.perceive = perceive
        self.kin = BatchedKinematics(robot)
        self.dynamics = RobotDynamics(robot)
        self.links = robot.links
        self._shapes = link_shapes(robot)
        self._link_objects: list[fcl.CollisionObject | None] = [None] * len(self.links)  # made when needed
        # each link's convex hull contains its mesh: its distance to an obstacle bounds the
        # mesh's from below, and most exact queries of a check can be skipped on it
        self._hull_objects = [fcl.CollisionObject(h) for h in self._shapes.hulls]
        self._link_joint = np.array([lk.joint_id for lk in self.links], np.int64)
        self._ignored: dict[str, np.ndarray] = {}  # obstacle name -> links it may touch (`ignoring`)
        # bounding sphere of each link in its joint frame
        self._link_centre = np.array([lk.centre for lk in self.links], float)
        self._link_radius = np.array([lk.radius for lk in self.links])
        self.moving = np.where(self._link_joint > 0)[0]
        self.self_pairs, self.excluded_pairs = self._self_collision_pairs()
        # the self-collision prefilter's inputs, contiguous as its compiled loop takes them
        self._pair_a, self._pair_b = (np.ascontiguousarray(self.self_pairs[:, j], np.int64) for j in (0, 1))
        self._pair_reach = self._link_radius[self._pair_a] + self._link_radius[self._pair_b]
        self._set_obstacles(scene)

    def _set_obstacles(self, scene: Scene) -> None:
        """Build the exact obstacle models and the factors' field of `scene`; point-cloud
        obstacles are perceived (`perceive`) with the robot at the scene's start configuration."""
        # the models of the world this one was copied from (`with_scene`), by obstacle spec:
        # an obstacle that did not change keeps its model (they are never moved)
        known = getattr(self, "_models_by_spec", [])
        self._models_by_spec: list[tuple[object, ObstacleModel]] = []
        self.obstacles, self.perceptions = [], []
        for i, obs in enumerate(scene.obstacles):
            try:
                self._model_obstacle(obs, scene, known)
            except PlannerInputError as exc:
                raise exc.located(scene.source_file, f"obstacles.{i}") from None
        self.field = obstacle_field(self.obstacles, [p.models for p in self.perceptions])

    def _model_obstacle(self, obs, scene: Scene, known: list[tuple[object, ObstacleModel]]) -> None:
        """Add one obstacle's models: perceived from a point cloud, the model of the world this
        one was copied from when the spec is the same, else built from the spec."""
        if isinstance(obs, PointCloudObstacle):
            if self.perceive is None:
                raise PlannerInputError(
                    f"obstacle {obs.name!r} is a point cloud, and this World has no perception to "
                    "model it: build it with factorgraph_planner.perception.pipeline.scene_world"
                )
            seen = self.perceive(obs, scene.perception, self, np.asarray(scene.robot.start))
            self.perceptions.append(seen)
            self.obstacles.extend(perceived_obstacle_models(seen.models))
            return
        model = next((m for spec, m in known if spec == obs), None)
        if model is None:
            model = obstacle_model(obs)
        self._models_by_spec.append((obs, model))
        self.obstacles.append(model)

    # --- placement of links --------------------------------------------------------------
    def _joint_frames(self, Q: np.ndarray):
        return self.kin.joint_frames(np.atleast_2d(Q))

    def _link_object(self, i: int, R: np.ndarray, p: np.ndarray, hull: bool = False) -> fcl.CollisionObject:
        """Link i's fcl object (its mesh, or with `hull` its convex hull) placed at the joint
        frames (R, p) of one configuration."""
        j = self._link_joint[i]
        if hull:
            obj = self._hull_objects[i]
        else:
            obj = self._link_objects[i]
            if obj is None:
                obj = self._link_objects[i] = fcl.CollisionObject(self._shapes.mesh(i))
        obj.setTransform(fcl.Transform(R[j], p[j]))
        return obj

    def _self_collision_pairs(self) -> tuple[np.ndarray, list[tuple[str, str]]]:
        """`_classify_link_pairs`, kept on disk for this robot's link geometry and start (a
        few of its queries need the meshes' BVHs, half a second for the iCub, at each start
        of a command otherwise)."""
        geometry = hashlib.sha1()
        for lk in self.links:
            geometry.update(np.ascontiguousarray(lk.hull_vertices).tobytes() + lk.centre.tobytes())
        path = cache_file("linkpairs", [_PAIRS_VERSION, self.robot.fingerprint, geometry.hexdigest(),
                                        np.round(self.scene.robot.start, 9).tolist()], ".json")
        try:
            raw = json.loads(path.read_text())
            return np.array(raw["pairs"], int).reshape(-1, 2), [tuple(p) for p in raw["excluded"]]
        except (OSError, ValueError, KeyError, TypeError):
            pass
        pairs, excluded = self._classify_link_pairs()
        try:
            write_json(path, {"pairs": pairs.tolist(), "excluded": excluded})
        except OSError:
            pass  # an unwritable cache only costs the next start its time
        return pairs, excluded

    def _classify_link_pairs(self) -> tuple[np.ndarray, list[tuple[str, str]]]:
        """Pairs (moving link, other link) whose relative pose depends on the planned joints.

        Excluded (and listed in `excluded_pairs`): links at most two joints apart in the
        kinematic tree (the forearm and the hand across the two-axis wrist, the upper arm and
        the forearm across the elbow: they can only touch at a joint housing, as in MoveIt's
        adjacency rule), and pairs touching both at the model's neutral pose and at the start.
        """
        q0 = np.clip(np.zeros(self.robot.nq), self.robot.lower, self.robot.upper)
        qs = np.asarray(self.scene.robot.start, float)
        R, p = self._joint_frames(np.vstack([q0, qs]))
        pairs, excluded = [], []
        parents = self.kin.parents
        for a in self.moving:
            for b in range(len(self.links)):
                ja, jb = self._link_joint[a], self._link_joint[b]
                if b == a or ja == jb or (b in self.moving and b < a):
                    continue
                if not (self.kin.ancestors[ja] ^ self.kin.ancestors[jb]).any():
                    continue  # rigidly attached to each other
                near = jb in (parents[ja], parents[parents[ja]]) or ja in (parents[jb], parents[parents[jb]])
                touching = [not near and self._touching(a, b, R[k], p[k]) for k in (0, 1)]
                if near or (touching[0] and touching[1]):
                    excluded.append((self.links[a].name, self.links[b].name))
                else:
                    pairs.append((a, b))
        return np.array(pairs, dtype=int).reshape(-1, 2), excluded

    def _touching(self, a: int, b: int, R: np.ndarray, p: np.ndarray, tol: float = 1e-3) -> bool:
        """Links a and b within `tol` metres of each other at joint frames (R, p)."""
        c = self._link_centres(R[None], p[None])[0]
        if np.linalg.norm(c[a] - c[b]) > self._link_radius[a] + self._link_radius[b] + tol:
            return False
        # the hulls contain the meshes: hulls apart by more than tol, meshes too
        ha, hb = self._link_object(a, R, p, hull=True), self._link_object(b, R, p, hull=True)
        if _hull_lower_bound(ha, hb) > tol:
            return False
        oa, ob = self._link_object(a, R, p), self._link_object(b, R, p)
        return fcl.distance(oa, ob, fcl.DistanceRequest(), fcl.DistanceResult()) <= tol

    def _link_centres(self, R: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Bounding-sphere centres of every link (B, L, 3) in the root frame."""
        return kinematics_kernels.points(R, p, self._link_joint, self._link_centre)

    # --- queries -------------------------------------------------------------------------
    def _bounds(self, R: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Lower bounds (B, L, O) on link-obstacle distances from bounding spheres."""
        c = self._link_centres(R, p)
        out = np.empty((c.shape[0], c.shape[1], len(self.obstacles)))
        for k, obs in enumerate(self.obstacles):
            d, _ = obs.primitive.distance_and_gradient(c.reshape(-1, 3))
            out[:, :, k] = d.reshape(c.shape[:2]) - self._link_radius[None]
            if obs.name in self._ignored:  # pairs allowed to touch (`ignoring`): never nearer
                out[:, self._ignored[obs.name], k] = np.inf
        return out

    def ignoring(self, obstacle: str, links: list[str]) -> World:
        """A copy in which the named links may touch the named obstacle: the pairs are left
        out of every distance, clearance and collision query (a grasp's hand and its object)."""
        index = {lk.name: i for i, lk in enumerate(self.links)}
        other = copy.copy(self)
        other._ignored = {**self._ignored, obstacle: np.array([index[n] for n in links], np.int64)}
        return other

    def rigid_with(self, frame: str) -> list[str]:
        """The links rigidly attached to `frame` (those on its parent joint): a hand's."""
        joint = self.robot.model.frames[self.robot.model.getFrameId(frame)].parentJoint
        return [lk.name for lk in self.links if lk.joint_id == joint]

    def _hull_bound(self, i: int, k: int, R: np.ndarray, p: np.ndarray) -> float:
        """A lower bound on the distance link i - obstacle k: that of the link's convex hull
        (non-positive when the hull touches the obstacle)."""
        return _hull_lower_bound(self._link_object(i, R, p, hull=True), self.obstacles[k].obj)

    def _exact(self, i: int, k: int, R: np.ndarray, p: np.ndarray) -> float:
        """Exact distance link i - obstacle k (fcl); when they intersect, minus the depth of
        the deepest mesh vertex inside the obstacle (fcl's BVH depth is no signed distance)."""
        o = self._link_object(i, R, p)
        d = float(fcl.distance(o, self.obstacles[k].obj, fcl.DistanceRequest(), fcl.DistanceResult()))
        if d > 0:
            return d
        j = self._link_joint[i]
        verts = self.links[i].vertices @ R[j].T + p[j]
        depth, _ = self.obstacles[k].primitive.distance_and_gradient(verts)
        return float(min(depth.min(), -1e-6))

    def distance(self, q: np.ndarray) -> tuple[float, str, str]:
        """Smallest robot-obstacle distance at q (metres, negative when penetrating),
        with the (link, obstacle) pair that attains it. Every link is considered."""
        if not self.obstacles:
            return float("inf"), "", ""
        R, p = self._joint_frames(q)
        bounds = self._bounds(R, p)[0]
        d, i, k = self._nearest(np.ndindex(bounds.shape), bounds, R[0], p[0])
        return (d, self.links[i].name, self.obstacles[k].name) if i >= 0 else (d, "", "")

    def distance_within(self, q: np.ndarray, limit: float) -> float:
        """The smallest robot-obstacle distance at q (m, negative when penetrating) where it is
        below `limit` (m), else `limit`: as `distance(q)[0]`, but a link-obstacle pair whose
        bounding-sphere or hull bound reaches `limit` is not measured (a configuration far
        from every obstacle costs no exact query and builds no link mesh's BVH)."""
        if not self.obstacles:
            return float(limit)
        R, p = self._joint_frames(q)
        bounds = self._bounds(R, p)[0]
        return self._nearest(map(tuple, np.argwhere(bounds < limit)), bounds, R[0], p[0], start=limit)[0]

    def configuration_free(self, q: np.ndarray, clearance: float) -> bool:
        """Whether configuration q keeps `clearance` (m) from every obstacle and has no
        self-contact: the verdict of `distance(q)[0] >= clearance and not
        self_collisions(q)`, with early exits: a link-obstacle pair is measured exactly only
        when its bounding-sphere and hull bounds are below the clearance, and the answer is
        False at the first pair that is closer (or the first self-contact)."""
        R, p = self._joint_frames(q)
        if self.obstacles:
            bounds = self._bounds(R, p)[0]
            near = np.argwhere(bounds < clearance)
            for i, k in near[np.argsort(bounds[near[:, 0], near[:, 1]], kind="stable")].tolist():
                if self._hull_bound(i, k, R[0], p[0]) >= clearance:
                    continue
                if self._exact(i, k, R[0], p[0]) < clearance:
                    return False
        return not self._self_collisions(R, p, first_only=True)

    def rigid_links_clash(self, frame: str, root_R_frame: np.ndarray, root_p_frame: np.ndarray,
                          clearance: float) -> tuple[float, str, str] | None:
        """The links rigid with `frame` (`rigid_with`: a hand's) placed as a body so that the
        frame sits at (root_R_frame, root_p_frame), whatever the joints before them: the
        nearest (distance in m, link, obstacle) closer than `clearance` to an obstacle they may
        not touch (`ignoring`), None where every such pair keeps it. Exact (fcl) where the
        bounding-sphere and hull bounds do not settle a pair. Needs no IK: a grasp candidate's
        hand can be tested before the arm is posed."""
        names = set(self.rigid_with(frame))
        links = [i for i, lk in enumerate(self.links) if lk.name in names]
        if not self.obstacles or not links:
            return None
        q_ref = np.clip(np.zeros(self.robot.nq), self.robot.lower, self.robot.upper)
        R, p = self._joint_frames(q_ref)
        M = self.robot.frame_placement(q_ref, frame)
        turn = np.asarray(root_R_frame, float) @ M.rotation.T
        R = np.einsum("ab,kjbc->kjac", turn, R)
        p = (p - M.translation.copy()) @ turn.T + np.asarray(root_p_frame, float)
        bounds = self._bounds(R, p)[0]
        worst = None
        for i in links:
            for k in np.flatnonzero(bounds[i] < clearance):
                if self._hull_bound(i, k, R[0], p[0]) >= clearance:
                    continue
                d = self._exact(i, k, R[0], p[0])
                if d < clearance and (worst is None or d < worst[0]):
                    worst = (d, self.links[i].name, self.obstacles[k].name)
        return worst

    def obstacle_distances(self, q: np.ndarray) -> np.ndarray:
        """Smallest robot distance to each obstacle at q (O,), metres, negative when
        penetrating (`distance` per obstacle: every link considered)."""
        R, p = self._joint_frames(q)
        bounds = self._bounds(R, p)[0]
        links = range(len(self.links))
        return np.array([self._nearest(((i, k) for i in links), bounds, R[0], p[0])[0]
                         for k in range(len(self.obstacles))])

    def _nearest(self, pairs, bounds: np.ndarray, R: np.ndarray, p: np.ndarray,
                 start: float = float("inf")) -> tuple[float, int, int]:
        """The least exact distance (m) over (link i, obstacle k) `pairs` at one
        configuration's joint frames (R, p), read in ascending order of their bounding-sphere
        bounds `bounds[i, k]`: the reading stops at the first bound no less than the best
        distance so far (at first `start`, m), and skips a pair whose hull bound is no less.
        Returns (d, i, k); (start, -1, -1) when no pair is nearer than `start`."""
        best = (float(start), -1, -1)
        for i, k in sorted(pairs, key=lambda ik: bounds[ik]):
            if bounds[i, k] >= best[0]:
                break
            if self._hull_bound(i, k, R, p) >= best[0]:
                continue
            d = self._exact(i, k, R, p)
            if d < best[0]:
                best = (d, i, k)
        return best

    def distance_to(self, obs, q: np.ndarray) -> float:
        """Smallest distance (m, negative when penetrating) of the robot at configuration q to
        an obstacle (a scene spec or an `ObstacleModel`) that need not be in this world (every
        link; exact, fcl, where the bounding spheres do not settle it; no penetration depth)."""
        model = obs if isinstance(obs, ObstacleModel) else obstacle_model(obs)
        R, p = self._joint_frames(q)
        c = self._link_centres(R, p)[0]
        bounds = np.linalg.norm(c - model.centre, axis=1) - self._link_radius - model.radius
        best = float("inf")
        for i in np.argsort(bounds, kind="stable").tolist():
            if bounds[i] >= best:
                break
            o = self._link_object(i, R[0], p[0])
            best = min(best, float(fcl.distance(o, model.obj, fcl.DistanceRequest(), fcl.DistanceResult())))
        return best

    def obstacle_link_distances(self, Q: np.ndarray, obstacle: str, reach: float
                                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The exact distances (m) between `obstacle` and the links at configurations Q (B, n)
        for every (configuration, link) pair whose bounding-sphere bound is below `reach` m:
        configuration indices (P,), link indices (P,), distances (P,)."""
        k = [o.name for o in self.obstacles].index(obstacle)
        R, p = self._joint_frames(Q)
        b_idx, i_idx = np.nonzero(self._bounds(R, p)[:, :, k] < reach)
        d = np.array([self._exact(i, k, R[b], p[b]) for b, i in zip(b_idx.tolist(), i_idx.tolist())])
        return b_idx, i_idx, d.reshape(len(b_idx))

    def link_touches_moved(self, q: np.ndarray, link: int, obstacle: str, offset: np.ndarray) -> bool:
        """Whether link index `link` at configuration q touches `obstacle` translated by
        `offset` (m, root frame): fcl's collision test of the link's mesh."""
        model = self.obstacles[[o.name for o in self.obstacles].index(obstacle)]
        R, p = self._joint_frames(q)
        home = model.obj.getTranslation().copy()
        model.obj.setTranslation(home + np.asarray(offset, float))
        try:
            o = self._link_object(link, R[0], p[0])
            return bool(fcl.collide(o, model.obj, fcl.CollisionRequest(), fcl.CollisionResult()))
        finally:
            model.obj.setTranslation(home)

    def clearance_profile(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """At configurations q (B, n): each obstacle's smallest distance to the robot (B, O),
        metres (`obstacle_distances`), and whether the robot touches itself (B,)."""
        q = np.atleast_2d(q)
        distances = np.array([self.obstacle_distances(x) for x in q]).reshape(len(q), len(self.obstacles))
        R, p = self._joint_frames(q)
        self_contact = np.zeros(len(q), bool)
        for b, _ in self._self_collisions(R, p):
            self_contact[b] = True
        return distances, self_contact

    def link_distance(self, q: np.ndarray, a: str, b: str) -> float:
        """Exact distance (m) between the meshes of links `a` and `b` (names) at configuration
        q (rad, scene joint order); 0 when they touch (fcl's mesh distance is unsigned)."""
        names = [lk.name for lk in self.links]
        for name in (a, b):
            if name not in names:
                raise ValueError(f"the robot has no link {name!r}")
        R, p = self._joint_frames(q)
        oa = self._link_object(names.index(a), R[0], p[0])
        ob = self._link_object(names.index(b), R[0], p[0])
        return max(float(fcl.distance(oa, ob, fcl.DistanceRequest(), fcl.DistanceResult())), 0.0)

    def self_collisions(self, q: np.ndarray) -> list[tuple[str, str]]:
        """Pairs (moving link, other link) in contact at q; see `excluded_pairs`."""
        R, p = self._joint_frames(q)
        return sorted({pair for _, pair in self._self_collisions(R, p)})

    def _self_collisions(self, R: np.ndarray, p: np.ndarray, first_only: bool = False,
                         resolution: float | None = None) -> list[tuple[int, tuple[str, str]]]:
        """(configuration index, link pair) of every self-contact among B configurations
        (only the first found with `first_only`).

        A pair is tested at the configurations where its links' bounding spheres overlap and
        so do some two of their slab spheres (`_slabs_meet`), in order. Their convex hulls'
        distance h bounds the meshes' from below, and no point of one link moves farther than
        `_relative_motion` relative to the other: the pair cannot touch before that motion
        adds up to h, so those configurations are skipped. Where the
        hulls overlap the meshes are tested (fcl.collide), and so are the next `EXACT_RUN`
        configurations before the hulls again (links whose hulls stay interlocked). With a
        `resolution` (m), the configurations a pair is tested at on its meshes are spaced by
        at most that much of its relative motion (the check's: the configurations were
        densified until no link moves more than it a step), not at every configuration: a
        pair of slow links (the chest and a shoulder's housing, 0.6 mm apart, interlocked
        hulls, under 1 mm of relative motion a step) is tested as finely as the hand is."""
        if not len(self.self_pairs):
            return []
        near = overlapping_pairs(self._link_centres(R, p), self._pair_a, self._pair_b, self._pair_reach)
        out = []
        for m in np.flatnonzero(near.any(axis=0)):
            ia, ib = self.self_pairs[m]
            ks = self._slabs_meet(R, p, ia, ib, np.flatnonzero(near[:, m]))
            if not len(ks):
                continue
            span = slice(ks[0], ks[-1] + 1)  # the motion is needed over the candidates' span only
            moved = np.concatenate([np.zeros(ks[0]), self._relative_motion(R[span], p[span], ia, ib)])
            moved = moved.tolist()
            ks = ks.tolist()  # the loop reads Python scalars; bisect_left is searchsorted(side="left")
            i, exact_run = 0, 0
            while i < len(ks):
                k = ks[i]
                if not exact_run:
                    h = _hull_lower_bound(self._link_object(ia, R[k], p[k], hull=True),
                                          self._link_object(ib, R[k], p[k], hull=True))
                    if h > 0:  # apart until the relative motion since k adds up to h
                        clear_until = bisect.bisect_left(moved, moved[k] + h)
                        i = bisect.bisect_left(ks, max(clear_until, k + 1))
                        continue
                    exact_run = EXACT_RUN + 1
                exact_run -= 1
                if fcl.collide(self._link_object(ia, R[k], p[k]), self._link_object(ib, R[k], p[k]),
                               fcl.CollisionRequest(), fcl.CollisionResult()):
                    out.append((k, (self.links[ia].name, self.links[ib].name)))
                    if first_only:
                        return out
                elif resolution:  # the last configuration within `resolution` of motion from k
                    nxt = bisect.bisect_right(moved, moved[k] + resolution) - 1
                    if nxt > k + 1:
                        i = bisect.bisect_left(ks, nxt)
                        if i == len(ks) or ks[i] != nxt:  # not a candidate: the one before it, if after k
                            i = max(i - 1, bisect.bisect_right(ks, k))
                        continue
                i += 1
        return out

    def _slabs_meet(self, R: np.ndarray, p: np.ndarray, ia: int, ib: int, ks: np.ndarray) -> np.ndarray:
        """The configurations among `ks` at which some slab sphere of link ia meets one of
        link ib (`slab_spheres`: their union holds each hull, so elsewhere the links are apart);
        one compiled loop (`check_kernels.slabs_meet`: numpy's gathers of the sphere pairs at
        every configuration took a quarter of an update's check)."""
        S = self._shapes
        met = slabs_meet(R, p, int(self._link_joint[ia]), int(self._link_joint[ib]), S.slab_centres[ia],
                         S.slab_radii[ia], S.slab_centres[ib], S.slab_radii[ib],
                         np.ascontiguousarray(ks, np.int64))
        return ks[met]

    def _relative_motion(self, R: np.ndarray, p: np.ndarray, ia: int, ib: int) -> np.ndarray:
        """(B,) an upper bound on how far any point of link ia has moved relative to link ib
        from the first configuration to each (m): per step, the displacement of ia's
        bounding-sphere centre in ib's frame plus the angle (rad) of ia's rotation relative
        to ib times the sphere's radius (|(R' - R) v| <= angle * |v|); one compiled loop
        (`check_kernels.relative_motion`)."""
        return relative_motion(R, p, int(self._link_joint[ia]), int(self._link_joint[ib]),
                               self._link_centre[ia], float(self._link_radius[ia]))

    def with_perceived(self, models: list[PerceivedModels]) -> World:
        """This world with its perceived obstacles' models replaced by `models` (one per
        perception, in order: grown for a chance constraint, say); the scene's own obstacles
        are kept."""
        if len(models) != len(self.perceptions):
            raise ValueError(f"{len(self.perceptions)} perceptions, {len(models)} models given")
        other = copy.copy(self)
        other.perceptions = [dataclasses.replace(p, models=m) for p, m in zip(self.perceptions, models)]
        other.obstacles = [m for _, m in self._models_by_spec]
        for m in models:
            other.obstacles.extend(perceived_obstacle_models(m))
        other.field = obstacle_field(other.obstacles, models)
        return other

    def with_scene(self, scene: Scene) -> World:
        """The same robot geometry in a scene with other obstacles or target (cheap: the
        link meshes and self-collision pairs are reused)."""
        other = copy.copy(self)
        other.scene = scene
        other._set_obstacles(scene)
        return other

    @property
    def acceleration_enforced(self) -> bool:
        """Whether the check fails a plan on its accelerations (torques it always checks):
        where a plan could meet their limit, a limit the scene sets or the default one with
        the jerk prior (whose families enforce it); else they are only reported."""
        scene = self.scene
        return scene.robot.acceleration_limit is not None or scene.planning.prior == "constant_acceleration"

    def check(self, t: np.ndarray, q: np.ndarray, clearance: float | None = None,
              start: np.ndarray | None = None, fail_fast: bool = False) -> CheckReport:
        """Verify a dense trajectory (t (N,), q (N, n) in scene joint order) exactly.

        It must begin at `start` (default: the scene's start configuration). With
        `fail_fast` the collision checks stop at the first violation: `success` is the
        same, but the counts and the minimum clearance of a failed report are only what
        was found by then (`extra["fail_fast"]` says so). The stages: obstacles
        (`_obstacle_contacts`), self-collision, joint and velocity limits (`_limit_findings`),
        accelerations and torques (`check_kinodynamics`), start and goal (`_end_findings`)."""
        scene, robot = self.scene, self.robot
        clearance = scene.planning.clearance if clearance is None else clearance
        q = np.asarray(q, float)
        t = np.asarray(t, float)
        if q.ndim != 2 or q.shape[1] != robot.nq or len(t) != len(q):
            raise PlannerInputError(f"trajectory shape {q.shape} does not match {robot.nq} joints")
        if not np.isfinite(q).all():
            return self._failed(Failure.NON_FINITE, "trajectory contains NaN or infinite values", len(q))
        # dense configurations: subdivide steps where link bounding spheres move > clearance/2
        Q, R, p, step_of = self._dense_frames(q, clearance)
        findings: list[Finding] = []
        obs = self._obstacle_contacts(R, p, step_of, clearance, fail_fast)
        if obs.colliding:
            findings.append(Finding(
                Failure.CLEARANCE,
                f"clearance below {clearance:.3f} m at {len(obs.colliding)} steps "
                f"(min {obs.min_d:.4f} m, {obs.min_pair[0]} vs {obs.min_pair[1]}); "
                f"obstacles: {', '.join(sorted(obs.colliding_obs))}",
            ))
        hits = [] if fail_fast and obs.colliding else self._self_collisions(
            R, p, first_only=fail_fast, resolution=max(clearance, 0.005) / 2)
        self_steps = {int(step_of[b]) for b, _ in hits}
        self_pairs = {pair for _, pair in hits}
        if self_steps:
            findings.append(Finding(Failure.SELF_COLLISION,
                                    f"self-collision at {len(self_steps)} steps: {sorted(self_pairs)[:3]}"))
        limit_violation, qd, vel_ratio = self._limit_findings(t, q, findings)
        kino = check_kinodynamics(t, q, self.dynamics, robot.acceleration_limit, self.acceleration_enforced)
        findings += [Finding(Failure(f), r) for f, r in zip(kino.failures, kino.reasons)]
        final_err, approach_err = self._end_findings(q, start, findings)
        line_err, pregrasp_err = self._approach_segment_findings(t, q, findings)
        return CheckReport(
            success=not findings,
            min_clearance_m=float(obs.min_d),
            min_clearance_pair=obs.min_pair,
            min_clearance_step=obs.min_step,
            colliding_steps=len(obs.colliding),
            colliding_obstacles=sorted(obs.colliding_obs),
            self_collision_steps=len(self_steps),
            self_collision_pairs=sorted(self_pairs),
            final_position_error_m=final_err,
            final_approach_error_deg=approach_err,
            approach_line_error_m=line_err,
            pregrasp_error_m=pregrasp_err,
            max_joint_velocity=float(np.abs(qd).max()) if len(qd) else 0.0,
            joint_limit_violation_rad=limit_violation,
            velocity_limit_ratio=vel_ratio,
            checked_configurations=len(Q),
            extra={"fail_fast": True} if fail_fast and findings else {},
            kinodynamics=kino,
            findings=findings,
        )

    def obstacle_contacts(self, q: np.ndarray, clearance: float | None = None,
                          fail_fast: bool = False) -> ObstacleContacts:
        """The obstacle part of `check` alone, for configurations q (N, n) that need not
        begin at the start nor end at the target (a stretch of a trajectory): densified as
        `check` does, the exact link-obstacle distances below `clearance` (default the
        scene's) found; steps index q's rows."""
        clearance = self.scene.planning.clearance if clearance is None else clearance
        _, R, p, step_of = self._dense_frames(np.atleast_2d(np.asarray(q, float)), clearance)
        return self._obstacle_contacts(R, p, step_of, clearance, fail_fast)

    def _dense_frames(self, q: np.ndarray, clearance: float):
        """The check's stepping of q (N, n): the densified configurations Q (B, n) (no link
        moving more than max(clearance, 5 mm) / 2 a step), their joint frames (R, p) and each
        one's trajectory step (B,)."""
        Q = self._densify(q, max(clearance, 0.005) / 2)
        R, p = self._joint_frames(Q)
        step_of = np.interp(np.arange(len(Q)), np.linspace(0, len(Q) - 1, len(q)), np.arange(len(q)))
        return Q, R, p, step_of

    def _obstacle_contacts(self, R: np.ndarray, p: np.ndarray, step_of: np.ndarray, clearance: float,
                           fail_fast: bool) -> ObstacleContacts:
        """The exact link-obstacle distances a check needs, at the dense configurations'
        joint frames (R, p): pairs in ascending order of their bounding-sphere bound, each
        settled by the bound, then the link's convex hull, then its mesh, until no pair left
        can collide or lower the minimum (`step_of`: each configuration's trajectory step)."""
        found = ObstacleContacts()
        if not self.obstacles:
            return found
        bounds = self._bounds(R, p)
        n_links, n_obs = bounds.shape[1:]
        flat_bounds = bounds.ravel()
        self._tighten(flat_bounds, R, p, clearance + SLAB_REACH)
        # the loop reads Python scalars (numpy's per-element indexing costs microseconds);
        # the lambda reads the smallest distance found so far (late binding is the point)
        for flat in _ascending(flat_bounds, clearance, lambda: found.min_d):
            lb = float(flat_bounds[flat])
            if lb >= clearance and lb >= found.min_d:
                break  # no remaining pair can collide or lower the minimum
            b, rest = divmod(flat, n_links * n_obs)
            i, k = divmod(rest, n_obs)
            step = int(step_of[b])
            name = self.obstacles[k].name
            if lb >= found.min_d and step in found.colliding and name in found.colliding_obs:
                continue
            hull = self._hull_bound(i, k, R[b], p[b])
            if hull >= clearance and hull >= found.min_d:
                continue  # this pair can neither collide nor lower the minimum
            d = self._exact(i, k, R[b], p[b])
            if d < found.min_d:
                found.min_d, found.min_step = d, step
                found.min_pair = (self.links[i].name, self.obstacles[k].name)
            if d < clearance:
                found.colliding.add(step)
                found.colliding_obs.add(self.obstacles[k].name)
                if fail_fast:
                    break
        return found

    def _tighten(self, flat_bounds: np.ndarray, R: np.ndarray, p: np.ndarray, below: float) -> None:
        """Raise the bounding-sphere bounds `flat_bounds` (B * L * O, from `_bounds`) below
        `below` (m) in place to the slab spheres' (`LinkShapes.slab_centres`): the least over
        a link's spheres of the obstacle's distance to the centre less the radius, still a
        lower bound on the link's distance, and far tighter for a long link beside a table."""
        flat = np.flatnonzero(flat_bounds < below)
        if not len(flat):
            return
        n_links, n_obs = len(self.links), len(self.obstacles)
        b, rest = np.divmod(flat, n_links * n_obs)
        i, k = np.divmod(rest, n_obs)
        j = self._link_joint[i]
        centres = np.einsum("cab,csb->csa", R[b, j], self._shapes.slab_centres[i]) + p[b, j][:, None]
        tight = np.empty(len(flat))
        for obstacle in np.unique(k).tolist():
            sel = k == obstacle
            d, _ = self.obstacles[obstacle].primitive.distance_and_gradient(centres[sel].reshape(-1, 3))
            tight[sel] = (d.reshape(-1, SLABS) - self._shapes.slab_radii[i[sel]]).min(axis=1)
        flat_bounds[flat] = np.maximum(flat_bounds[flat], tight)

    def _limit_findings(self, t: np.ndarray, q: np.ndarray, findings: list[Finding]
                        ) -> tuple[float, np.ndarray, float]:
        """Joint and velocity limits of the trajectory's steps (finite differences): the
        largest violation (rad), the velocities (N-1, n) and the largest |qd| / limit; a
        finding appended for each violated one."""
        robot = self.robot
        below = np.maximum(robot.lower - q, 0).max()
        above = np.maximum(q - robot.upper, 0).max()
        limit_violation = float(max(below, above))
        if limit_violation > 1e-6:
            findings.append(Finding(Failure.JOINT_LIMIT,
                                    f"joint limits exceeded by {limit_violation:.4f} rad"))
        qd = np.diff(q, axis=0) / np.diff(t)[:, None] if len(q) > 1 else np.zeros((1, robot.nq))
        vel_ratio = float((np.abs(qd) / robot.velocity_limit).max())
        if vel_ratio > 1.0 + 1e-3:
            findings.append(Finding(Failure.VELOCITY_LIMIT,
                                    f"velocity limit exceeded ({vel_ratio:.2f} x the limit)"))
        return limit_violation, qd, vel_ratio

    def _end_findings(self, q: np.ndarray, start: np.ndarray | None,
                      findings: list[Finding]) -> tuple[float, float | None]:
        """The trajectory begins at `start` (default: the scene's) and ends at the target
        within its tolerance (and, with `target.approach`, the end effector's approach axis
        within `approach_tolerance_deg` of it); a finding appended for each that fails.
        Returns the final end-effector error (m) and approach error (degrees, or None)."""
        scene = self.scene
        scene.require_position_target("the check")
        start = np.asarray(scene.robot.start if start is None else start, float)
        start_err = float(np.abs(q[0] - start).max())
        if start_err > START_TOLERANCE_RAD:
            findings.append(Finding(Failure.START,
                                    f"trajectory does not begin at the start (off by {start_err:.2e} rad)"))
        hand = self.robot.frame_position(q[-1])
        final_err = float(np.linalg.norm(hand - np.asarray(scene.target.position)))
        tolerance = scene.target.tolerance
        if not np.isfinite(tolerance):  # a scene built in Python skips the schema's check
            findings.append(Finding(Failure.TARGET,
                                    f"the target tolerance {tolerance} is not a finite number"))
        elif not final_err <= tolerance:  # a NaN error fails too
            findings.append(Finding(
                Failure.TARGET,
                f"final end-effector error {final_err:.4f} m exceeds the tolerance {tolerance:.4f} m",
            ))
        approach = scene.target.approach
        if approach is None:
            return final_err, None
        scene.check_approach()  # a scene built in Python may lack the axis
        axis = self.robot.frame_placement(q[-1]).rotation @ np.asarray(scene.robot.approach_axis, float)
        angle = float(np.degrees(np.arccos(np.clip(axis @ np.asarray(approach, float), -1.0, 1.0))))
        if not angle <= scene.target.approach_tolerance_deg:
            findings.append(Finding(
                Failure.TARGET,
                f"final approach axis {angle:.1f} deg from target.approach (tolerance "
                f"{scene.target.approach_tolerance_deg:g} deg)",
            ))
        self._closing_findings([self.robot.frame_placement(q[-1]).rotation], "at the end", findings)
        return final_err, angle

    def _closing_findings(self, rotations: list[np.ndarray], when: str, findings: list[Finding]) -> None:
        """With `target.closing`: the end effector's closing axis (`robot.closing_axis`) at each
        of `rotations` (root_R_ee) within `closing_tolerance_deg` of it in either sense; one
        finding, saying `when`, for the worst one beyond."""
        tgt = self.scene.target
        if tgt.closing is None:
            return
        self.scene.check_approach()
        b = np.array([R @ np.asarray(self.scene.robot.closing_axis, float) for R in rotations])
        angle = float(np.degrees(np.arccos(np.clip(np.abs(b @ np.asarray(tgt.closing, float)).min(), 0, 1))))
        if not angle <= tgt.closing_tolerance_deg:
            findings.append(Finding(Failure.TARGET, f"the closing axis is {angle:.1f} deg from "
                                    f"target.closing {when} (tolerance {tgt.closing_tolerance_deg:g} deg)"))

    def _approach_segment_findings(self, t: np.ndarray, q: np.ndarray, findings: list[Finding]
                                   ) -> tuple[float | None, float | None]:
        """With `target.approach_distance`: over the segment's time (the last
        `approach_duration` seconds) the hand stays within `approach_line_tolerance` of the
        straight line from the pre-grasp point to the target and between its ends, its approach
        axis within `approach_tolerance_deg` of `target.approach`; when the segment begins the
        hand is within that tolerance of the pre-grasp point. A finding appended for each that
        fails. Returns (the largest distance from the line, the distance from the pre-grasp
        point) in metres, or (None, None) without a segment."""
        tgt = self.scene.target
        if tgt.approach_distance is None or not len(t):
            return None, None
        self.scene.check_approach()
        a = np.asarray(tgt.approach, float)
        target = np.asarray(tgt.position, float)
        pregrasp = target - tgt.approach_distance * a
        start = t[-1] - tgt.approach_duration
        steps = np.flatnonzero(t >= start - 1e-9)
        # copies: frame_placement returns the model data's own placement, which the next call overwrites
        placements = [self.robot.frame_placement(q[k]).copy() for k in steps]
        hand = np.array([M.translation for M in placements]) - target
        along = hand @ a
        off_line = np.linalg.norm(hand - along[:, None] * a, axis=1)
        # beyond either end of the segment counts as off it
        beyond = np.maximum(0.0, np.maximum(along, -tgt.approach_distance - along))
        line_err = float(np.max(np.hypot(off_line, beyond)))
        pregrasp_err = float(np.linalg.norm(hand[0] + target - pregrasp))
        axis = np.asarray(self.scene.robot.approach_axis, float)
        cos = np.array([M.rotation @ axis for M in placements]) @ a
        angle = float(np.degrees(np.arccos(np.clip(cos.min(), -1.0, 1.0))))
        tol = tgt.approach_line_tolerance
        if not line_err <= tol:
            findings.append(Finding(Failure.TARGET, f"the approach leaves its line by {100 * line_err:.2f} "
                                    f"cm (target.approach_line_tolerance {100 * tol:g} cm)"))
        if not pregrasp_err <= tol:
            findings.append(Finding(Failure.TARGET, f"the hand is {100 * pregrasp_err:.2f} cm from the "
                                    f"pre-grasp point when the approach begins (tolerance {100 * tol:g} cm)"))
        if not angle <= tgt.approach_tolerance_deg:
            findings.append(Finding(Failure.TARGET, f"the approach axis turns {angle:.1f} deg from "
                                    f"target.approach during the approach (tolerance "
                                    f"{tgt.approach_tolerance_deg:g} deg)"))
        self._closing_findings([M.rotation for M in placements], "during the approach", findings)
        return line_err, pregrasp_err

    def _failed(self, failure: Failure, reason: str, n: int) -> CheckReport:
        nan = float("nan")
        return CheckReport(
            success=False, findings=[Finding(failure, reason)], min_clearance_m=nan,
            min_clearance_pair=("", ""),
            min_clearance_step=-1, colliding_steps=n, colliding_obstacles=[], self_collision_steps=0,
            self_collision_pairs=[], final_position_error_m=nan, max_joint_velocity=nan,
            joint_limit_violation_rad=nan, velocity_limit_ratio=nan, checked_configurations=0,
        )

    def _densify(self, q: np.ndarray, max_step: float) -> np.ndarray:
        """q (N, n) with configurations added between consecutive ones, so that no point of
        any link moves more than about `max_step` metres from one to the next."""
        c = self._link_centres(*self._joint_frames(q))
        move = np.linalg.norm(np.diff(c, axis=0), axis=2).max(axis=1) if len(q) > 1 else np.zeros(0)
        # a link rotating moves its surface farther than its centre: add radius x angle bound
        move = move + np.abs(np.diff(q, axis=0)).sum(axis=1) * self._link_radius.max()
        # step k becomes n_k configurations at fractions 1/n_k, 2/n_k, ..., 1 of the way
        n = np.maximum(1, np.ceil(move / max_step)).astype(int)
        seg = np.repeat(np.arange(len(n)), n)
        frac = (np.arange(len(seg)) - np.repeat(np.cumsum(n) - n, n) + 1) / n[seg]
        return np.vstack([q[:1], q[seg] + frac[:, None] * (q[seg + 1] - q[seg])])

    def dense_configurations(self, q: np.ndarray, max_step: float) -> np.ndarray:
        """The configurations q (N, n) subdivided until no link's bounding sphere moves more
        than `max_step` metres from one to the next (the exact check's stepping)."""
        return self._densify(np.asarray(q, float), max_step)

    def start_clearance(self) -> tuple[float, str, str]:
        """Exact clearance of the scene's start configuration."""
        return self.distance(np.asarray(self.scene.robot.start))

    def validate_start(self) -> None:
        """Raise PlannerInputError if the start is outside the limits or in collision."""
        q = np.asarray(self.scene.robot.start)
        bad = ~self.robot.within_limits(q)
        src = self.scene.source_file
        if bad.any():
            i = int(np.argmax(bad))
            raise PlannerInputError(
                f"{self.robot.joint_names[i]} = {q[i]:.4f} rad is outside its limits "
                f"[{self.robot.lower[i]:.4f}, {self.robot.upper[i]:.4f}]",
                file=src,
                field=f"robot.start.{i}",
            )
        d, link, obs = self.start_clearance()
        if d <= 0:
            raise PlannerInputError(
                f"the start configuration is in collision: {link} penetrates {obs} by {-d:.4f} m",
                file=src,
                field="robot.start",
            )
        hits = self.self_collisions(q)
        if hits:
            raise PlannerInputError(
                f"the start configuration is in self-collision: {hits[0][0]} vs {hits[0][1]}",
                file=src,
                field="robot.start",
            )
