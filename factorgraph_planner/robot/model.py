"""The robot: a pinocchio model reduced to the planned joints, its limits and link geometry.

Frames: everything is expressed in the model's root frame (for the iCub `root_link`: x
backward, y to the robot's right, z up). Units: metres, radians, seconds.
Style follows pinocchio: an immutable `model` plus a scratch `data`.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pinocchio as pin

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.robot.descriptions import description_urdf
from factorgraph_planner.robot.hand import GEOMETRY_VERSION as HAND_GEOMETRY_VERSION
from factorgraph_planner.robot.link_geometry import LinkGeometry, robot_links
from factorgraph_planner.scene import DEFAULT_ACCELERATION_LIMIT, DEFAULT_VELOCITY_LIMIT, RobotSpec

# joint-torque limits (N m) by joint family, for URDFs whose `effort` is a placeholder (the
# iCub's say 50000): the planner's torque family and the simulator's motors both use these
TORQUE_LIMITS = {"torso": 60.0, "shoulder": 40.0, "elbow": 20.0, "wrist": 8.0}
DEFAULT_TORQUE_LIMIT = 20.0  # N m, a joint of no listed family
PLACEHOLDER_EFFORT = 1e4  # N m: a URDF effort at or above this (or <= 0) is not a real limit
PLACEHOLDER_VELOCITY = 1e3  # rad/s: a URDF velocity limit at or above this (or <= 0) is not a real one
# rad: how far past a joint limit a trajectory to execute may go (interpolation and
# rounding; the exact check of a plan allows none)
EXECUTABLE_TOLERANCE_RAD = 1e-3


def torque_limits(names: list[str], efforts: np.ndarray) -> np.ndarray:
    """Per joint (N m): the URDF's `effort` where it is a real value, else `TORQUE_LIMITS` by
    the joint's family (a name containing torso, shoulder, elbow or wrist)."""
    out = []
    for name, effort in zip(names, efforts):
        if np.isfinite(effort) and 0 < effort < PLACEHOLDER_EFFORT:
            out.append(float(effort))
        else:
            out.append(next((v for k, v in TORQUE_LIMITS.items() if k in name), DEFAULT_TORQUE_LIMIT))
    return np.array(out)


def resolve_urdf(model_name: str | None, urdf: Path | None,
                 description: str | None = None) -> tuple[Path, list[str]]:
    """The URDF file and the package directories that resolve its `package://` paths: a
    file (`urdf`), a robot description by name (`descriptions.DESCRIPTIONS`), or an
    icub-models model."""
    if description is not None:
        urdf = description_urdf(description)
    if urdf is not None:
        urdf = Path(urdf)
        if not urdf.is_file():
            raise PlannerInputError(f"URDF {urdf} not found", field="robot.urdf")
        # package://NAME/... is looked up in the ancestors of the URDF file
        return urdf, [str(p) for p in urdf.resolve().parents]
    import icub_models

    names = icub_models.get_robot_names()
    if model_name not in names:
        raise PlannerInputError(
            f"unknown icub-models model {model_name!r}; known: {', '.join(sorted(names))}",
            field="robot.model",
        )
    path = Path(icub_models.get_model_file(model_name))
    # share/iCub/robots/<name>/model.urdf; meshes are package://iCub/meshes/...
    share = path.parents[3]
    return path, [str(share)]


def _add_frame(full: pin.Model, name: str, parent: str, xyz: np.ndarray, rpy: np.ndarray) -> None:
    """Add the operational frame `name` to `full`, fixed in its frame `parent` at parent_M_name
    = (rpy, xyz); input errors name robot.frames.<name>."""
    if full.existFrame(name):
        raise PlannerInputError(f"the model already has a frame {name!r}", field=f"robot.frames.{name}")
    if not full.existFrame(parent):
        raise PlannerInputError(f"unknown parent frame {parent!r}", field=f"robot.frames.{name}.parent")
    pid = full.getFrameId(parent)
    pf = full.frames[pid]
    local = pin.SE3(pin.rpy.rpyToMatrix(*np.asarray(rpy, float)), np.asarray(xyz, float))
    full.addFrame(pin.Frame(name, pf.parentJoint, pid, pf.placement * local, pin.FrameType.OP_FRAME))


