"""Scene files: YAML validated by pydantic. Every position is in the robot's root frame.

A scene names the robot and its planned joints, the reach target, the obstacles and the
planning horizon. Paths inside a scene are relative to the scene file. Errors name the
file, the field (dotted path) and what is wrong.
"""

from __future__ import annotations

import math
import numbers
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from factorgraph_planner.errors import PlannerInputError

Vec3 = tuple[float, float, float]


class _Strict(BaseModel):
    # every number of a scene finite: an infinite tolerance or a NaN height would reach a verdict
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


DEFAULT_ACCELERATION_LIMIT = 4.0  # rad/s^2, every joint, where a scene gives none
DEFAULT_VELOCITY_LIMIT = 1.0  # rad/s, a joint whose limit neither the scene nor its URDF gives


class FrameSpec(_Strict):
    """An operational frame fixed in the URDF frame `parent`: its origin at `position` (m)
    and its axes turned by `rpy` (rad, fixed-axis roll, pitch, yaw), both in `parent`."""

    parent: str
    position: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)


class RobotSpec(_Strict):
    """Which robot, which joints are planned, where they start (radians)."""

    model: str | None = "iCubGazeboV2_5"  # an icub-models model, unless urdf or description is given
    urdf: Path | None = None  # any URDF file (relative to the scene file)
    description: str | None = None  # a robot by name (`robot.descriptions.DESCRIPTIONS`: panda, iiwa, ...)
    end_effector: str = "l_hand"
    joints: list[str] = Field(min_length=1)
    start: list[float]
    fixed: dict[str, float] = Field(default_factory=dict)
    # rad/s, per joint or one for all; None: the URDF's limit where it is a real one, else
    # DEFAULT_VELOCITY_LIMIT (the iCub's URDFs say 1e4 and more, placeholders)
    velocity_limit: float | list[float] | None = None
    # rad/s^2, per joint or one for all; None: DEFAULT_ACCELERATION_LIMIT, enforced only for
    # the jerk prior's plans (a constant-velocity plan's accelerations are reported)
    acceleration_limit: float | list[float] | None = None
    payload_kg: float = Field(default=0.0, ge=0, allow_inf_nan=False)  # a point mass held at the end effector
    root_height: float = Field(default=0.6, ge=0, le=10)  # m of the root above the floor, for simulation only
    # the planned joints the torso_velocity feature prices and the torso excursion measures
    # (None: those named torso*), and the frame whose height elbow_height prices (None:
    # "<side>_forearm", the side the end effector's name starts with, as on the iCub)
    torso_joints: list[str] | None = None
    elbow_frame: str | None = None
    # the end effector frame's axis that `target.approach` aligns (a direction in that
    # frame, normalized here): the hand's approach axis, e.g. the palm's normal
    approach_axis: Vec3 | None = None
    # the end effector frame's axis that `target.closing` aligns, either sense (normalized
    # here): the direction a hand's fingers and thumb close along, e.g. across the palm
    closing_axis: Vec3 | None = None
    # operational frames added to the model, by name: a point of the hand to plan for (a
    # grasp centre, a tool tip), fixed in a frame of the URDF; `end_effector` may name one
    frames: dict[str, FrameSpec] = Field(default_factory=dict)
    # a hand with fingers mounted on the arm: "mk3", the iCub's left hand (`robot.hand`),
    # planned with in its open pre-shape and simulated with its fingers
    hand: Literal["mk3"] | None = None

    @field_validator("approach_axis", "closing_axis")
    @classmethod
    def _unit_axis(cls, v: Vec3 | None, info) -> Vec3 | None:
        return None if v is None else _unit(v, info.field_name)

    @field_validator("velocity_limit", "acceleration_limit")
    @classmethod
    def _limit_positive(cls, v: float | list[float] | None, info) -> float | list[float] | None:
        if v is None:
            return v
        items = v if isinstance(v, list) else [v]
        if any(x <= 0 for x in items):
            unit = "rad/s" if info.field_name == "velocity_limit" else "rad/s^2"
            raise ValueError(f"{info.field_name} must be positive ({unit})")
        return v

    @model_validator(mode="after")
    def _lengths(self) -> RobotSpec:
        if len(set(self.joints)) != len(self.joints):
            raise ValueError("joints: a joint is listed twice")
        if len(self.start) != len(self.joints):
            raise ValueError(f"start has {len(self.start)} values but joints has {len(self.joints)}")
        for name in ("velocity_limit", "acceleration_limit"):
            value = getattr(self, name)
            if isinstance(value, list) and len(value) != len(self.joints):
                raise ValueError(f"{name} has {len(value)} values but joints has {len(self.joints)}")
        if self.urdf is not None and self.description is not None:
            raise ValueError("give robot.urdf or robot.description, not both")
        overlap = set(self.fixed) & set(self.joints)
        if overlap:
            raise ValueError(f"fixed: joints {sorted(overlap)} are also planned")
        unplanned = sorted(set(self.torso_joints or []) - set(self.joints))
        if unplanned:
            raise ValueError(f"torso_joints: {unplanned} are not planned joints")
        return self

    def torso_joint_names(self) -> list[str]:
        """The torso's planned joints: `torso_joints`, else the planned joints named torso*
        (possibly none)."""
        if self.torso_joints is not None:
            return list(self.torso_joints)
        return [j for j in self.joints if j.startswith("torso")]

    def elbow_frame_name(self) -> str:
        """The frame elbow_height prices: `elbow_frame`, else "<side>_forearm"."""
        return self.elbow_frame or f"{self.end_effector.split('_')[0]}_forearm"

    def velocity_limits(self) -> list[float] | None:
        """Velocity limit per planned joint (rad/s), in `joints` order; None where the scene
        gives none (the robot's URDF then says)."""
        return None if self.velocity_limit is None else self._per_joint(self.velocity_limit)

    def acceleration_limits(self) -> list[float]:
        """Acceleration limit per planned joint (rad/s^2), in `joints` order (the default
        where the scene gives none)."""
        value = DEFAULT_ACCELERATION_LIMIT if self.acceleration_limit is None else self.acceleration_limit
        return self._per_joint(value)

    def _per_joint(self, value: float | list[float]) -> list[float]:
        if isinstance(value, list):
            return [float(v) for v in value]
        return [float(value)] * len(self.joints)