class Robot:
    """A robot model reduced to `joints`; other joints locked at `fixed` (default 0 rad).

    Gives forward kinematics and Jacobians of any frame (`LOCAL_WORLD_ALIGNED`: linear
    velocity of the frame origin in the root frame), position limits from the URDF,
    velocity and acceleration limits from the scene, torque limits (`torque_limits`), the
    collision meshes of every link, and a `payload_kg` point mass held at the end effector's
    frame origin (it counts in the dynamics, not in the geometry).
    """

    def __init__(
        self,
        joints: list[str],
        *,
        model: str | None = "iCubGazeboV2_5",
        urdf: Path | None = None,
        fixed: dict[str, float] | None = None,
        velocity_limits: list[float] | None = None,
        end_effector: str = "l_hand",
        acceleration_limits: list[float] | None = None,
        payload_kg: float = 0.0,
        description: str | None = None,
        frames: dict[str, tuple[str, np.ndarray, np.ndarray]] | None = None,
        hand: str | None = None,
    ):
        self.urdf_path, self.package_dirs = resolve_urdf(model, urdf, description)
        try:
            full = pin.buildModelFromUrdf(str(self.urdf_path))
        except (RuntimeError, ValueError) as exc:
            raise PlannerInputError(f"{self.urdf_path.name} is not a URDF pinocchio can read: "
                                    f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}",
                                    field="robot.urdf") from None
        fixed = dict(fixed or {})
        for i, name in enumerate(joints):
            if not full.existJointName(name):
                raise PlannerInputError(
                    f"unknown joint {name!r} (not in {self.urdf_path.name})",
                    field=f"robot.joints.{i}",
                )
            if full.joints[full.getJointId(name)].nq != 1:
                raise PlannerInputError(f"joint {name!r} is not a 1-dof joint", field=f"robot.joints.{i}")
        for name in fixed:
            if not full.existJointName(name):
                raise PlannerInputError(f"unknown joint {name!r}", field=f"robot.fixed.{name}")
        # the joints not planned are held: at the scene's value, else at 0 within the limits
        # (the iCub's r_elbow cannot be at 0: PyBullet held it at its 0.26 rad limit while
        # the planner's model had 0, and the torso pitch felt the difference)
        q_lock = np.clip(pin.neutral(full), full.lowerPositionLimit, full.upperPositionLimit)
        for name, value in fixed.items():
            k = full.idx_qs[full.getJointId(name)]
            lo, hi = full.lowerPositionLimit[k], full.upperPositionLimit[k]
            if not (np.isfinite(value) and lo - 1e-9 <= value <= hi + 1e-9):
                raise PlannerInputError(
                    f"held at {value} rad, outside the joint's limits [{lo:.4f}, {hi:.4f}]",
                    field=f"robot.fixed.{name}",
                )
            q_lock[k] = value
        self.hand = hand  # a hand with fingers mounted on the arm (`robot.hand`), its pre-shape's geometry
        if hand is not None:
            from factorgraph_planner.robot.hand import HANDS, MOUNT_PARENT

            if hand not in HANDS or not full.existFrame(MOUNT_PARENT):
                raise PlannerInputError(f"no hand {hand!r} for this robot (known: {', '.join(HANDS)}, "
                                        f"mounted on a frame {MOUNT_PARENT!r})", field="robot.hand")
        self.extra_frames = dict(frames or {})
        for name, (parent, xyz, rpy) in self.extra_frames.items():
            _add_frame(full, name, parent, xyz, rpy)
        locked = [full.getJointId(n) for n in full.names[1:] if n not in joints]
        # the collision geometry waits for `links` (and mostly comes from the cache)
        self.model = pin.buildReducedModel(full, locked, q_lock)
        self.data = self.model.createData()
        self.full_model = full
        self.q_locked = q_lock  # every joint of the full model, the held ones at their values
        self.locked_joints = locked  # the full model's ids of the joints held at q_locked
        self.joint_names = list(joints)
        # reduced model keeps joint order of the URDF tree; map scene order <-> model order
        model_order = [self.model.getJointId(n) for n in joints]
        self._idx = np.array([self.model.idx_qs[j] for j in model_order])
        self.nq = len(joints)
        if not self.model.existFrame(end_effector):
            raise PlannerInputError(
                f"unknown frame {end_effector!r} (not in {self.urdf_path.name})",
                field="robot.end_effector",
            )
        self.end_effector = end_effector
        self.lower = self.model.lowerPositionLimit[self._idx].copy()
        self.upper = self.model.upperPositionLimit[self._idx].copy()
        if velocity_limits is None:  # the URDF's where real (the reduced model keeps them)
            urdf = self.model.velocityLimit[self._idx]
            real = np.isfinite(urdf) & (urdf > 0) & (urdf < PLACEHOLDER_VELOCITY)
            velocity_limits = np.where(real, urdf, DEFAULT_VELOCITY_LIMIT)
        self.velocity_limit = np.asarray(velocity_limits, dtype=float)
        acc = [DEFAULT_ACCELERATION_LIMIT] * self.nq if acceleration_limits is None else acceleration_limits
        self.acceleration_limit = np.asarray(acc, dtype=float)
        self.torque_limit = torque_limits(self.joint_names, self.model.effortLimit[self._idx])
        self.payload_kg = float(payload_kg)
        if not (np.isfinite(self.payload_kg) and self.payload_kg >= 0):
            raise PlannerInputError(f"must be finite and >= 0 kg, got {payload_kg}", field="robot.payload_kg")
        if self.payload_kg > 0:  # a point mass at the end effector's origin, on its joint's body
            frame = self.model.frames[self.model.getFrameId(end_effector)]
            self.model.inertias[frame.parentJoint] += frame.placement.act(
                pin.Inertia(self.payload_kg, np.zeros(3), np.zeros((3, 3))))
            self.data = self.model.createData()
        # frames and a hand count only when given: a robot without them keeps the fingerprint
        # (and the cached geometry) it had before they existed
        frames_key = repr(sorted((k, p, np.round(x, 9).tolist(), np.round(r, 9).tolist())
                                 for k, (p, x, r) in self.extra_frames.items())) if self.extra_frames else ""
        self.fingerprint = hashlib.sha1(
            self.urdf_path.read_bytes() + repr((sorted(joints), np.round(q_lock, 9).tolist())).encode()
            + frames_key.encode() + (f"hand={hand}:{HAND_GEOMETRY_VERSION}".encode() if hand else b"")
        ).hexdigest()[:16]
        self._links: list[LinkGeometry] | None = None

    @classmethod
    def from_spec(cls, spec: RobotSpec, source: Path | None = None) -> Robot:
        """The robot a scene's `robot:` section describes (errors name `source`, the file)."""
        try:
            return cls(
                spec.joints,
                model=None if spec.urdf or spec.description else spec.model,
                urdf=spec.urdf,
                description=spec.description,
                fixed=spec.fixed,
                velocity_limits=spec.velocity_limits(),
                end_effector=spec.end_effector,
                acceleration_limits=spec.acceleration_limits(),
                payload_kg=spec.payload_kg,
                frames={k: (f.parent, np.array(f.position), np.array(f.rpy)) for k, f in spec.frames.items()},
                hand=spec.hand,
            )
        except PlannerInputError as exc:
            raise exc.in_file(str(source) if source else None) from None

    # --- configuration order -------------------------------------------------------------
    def to_model_q(self, q: np.ndarray) -> np.ndarray:
        """Scene-order joint vector (radians) -> the reduced model's configuration vector."""
        out = np.empty(self.model.nq)
        out[self._idx] = q
        return out

    def from_model_v(self, v: np.ndarray) -> np.ndarray:
        """Columns/entries in the reduced model's order -> scene order (last axis)."""
        return v[..., self._idx]

    # --- kinematics ----------------------------------------------------------------------
    def frame_placement(self, q: np.ndarray, frame: str | None = None) -> pin.SE3:
        """root_M_frame at configuration q (scene order)."""
        fid = self.model.getFrameId(frame or self.end_effector)
        pin.framesForwardKinematics(self.model, self.data, self.to_model_q(q))
        return self.data.oMf[fid]

    def frame_position(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """Origin of `frame` in the root frame (metres)."""
        return self.frame_placement(q, frame).translation.copy()

    def frame_jacobian(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """6 x n Jacobian of `frame`, LOCAL_WORLD_ALIGNED (linear rows first), scene order."""
        fid = self.model.getFrameId(frame or self.end_effector)
        J = pin.computeFrameJacobian(self.model, self.data, self.to_model_q(q), fid, pin.LOCAL_WORLD_ALIGNED)
        return self.from_model_v(J)

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Boolean per joint: lower <= q <= upper."""
        return (q >= self.lower - tol) & (q <= self.upper + tol)

    def check_executable(self, joint_names, q: np.ndarray, tol: float = EXECUTABLE_TOLERANCE_RAD) -> None:
        """Refuse (PlannerInputError naming the field) joint positions q (N, n) in
        `joint_names` order that this robot cannot be commanded to: other joints than its
        planned ones, or a position outside a joint's limits by more than `tol` (rad)."""
        if list(joint_names) != list(self.joint_names):
            raise PlannerInputError(f"its joints {list(joint_names)} differ from the scene's "
                                    f"{self.joint_names}", field="joint_names")
        bad = ~self.within_limits(q, tol)
        if bad.any():
            k, j = (int(i) for i in np.argwhere(bad)[0])
            samples = int(bad.any(axis=1).sum())
            raise PlannerInputError(
                f"joint {self.joint_names[j]} at {q[k, j]:.6g} rad at sample {k}, outside its limits "
                f"[{self.lower[j]:.4f}, {self.upper[j]:.4f}] ({samples} samples outside a limit)", field="q")

    # --- geometry ------------------------------------------------------------------------
    @property
    def links(self) -> list[LinkGeometry]:
        """Collision meshes of all links (moving and fixed), in their joint frames, with
        their hulls and bounding spheres (`link_geometry.robot_links`: cached on disk)."""
        if self._links is None:
            self._links = robot_links(self)
        return self._links

    @property
    def moving_links(self) -> list[LinkGeometry]:
        """Links moved by at least one planned joint."""
        return [lk for lk in self.links if lk.joint_id > 0]

    def summary(self) -> str:
        """One paragraph: model, planned joints with limits, end effector."""
        rows = [
            f"  {n:18s} [{lo:+.3f}, {hi:+.3f}] rad, |v| <= {v:.2f} rad/s"
            for n, lo, hi, v in zip(self.joint_names, self.lower, self.upper, self.velocity_limit)
        ]
        return (
            f"{self.urdf_path.parent.name}: {self.nq} planned joints, "
            f"{len(self.moving_links)} moving links, end effector {self.end_effector}\n" + "\n".join(rows)
        )