def _unit(v: Vec3, name: str) -> Vec3:
    """`v` scaled to unit length; a zero vector is refused."""
    norm = math.sqrt(sum(x * x for x in v))
    if not norm > 1e-9:
        raise ValueError(f"{name} must be a nonzero direction, got {list(v)}")
    return tuple(x / norm for x in v)


class TargetSpec(_Strict):
    """The grasp point (metres, root frame) and how close the end effector must get; with
    `approach`, also the direction (root frame) the end effector's approach axis
    (`robot.approach_axis`) must point in at the end, within `approach_tolerance_deg`
    (e.g. [0, 0, -1]: the hand arrives from above, its axis pointing down). With
    `approach_distance` too, the reach ends in a grasp's approach: the reach
    (`planning.duration`) ends at the pre-grasp point, that far back along `approach` from
    the target, and in `approach_duration` seconds more the hand moves from there to the
    target along the straight line, within `approach_line_tolerance` of it, its axis within
    `approach_tolerance_deg` (`planning.approach.ApproachMove`). With `closing`, the end
    effector's closing axis (`robot.closing_axis`) lies along that direction (root frame,
    either sense) within `closing_tolerance_deg` at the end and through the approach: the
    roll about the approach axis, which is free without it (a box is closed on across its
    narrow side)."""

    position: Vec3 | None = None  # None only with `object`
    # a grasp of the named obstacle (one with a mass) instead of a point: `fgplan grasp` (or
    # `planning.grasp.grasp_scene`) turns it into a position, approach and hand frame; with a
    # position too, the grasp at that position: the exact check lets the hand's links (those
    # rigid with the end effector) touch the object in the approach segment, and only there
    object: str | None = None
    # at most a metre: a tolerance beyond the arm's reach would call any end point a success
    tolerance: float = Field(default=0.01, gt=0, le=1.0)
    approach: Vec3 | None = None
    approach_tolerance_deg: float = Field(default=10.0, gt=0, le=90)
    approach_distance: float | None = Field(default=None, gt=0, le=0.3)  # metres
    approach_duration: float = Field(default=1.5, gt=0, le=60)  # seconds, after planning.duration
    approach_line_tolerance: float = Field(default=0.01, gt=0, le=0.05)  # metres
    closing: Vec3 | None = None
    closing_tolerance_deg: float = Field(default=10.0, gt=0, le=90)

    @model_validator(mode="after")
    def _segment_needs_a_direction(self) -> TargetSpec:
        if self.position is None and self.object is None:
            raise ValueError("a target is a position or an object to grasp (both: that object's grasp at "
                             "that position, the hand touching it in the approach)")
        if self.approach_distance is not None and self.approach is None:
            raise ValueError("approach_distance needs target.approach, the direction of the segment")
        if self.closing is not None:
            if self.approach is None:
                raise ValueError("closing needs target.approach: it fixes the roll about the approach axis")
            if abs(sum(a * c for a, c in zip(self.approach, self.closing, strict=True))) > math.sin(
                    math.radians(self.closing_tolerance_deg)):
                raise ValueError("closing must be perpendicular to target.approach (within "
                                 "closing_tolerance_deg): the hand closes across its approach")
        return self

    @field_validator("approach", "closing")
    @classmethod
    def _unit_approach(cls, v: Vec3 | None, info) -> Vec3 | None:
        return None if v is None else _unit(v, info.field_name)


class _Placed(_Strict):
    name: str
    position: Vec3
    rpy: Vec3 = (0.0, 0.0, 0.0)


class _Solid(_Placed):
    """A primitive obstacle; with `mass` (kg) a free body in the simulator (it can be
    grasped, pushed, knocked over) with Coulomb `friction`; without, static."""

    mass: float | None = Field(default=None, gt=0, le=10)
    friction: float = Field(default=0.8, gt=0, le=5)
    # the standard deviation of its position along the root frame's x, y, z (metres): where
    # it is is uncertain (a Gaussian, independent per axis); `planning.collision_risk` plans
    # for it and `fgplan risk` samples it
    position_std: Vec3 | None = None

    @field_validator("position_std")
    @classmethod
    def _std_non_negative(cls, v: Vec3 | None) -> Vec3 | None:
        if v is not None and not all(math.isfinite(x) and 0 <= x <= 1 for x in v):
            raise ValueError(f"position_std must be finite, >= 0 and at most 1 m per axis, got {list(v)}")
        return v


class BoxObstacle(_Solid):
    """A box; `size` is the full extent along its own x, y, z (metres)."""

    type: Literal["box"]
    size: Vec3

    @field_validator("size")
    @classmethod
    def _size_positive(cls, v: Vec3) -> Vec3:
        if any(s <= 0 for s in v):
            raise ValueError(f"size must be positive, got {list(v)}")
        return v


class SphereObstacle(_Solid):
    """A sphere of `radius` metres centred at `position`."""

    type: Literal["sphere"]
    radius: float = Field(gt=0, allow_inf_nan=False)


class CylinderObstacle(_Solid):
    """A cylinder along its own z axis, `length` metres long, centred at `position`."""

    type: Literal["cylinder"]
    radius: float = Field(gt=0, allow_inf_nan=False)
    length: float = Field(gt=0, allow_inf_nan=False)


class MeshObstacle(_Placed):
    """A triangle mesh file (STL, OBJ, PLY) placed at `position`/`rpy`, scaled by `scale`."""

    type: Literal["mesh"]
    file: Path
    scale: float | Vec3 = 1.0

    @field_validator("scale")
    @classmethod
    def _scale_positive(cls, v: float | Vec3) -> float | Vec3:
        if any(x <= 0 for x in (v if isinstance(v, tuple) else (v,))):
            raise ValueError(f"scale must be positive, got {v}")
        return v


class PointCloudObstacle(_Placed):
    """A point cloud file (.pcd/.ply) turned into obstacle models by the perception module.

    `camera_pose` is where the sensor was in the root frame, [x, y, z, roll, pitch, yaw]
    (metres, radians; optical frame: z forward, x right, y down); without it the points
    are taken as root-frame points. The scene's `perception` section sets the processing."""

    type: Literal["pointcloud"]
    file: Path
    position: Vec3 = (0.0, 0.0, 0.0)
    camera_pose: list[float] | None = None

    @field_validator("camera_pose")
    @classmethod
    def _pose_shape(cls, v: list[float] | None) -> list[float] | None:
        if v is not None:
            if len(v) != 6:
                raise ValueError(f"camera_pose is [x, y, z, roll, pitch, yaw], got {len(v)} numbers")
        return v


Obstacle = Annotated[
    BoxObstacle | SphereObstacle | CylinderObstacle | MeshObstacle | PointCloudObstacle,
    Field(discriminator="type"),
]


class PlanningSpec(_Strict):
    """The horizon (seconds), dense output steps, the clearance the exact check demands, and
    the GP motion prior: `constant_acceleration` (white noise on jerk, states [q; qd; qdd],
    a C2 trajectory) or `constant_velocity` (white noise on acceleration, [q; qd], C1)."""

    duration: float = Field(default=6.0, gt=0, le=3600, allow_inf_nan=False)  # an hour: Q(dt) grows as dt^5
    steps: int = Field(default=600, ge=2, le=100_000)  # the bounds of the work a scene may ask for
    clearance: float = Field(default=0.01, ge=0, allow_inf_nan=False)
    # None: the prior's own count (`planning.problem.DEFAULT_SUPPORT_STATES`: 10, jerk prior 7)
    support_states: int | None = Field(default=None, ge=3, le=1000)
    optimizer: Literal["lm", "dogleg", "gn"] = "lm"
    # the jerk prior is the default (C2 plans, mean squared jerk 0.36 on the generated table
    # scenes against the constant-velocity prior's 1137: BENCHMARKS.md); the reactive scene
    # and the people's reach scenes (imitation, inverse planning) choose the
    # constant-velocity prior, with which their figures were made
    prior: Literal["constant_velocity", "constant_acceleration"] = "constant_acceleration"
    # chance-constrained clearance: each obstacle with a `position_std` is kept far enough
    # that the probability of contact at every checked configuration is at most this
    # (`geometry.risk`); None: the deterministic clearance only
    collision_risk: float | None = Field(default=None, gt=0, lt=0.5)


class SimulationSpec(_Strict):
    """How PyBullet drives the planned joints. `position`: PyBullet's position motors (stiff,
    the default). `torque`: tau = tau_ff + kp (q_ref - q) + kd (qd_ref - qd) at every
    physics step, with tau_ff the plan's inverse dynamics when `feedforward` (pinocchio's
    RNEA of the reference's velocity and acceleration with gravity at the measured posture,
    the payload, and the URDF's joint damping), and small gains: kp N m/rad and kd
    N m s/rad for every joint (the order of the iCub's joint impedance)."""

    control: Literal["position", "torque"] = "position"
    kp: float = Field(default=10.0, ge=0, allow_inf_nan=False)
    kd: float = Field(default=1.0, ge=0, allow_inf_nan=False)
    feedforward: bool = True


class CameraSpec(_Strict):
    """A depth camera in the root frame: where it is, what it looks at, its image. The
    default stands in front of the robot, like a time-of-flight camera on a tripod."""

    position: Vec3 = (-1.0, 0.0, 0.55)
    look_at: Vec3 = (-0.35, 0.0, 0.0)
    width: int = Field(default=320, ge=8, le=4096)
    height: int = Field(default=240, ge=8, le=4096)
    vertical_fov_deg: float = Field(default=60.0, gt=1, lt=170)
    near: float = Field(default=0.1, gt=0)
    far: float = Field(default=3.0, gt=0)

    @model_validator(mode="after")
    def _near_before_far(self) -> CameraSpec:
        if self.near >= self.far:
            raise ValueError(f"near ({self.near} m) must be closer than far ({self.far} m)")
        if all(abs(a - b) < 1e-9 for a, b in zip(self.position, self.look_at)):
            raise ValueError("the camera looks at its own position")
        return self


class DepthNoiseSpec(_Strict):
    """Time-of-flight-like noise: Gaussian depth noise sigma = sigma0 + sigma_per_m2 * z^2
    (metres) and a fraction of pixels with no return."""

    sigma0: float = Field(default=0.002, ge=0)
    sigma_per_m2: float = Field(default=0.002, ge=0)
    dropout: float = Field(default=0.02, ge=0, lt=1)
    seed: int = Field(default=0, ge=0, le=2**32 - 1)  # numpy's seeds


class PerceptionSpec(_Strict):
    """How point clouds become obstacles: the camera (for rendered depth), its noise, the
    workspace box kept (root frame, metres), voxel and SDF resolution, table thickness."""

    camera: CameraSpec = Field(default_factory=CameraSpec)
    noise: DepthNoiseSpec = Field(default_factory=DepthNoiseSpec)
    workspace: tuple[Vec3, Vec3] = ((-0.8, -0.6, -0.15), (0.15, 0.6, 0.6))
    voxel: float = Field(default=0.01, gt=0, le=0.5)  # metres; beyond half a metre nothing is resolved
    sdf_spacing: float = Field(default=0.01, gt=0, le=0.5)
    table_thickness: float = Field(default=0.03, gt=0)
    robot_margin: float = Field(default=0.02, ge=0)

    @model_validator(mode="after")
    def _workspace_ordered(self) -> PerceptionSpec:
        lo, hi = self.workspace
        if any(a >= b for a, b in zip(lo, hi)):
            raise ValueError(f"workspace lower corner {lo} must be below the upper corner {hi}")
        return self


MAX_YAML_BYTES = 2_000_000  # a scene of a thousand obstacles is about 0.1 MB


class _StrictLoader(yaml.SafeLoader):
    """YAML's safe loader, refusing a key given twice in one mapping (YAML keeps the last)."""


def _mapping_without_duplicates(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            twice = key in seen
        except TypeError:  # an unhashable key: construct_mapping says so
            break
        if twice:
            raise yaml.constructor.ConstructorError(None, None, f"the key {key!r} is given twice",
                                                    key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping_without_duplicates)


def read_yaml(path: str | Path, what: str):
    """The parsed YAML of a file, or a PlannerInputError naming it (`what`: for the message):
    UTF-8 text of at most MAX_YAML_BYTES, no key given twice in a mapping."""
    path = Path(path)
    if not path.is_file():
        raise PlannerInputError(f"no such {what} file", file=str(path))
    size = path.stat().st_size
    if size > MAX_YAML_BYTES:
        raise PlannerInputError(f"the file has {size / 1e6:.1f} MB; a {what} file may have at most "
                                f"{MAX_YAML_BYTES / 1e6:.0f} MB", file=str(path))
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PlannerInputError(f"not UTF-8 text (byte {exc.start}): a {what} file is YAML",
                                file=str(path)) from None
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 (a safe loader)
    except yaml.YAMLError as exc:
        raise PlannerInputError(f"not valid YAML: {exc}", file=str(path)) from None
    except RecursionError:
        raise PlannerInputError("not a scene: its YAML is nested too deeply", file=str(path)) from None


def load_weights(path: str | Path) -> dict[str, float]:
    """Factor weights from a YAML file: `{weights: {family: value}}` or a plain mapping."""
    raw = read_yaml(path, "weights")
    raw = raw.get("weights", raw) if isinstance(raw, dict) else raw
    if not isinstance(raw, dict):
        raise PlannerInputError("weights must be a mapping family -> value", file=str(path), field="weights")
    return {str(name): check_weight(value, f"weights.{name}", str(path)) for name, value in raw.items()}


def check_weight(value, field: str, file: str | None = None) -> float:
    """A factor weight as a float: a finite number >= 0, else the input error naming `field`."""
    if not isinstance(value, numbers.Real) or not math.isfinite(value) or value < 0:
        raise PlannerInputError(f"must be a finite number >= 0, got {value!r}", file=file, field=field)
    return float(value)


MAX_OBSTACLE_SPEED = 0.5  # m/s: a moving obstacle the camera (30 Hz) sees move < 2 cm a frame


class MotionSpec(_Strict):
    """How an obstacle moves for `duration` seconds from its event on, as a rigid translation
    (its orientation kept), from where it is then (root frame, metres): it slides at
    `velocity` (m/s), or it swings as a pendulum bob about `pivot` round `axis` (unit), let go
    at rest `amplitude` (rad) out: it is turned about the axis (right hand) by amplitude x
    (1 - cos(2 pi tau / period)), tau the time since the event (s), so it passes its lowest
    point at a quarter period and is `amplitude` out on the other side at half of one."""

    obstacle: str
    duration: float = Field(gt=0)
    velocity: Vec3 | None = None
    pivot: Vec3 | None = None
    axis: Vec3 | None = None
    amplitude: float | None = Field(default=None, gt=0, le=math.pi / 2)
    period: float | None = Field(default=None, gt=0)

    @field_validator("axis")
    @classmethod
    def _unit_axis(cls, v: Vec3 | None, info) -> Vec3 | None:
        return None if v is None else _unit(v, info.field_name)

    @model_validator(mode="after")
    def _slide_or_swing(self) -> MotionSpec:
        swing = (self.pivot, self.axis, self.amplitude, self.period)
        if (self.velocity is None) == all(x is None for x in swing):
            raise ValueError("a motion either slides (`velocity`) or swings (`pivot`, `axis`, `amplitude`, "
                             "`period`)")
        if self.velocity is None and any(x is None for x in swing):
            raise ValueError("a swing needs `pivot`, `axis`, `amplitude` and `period`")
        if self.velocity is not None and math.sqrt(sum(v * v for v in self.velocity)) > MAX_OBSTACLE_SPEED:
            raise ValueError(f"a slide faster than {MAX_OBSTACLE_SPEED} m/s: {list(self.velocity)}")
        return self


class EventSpec(_Strict):
    """A change of the world mid-reach: at time `t` (s from the start of the reach) an
    obstacle appears (`add`), one is taken away (`remove`, by name), one starts to move
    (`move`), or the target moves to `target` (root frame, metres)."""

    t: float = Field(ge=0, allow_inf_nan=False)
    add: Obstacle | None = None
    target: Vec3 | None = None
    remove: str | None = None
    move: MotionSpec | None = None

    @model_validator(mode="after")
    def _one_change(self) -> EventSpec:
        if sum(x is not None for x in (self.add, self.target, self.remove, self.move)) != 1:
            raise ValueError("an event either adds an obstacle (`add`), removes one (`remove`), moves one "
                             "(`move`) or moves the target (`target`)")
        return self


class Scene(_Strict):
    """A reach scene: robot, target, obstacles and planning horizon (root frame, SI units)."""

    name: str
    description: str = ""
    robot: RobotSpec
    target: TargetSpec
    obstacles: list[Obstacle] = Field(default_factory=list, max_length=1000)
    planning: PlanningSpec = Field(default_factory=PlanningSpec)
    simulation: SimulationSpec = Field(default_factory=SimulationSpec)
    perception: PerceptionSpec = Field(default_factory=PerceptionSpec)
    events: list[EventSpec] = Field(default_factory=list)
    weights: dict[str, float] | Path | None = None
    source: Path | None = Field(default=None, exclude=True)

    @model_validator(mode="after")
    def _unique_obstacles(self) -> Scene:
        names = [o.name for o in self.obstacles]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"obstacle names must be unique, repeated: {sorted(dup)}")
        return self

    @property
    def source_file(self) -> str | None:
        """The scene file as input errors name it (None for a scene built in Python)."""
        return str(self.source) if self.source else None

    @classmethod
    def load(cls, path: str | Path) -> Scene:
        """Read and validate a scene file; relative paths in it become relative to the file."""
        path = Path(path)
        raw = read_yaml(path, "scene")
        if not isinstance(raw, dict):
            raise PlannerInputError("a scene must be a YAML mapping", file=str(path))
        return cls.from_dict(raw, source=path)

    @classmethod
    def from_dict(cls, raw: dict, source: Path | None = None) -> Scene:
        """Validate a scene given as a dict (as read from YAML)."""
        where = str(source) if source else "<scene>"
        try:
            scene = cls.model_validate({**raw, "source": source})
        except ValidationError as exc:
            err = exc.errors()[0]
            field = ".".join(str(p) for p in err["loc"]) or "(top level)"
            msg = err["msg"].removeprefix("Value error, ")
            more = f" (and {len(exc.errors()) - 1} more)" if len(exc.errors()) > 1 else ""
            raise PlannerInputError(msg + more, file=where, field=field) from None
        scene.check_approach()
        scene.check_grasp_object()
        return scene._resolve_paths()

    def check_grasp_object(self) -> None:
        """A `target.object` names an obstacle of this scene that has a mass and is a box,
        cylinder or sphere (the shapes the grasp module knows); the input error names the
        field."""
        name = self.target.object
        if name is None:
            return
        obj = next((o for o in self.obstacles if o.name == name), None)
        if obj is None:
            raise PlannerInputError(f"no obstacle named {name!r} to grasp (obstacles: "
                                    f"{', '.join(o.name for o in self.obstacles) or 'none'})",
                                    file=self.source_file, field="target.object")
        if not isinstance(obj, (BoxObstacle, CylinderObstacle, SphereObstacle)):
            raise PlannerInputError(f"{name!r} is a {obj.type}: only boxes, cylinders and spheres can be "
                                    "grasped", file=self.source_file, field="target.object")
        if obj.mass is None:
            raise PlannerInputError(f"{name!r} has no mass: a grasp lifts a free body; give it "
                                    "`mass` (kg)", file=self.source_file, field="target.object")

    def require_position_target(self, what: str) -> None:
        """Refuse a grasp target (`target.object`, not yet turned into a position) where
        `what` needs a point to reach."""
        if self.target.position is None:
            raise PlannerInputError(f"{what} needs a target position; target.object {self.target.object!r} "
                                    "is a grasp: run `fgplan grasp` (or planning.grasp.grasp_scene)",
                                    file=self.source_file, field="target.object")

    def check_approach(self) -> None:
        """A `target.approach` needs `robot.approach_axis` (the planner and the check align the
        one with the other); the input error names the missing field."""
        if self.target.approach is not None and self.robot.approach_axis is None:
            raise PlannerInputError("target.approach needs the end effector frame's axis to align with it",
                                    file=self.source_file, field="robot.approach_axis")
        if self.target.closing is not None and self.robot.closing_axis is None:
            raise PlannerInputError("target.closing needs the end effector frame's axis to align with it",
                                    file=self.source_file, field="robot.closing_axis")

    def _resolve_paths(self) -> Scene:
        base = self.source.parent if self.source else Path.cwd()
        obstacles = []
        for i, obs in enumerate(self.obstacles):
            if isinstance(obs, (MeshObstacle, PointCloudObstacle)):
                file = obs.file if obs.file.is_absolute() else base / obs.file
                if not file.is_file():
                    raise PlannerInputError(
                        f"file {obs.file} not found",
                        file=str(self.source),
                        field=f"obstacles.{i}.file",
                    )
                obs = obs.model_copy(update={"file": file})
            obstacles.append(obs)
        weights = self.weights
        if isinstance(weights, Path):
            weights = weights if weights.is_absolute() else base / weights
            load_weights(weights)  # errors name the file now, not at planning time
        robot = self.robot
        if robot.urdf is not None and not robot.urdf.is_absolute():
            robot = robot.model_copy(update={"urdf": base / robot.urdf})
        return self.model_copy(update={"obstacles": obstacles, "robot": robot, "weights": weights})

    def with_updates(self, **planning: object) -> Scene:
        """A copy with some `planning` fields replaced (None values are ignored)."""
        changes = {k: v for k, v in planning.items() if v is not None}
        if not changes:
            return self
        data = self.planning.model_dump() | changes
        try:
            new_planning = PlanningSpec.model_validate(data)
        except ValidationError as exc:
            err = exc.errors()[0]
            raise PlannerInputError(
                err["msg"], field="planning." + ".".join(str(p) for p in err["loc"])
            ) from None
        return self.model_copy(update={"planning": new_planning})

    def family_weights(self) -> dict[str, float]:
        """The factor weights the scene sets: its `weights` mapping, or the mapping in the
        YAML file it names (as `fgplan learn` writes: a top-level `weights:` key)."""
        if self.weights is None:
            return {}
        if isinstance(self.weights, dict):
            return dict(self.weights)
        return load_weights(self.weights)

    def without_obstacles(self) -> Scene:
        """A copy with no obstacles (the seed's Fig. 6 ablation plans in this one)."""
        return self.model_copy(update={"obstacles": []})
