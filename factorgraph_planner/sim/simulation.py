"""PyBullet runs the iCub: execute a dense trajectory, measure it, render it.

A headless (DIRECT) world built from a scene: the iCub from its URDF with a fixed base, its
root frame placed `root_height` metres above a floor (world frame = root frame shifted up,
same axes), fixed links merged and every body given pinocchio's inertia (`_pybullet_urdf`),
the obstacles as static bodies (free ones, with their friction, when the scene gives them
a mass), the target as a small red ball without collision, and with `robot.hand` the mk3
hand's fingers (`sim.hand`), which hold their `finger_command` and close by the synergy
(`Simulation.hold(closing=True)`).
Planned joints follow the trajectory under position control (gains and force limits below,
not teleporting) or, with `simulation.control: torque`, under small-gain PD torques with
the plan's inverse dynamics as feedforward; the other joints hold the robot's held values.
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Self

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.extras import load
from factorgraph_planner.robot.dynamics import RobotDynamics
from factorgraph_planner.robot.hand import FINGER_SPEED, FINGER_TORQUE, MOUNT_PARENT, FingerJoint, synergy
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.scene import (
    BoxObstacle,
    CylinderObstacle,
    MeshObstacle,
    Scene,
    SimulationSpec,
    SphereObstacle,
)
from factorgraph_planner.sim.hand import merge_hand
from factorgraph_planner.trajectory import Trajectory

pb = load("sim", "pybullet", "simulation in PyBullet")

PHYSICS_DT = 1.0 / 480.0  # s
# the picture camera (`Simulation._framed_view`): vertical field of view, and where it stands
# relative to the reach (degrees about the vertical from the base-to-target direction, above)
CAMERA_FOV_DEG = 50.0
CAMERA_AZIMUTH_DEG = 70.0
CAMERA_ELEVATION_DEG = 20.0
# the overlay picture: every OVERLAY_EVERY-th recorded frame (and the last) rendered again
# at OVERLAY_SIZE (TinyRenderer: 0.32 s a frame at 960 x 720, 0.13 s at 480 x 360)
OVERLAY_EVERY = 3
OVERLAY_SIZE = (960, 720)
_POSITION = SimulationSpec(control="position")  # how `hold` keeps the arm still
HAND_SOLVER_ITERATIONS = 150  # PyBullet's default 50 let 8 of 36 closings drop the object
HAND_FRICTION = 1.0  # Coulomb friction of the mk3 hand's links (silicone fingertips)
TORQUE_STABILITY = 0.5  # a torque step's share of the explicit PD's stability limit (`torque_substeps`)
INERTIA_SAMPLES = 10  # configurations of a trajectory whose joint inertias bound the torque step
POSITION_GAIN = 0.4  # PyBullet position-control gains (error-reduction form)
VELOCITY_GAIN = 1.0


def _downsampled(img: np.ndarray, mask: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """An image (H, W, 3) and its mask made (size[1], size[0]): the image by area averaging
    (PIL), the mask by nearest neighbour."""
    from PIL import Image

    small = np.asarray(Image.fromarray(img).resize(size, Image.Resampling.BOX))
    small_mask = np.asarray(Image.fromarray(mask).resize(size, Image.Resampling.NEAREST))
    return small, small_mask


@contextmanager
def _quiet():
    """Silence PyBullet's C-level prints (URDF importer warnings) on stdout."""
    fd = os.dup(1)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(fd, 1)
            os.close(fd)


def _pybullet_urdf(robot: Robot, hand: bool = False) -> Path:
    """A copy of the robot's URDF for PyBullet, loaded without URDF_MERGE_FIXED_LINKS:
    package:// and relative mesh paths made absolute, the links attached by fixed joints merged into their
    parents here (`_merge_fixed_links`), and every body's inertia the one pinocchio's model
    has (`_pinocchio_inertials`, the payload included), so the simulated robot has the
    planner's dynamics (gravity torques agree with `RobotDynamics`; a test pins it).

    PyBullet's own merging of fixed links drops the merged links' inertial origins: the
    iCub's chest had its centre of mass 8 cm off and the torso pitch a 3.2 N m gravity
    torque pinocchio does not have. Without merging, the iCub's 180 frame links exceed
    what PyBullet can report link states for."""
    tree = ET.parse(robot.urdf_path)
    root = tree.getroot()
    _merge_fixed_links(root, keep={robot.end_effector, MOUNT_PARENT} if hand else {robot.end_effector})
    inertials = _pinocchio_inertials(robot)
    for link in root.iter("link"):
        name = link.get("name")
        if name == robot.full_model.frames[1].name:
            continue  # the fixed base: its inertia does not matter
        for old in link.findall("inertial"):
            link.remove(old)
        mass, com, inertia = inertials.get(name, (1e-6, np.zeros(3), np.eye(3) * 1e-9))
        _add_inertial(link, mass, com, inertia)
    for mesh in root.iter("mesh"):
        fn = mesh.get("filename", "")
        if fn.startswith("package://"):
            rel = fn[len("package://") :]
            for base in robot.package_dirs:
                if (Path(base) / rel).is_file():
                    mesh.set("filename", str(Path(base) / rel))
                    break
        elif fn and not Path(fn).is_absolute():  # relative to the URDF, which the copy leaves
            mesh.set("filename", str(robot.urdf_path.resolve().parent / fn))
    if hand:  # after the inertials: the hand's links keep their own
        merge_hand(root, robot.package_dirs)
    out = Path(tempfile.gettempdir()) / (f"fgp_{robot.fingerprint}_{robot.payload_kg:g}kg"
                                         f"{'_mk3' if hand else ''}_pybullet.urdf")
    tree.write(out)
    return out


def _origin(el: ET.Element | None) -> np.ndarray:
    """The 4x4 transform of a URDF <origin> (xyz m, rpy rad: fixed-axis roll, pitch, yaw)."""
    T = np.eye(4)
    if el is not None:
        T[:3, :3] = Rotation.from_euler("xyz", [float(v) for v in el.get("rpy", "0 0 0").split()]).as_matrix()
        T[:3, 3] = [float(v) for v in el.get("xyz", "0 0 0").split()]
    return T


def _set_origin(parent: ET.Element, T: np.ndarray) -> None:
    """Write transform T as `parent`'s <origin> element."""
    el = parent.find("origin")
    if el is None:
        el = ET.Element("origin")
        parent.insert(0, el)
    el.set("xyz", " ".join(f"{v:.12g}" for v in T[:3, 3]))
    el.set("rpy", " ".join(f"{v:.12g}" for v in Rotation.from_matrix(T[:3, :3]).as_euler("xyz")))


def _merge_fixed_links(root: ET.Element, keep: set[str]) -> None:
    """Remove every fixed joint of a URDF tree (in place), merging its child link into the
    parent: the child's visuals and collisions, and the joints it is the parent of, move to
    the parent with their origins composed. Links named in `keep` (the end effector, whose
    frame the simulator reads) stay. Inertials are dropped (pinocchio's merged ones replace
    them)."""
    links = {lk.get("name"): lk for lk in root.findall("link")}
    joints = root.findall("joint")
    by_parent: dict[str, list[ET.Element]] = {}
    for j in joints:
        by_parent.setdefault(j.find("parent").get("link"), []).append(j)
    for j in joints:
        child = j.find("child").get("link")
        if j.get("type") != "fixed" or child in keep:
            continue
        parent = j.find("parent").get("link")
        T = _origin(j.find("origin"))
        link = links.pop(child)
        for el in link.findall("visual") + link.findall("collision"):
            _set_origin(el, T @ _origin(el.find("origin")))
            links[parent].append(el)
        for sub in by_parent.pop(child, []):
            _set_origin(sub, T @ _origin(sub.find("origin")))
            sub.find("parent").set("link", parent)
            by_parent.setdefault(parent, []).append(sub)
        root.remove(link)
        root.remove(j)


def _pinocchio_inertials(robot: Robot) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """The inertia of the body of every moving joint of the full model (its child link and
    every link fixed to it; the payload on the end effector's body): link name ->
    (mass kg, centre of mass in the link's frame m, rotational inertia about it kg m^2)."""
    full = robot.full_model
    inertias = [pin.Inertia(body) for body in full.inertias]
    if robot.payload_kg > 0:
        frame = full.frames[full.getFrameId(robot.end_effector)]
        inertias[frame.parentJoint] += frame.placement.act(
            pin.Inertia(robot.payload_kg, np.zeros(3), np.zeros((3, 3))))
    out = {}
    for frame in full.frames:
        # the child link of joint j is the BODY frame whose parent frame is joint j's frame
        if frame.type == pin.FrameType.BODY and frame.parentJoint > 0 \
                and full.frames[frame.parentFrame].type == pin.FrameType.JOINT:
            body = inertias[frame.parentJoint]
            out[frame.name] = (float(body.mass), np.array(body.lever), np.array(body.inertia))
    return out


def _add_inertial(link: ET.Element, mass: float, com: np.ndarray, inertia: np.ndarray) -> None:
    """Append an <inertial> (mass kg, origin at com m, inertia kg m^2 about it) to `link`."""
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=" ".join(f"{v:.9g}" for v in com), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=f"{max(mass, 1e-6):.9g}")
    i = inertia
    ET.SubElement(inertial, "inertia", ixx=f"{i[0, 0]:.9g}", iyy=f"{i[1, 1]:.9g}", izz=f"{i[2, 2]:.9g}",
                  ixy=f"{i[0, 1]:.9g}", ixz=f"{i[0, 2]:.9g}", iyz=f"{i[1, 2]:.9g}")


def add_obstacle_body(c: int, obs, offset: np.ndarray) -> int:
    """A PyBullet body (in client c) of a scene's primitive or mesh obstacle, its pose the
    scene's shifted by `offset` (m); with a mass a free body with the scene's friction, else
    static. Returns the body id."""
    orn = Rotation.from_euler("xyz", obs.rpy).as_quat()
    pos = offset + np.asarray(obs.position)
    colour = [0.55, 0.4, 0.25, 1.0] if obs.name == "table" else [0.3, 0.5, 0.8, 1.0]
    if isinstance(obs, BoxObstacle):
        half = np.asarray(obs.size) / 2
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=colour, physicsClientId=c)
    elif isinstance(obs, SphereObstacle):
        col = pb.createCollisionShape(pb.GEOM_SPHERE, radius=obs.radius, physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_SPHERE, radius=obs.radius, rgbaColor=colour, physicsClientId=c)
    elif isinstance(obs, CylinderObstacle):
        col = pb.createCollisionShape(
            pb.GEOM_CYLINDER, radius=obs.radius, height=obs.length, physicsClientId=c
        )
        vis = pb.createVisualShape(
            pb.GEOM_CYLINDER, radius=obs.radius, length=obs.length, rgbaColor=colour, physicsClientId=c
        )
    elif isinstance(obs, MeshObstacle):
        scale = [obs.scale] * 3 if isinstance(obs.scale, float) else list(obs.scale)
        col = pb.createCollisionShape(
            pb.GEOM_MESH, fileName=str(obs.file), meshScale=scale, physicsClientId=c
        )
        vis = pb.createVisualShape(
            pb.GEOM_MESH, fileName=str(obs.file), meshScale=scale, rgbaColor=colour, physicsClientId=c
        )
    else:
        raise PlannerInputError(
            f"obstacle type {obs.type} cannot be simulated", field=f"obstacles.{obs.name}"
        )
    mass = getattr(obs, "mass", None) or 0.0  # 0: PyBullet's static body
    body = pb.createMultiBody(mass, col, vis, basePosition=pos, baseOrientation=orn, physicsClientId=c)
    if mass:
        pb.changeDynamics(body, -1, lateralFriction=obs.friction, rollingFriction=1e-4,
                          spinningFriction=1e-3, physicsClientId=c)
    return body


@dataclass
class SimulationRecord:
    """What happened: commanded and measured joints (rad), hand positions (root frame, m),
    and every step with a robot-obstacle contact."""

    t: np.ndarray
    q_cmd: np.ndarray
    q: np.ndarray
    hand: np.ndarray
    physics_hz: float | None = None  # the physics (and torque loop's) rate it ran at
    contact_steps: list[int] = field(default_factory=list)
    contact_bodies: dict[str, int] = field(default_factory=dict)
    frames: list[np.ndarray] = field(default_factory=list)
    frame_steps: list[int] = field(default_factory=list)
    masks: list[np.ndarray] = field(default_factory=list)
    # every OVERLAY_EVERY-th frame (and the last) again at the overlay's resolution
    # (`Simulation.overlay_size`), for the overlay picture
    overlay_frames: list[np.ndarray] = field(default_factory=list)
    overlay_masks: list[np.ndarray] = field(default_factory=list)

    def report(self, target: np.ndarray) -> dict:
        """Tracking errors (rad), final hand error (m), contacts."""
        err = np.abs(self.q - self.q_cmd)
        return {
            "tracking_error_max_rad": float(err.max()),
            "tracking_error_rms_rad": float(np.sqrt(np.mean(err**2))),
            "final_hand_error_m": float(np.linalg.norm(self.hand[-1] - target)),
            "contact_steps": len(self.contact_steps),
            "contact_bodies": dict(self.contact_bodies),
            "steps": len(self.t),
            "physics_hz": self.physics_hz,
        }


def execution_verdict(sim_report: dict, tolerance: float) -> dict:
    """`success` and `reason` of an execution's report (`SimulationRecord.report`): no
    contact with anything, and the hand within `tolerance` (m) of the target at the end;
    the reason names what failed (None when nothing did)."""
    failed = []
    if sim_report["contact_steps"]:
        bodies = ", ".join(f"{k}: {v}" for k, v in sim_report["contact_bodies"].items())
        failed.append(f"contact at {sim_report['contact_steps']} steps ({bodies})")
    err = sim_report["final_hand_error_m"]
    if not (np.isfinite(err) and err <= tolerance):
        failed.append(f"final hand error {err * 100:.2f} cm exceeds the tolerance {tolerance * 100:.2f} cm")
    return {"success": not failed, "reason": "; ".join(failed) or None}


def torque_substeps(dt: float, kp: float, kd: float, inertia: float) -> int:
    """Physics steps per control step of `dt` s under torque control with gains kp (N m/rad)
    and kd (N m s/rad), for the lightest joint's `inertia` (kg m^2, the smallest diagonal
    entry of the joint-space mass matrix). PyBullet applies a commanded torque unchanged over
    its step, so the PD is an explicit integrator there: stable only for steps below
    2 I / kd and 2 sqrt(I / kp). Each step is kept within `TORQUE_STABILITY` of both (the
    iiwa's wrist, 0.001 kg m^2, with kd 1 needs 1 kHz, as its real torque loop runs)."""
    limits = [2.0 * inertia / kd] if kd > 0 else []
    limits += [2.0 * np.sqrt(inertia / kp)] if kp > 0 else []
    if not limits:
        return 1
    return max(1, int(np.ceil(dt / (TORQUE_STABILITY * min(limits)))))


class PyBulletClient:
    """A PyBullet connection (`self.client`, set by the subclass) that `close` ends, also on
    leaving a `with` block."""

    client: int

    def close(self) -> None:
        """Disconnect from PyBullet."""
        if pb.isConnected(self.client):
            pb.disconnect(self.client)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Simulation(PyBulletClient):
    """A PyBullet world of one scene. Positions in and out are in the robot's root frame."""

    def __init__(
        self,
        scene: Scene,
        robot: Robot,
        root_height: float | None = None,
        image_size: tuple[int, int] = (480, 360),
        overlay_size: tuple[int, int] = OVERLAY_SIZE,
        hand: bool | None = None,
    ):
        scene.require_position_target("simulation")
        hand = robot.hand is not None if hand is None else hand
        self.scene = scene
        self.robot = robot
        self.h = float(scene.robot.root_height if root_height is None else root_height)
        self.offset = np.array([0.0, 0.0, self.h])
        self.client = pb.connect(pb.DIRECT)
        c = self.client
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setTimeStep(PHYSICS_DT, physicsClientId=c)
        floor = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        self.floor = pb.createMultiBody(0, floor, physicsClientId=c)
        with _quiet():
            self.body = pb.loadURDF(
                str(_pybullet_urdf(robot, hand)),
                useFixedBase=True,
                flags=pb.URDF_USE_INERTIA_FROM_FILE,  # else PyBullet recomputes inertias from the shapes
                physicsClientId=c,
            )
        # place root_link's frame (not its inertial frame) at the offset
        inertial_pos, inertial_orn = pb.getDynamicsInfo(self.body, -1, physicsClientId=c)[3:5]
        pb.resetBasePositionAndOrientation(
            self.body, self.offset + np.asarray(inertial_pos), inertial_orn, physicsClientId=c
        )
        self.joint_index: dict[str, int] = {}
        self.fingers: list[FingerJoint] = []  # the mk3 hand's joints (`hand`), driven by the synergy
        for j in range(pb.getNumJoints(self.body, physicsClientId=c)):
            info = pb.getJointInfo(self.body, j, physicsClientId=c)
            if info[2] == pb.JOINT_REVOLUTE:
                name = info[1].decode()
                if hand and not robot.full_model.existJointName(name):
                    self.fingers.append(synergy(name, j, info[8], info[9]))
                else:
                    self.joint_index[name] = j
        missing = [n for n in robot.joint_names if n not in self.joint_index]
        if missing:
            raise PlannerInputError(f"joints {missing} not movable in PyBullet's model", field="robot.joints")
        self.planned = [self.joint_index[n] for n in robot.joint_names]
        self.held = {
            j: float(robot.q_locked[robot.full_model.idx_qs[robot.full_model.getJointId(n)]])
            for n, j in self.joint_index.items()
            if n not in robot.joint_names
        }
        self.forces = [float(f) for f in robot.torque_limit]  # N m: the planner's torque limits (robot.py)
        self.control = scene.simulation
        self._qdd: tuple[Trajectory, np.ndarray] | None = None  # (trajectory, its accelerations)
        self.damping = np.array([pb.getJointInfo(self.body, j, physicsClientId=c)[6] for j in self.planned])
        self.hand_link = next(
            (
                j
                for j in range(pb.getNumJoints(self.body, physicsClientId=c))
                if pb.getJointInfo(self.body, j, physicsClientId=c)[12].decode() == robot.end_effector
            ),
            None,
        )
        self.obstacles = {self._add_obstacle(o): o.name for o in scene.obstacles}
        self.finger_command = {f.index: f.open for f in self.fingers}  # rad, what the fingers hold
        for j in self.fingers:
            pb.resetJointState(self.body, j.index, j.open, 0.0, physicsClientId=c)
        if self.fingers:  # the hand grips by friction (PyBullet's default 0.5 for links)
            pb.setPhysicsEngineParameter(numSolverIterations=HAND_SOLVER_ITERATIONS, physicsClientId=c)
            mount = next(j for j in range(pb.getNumJoints(self.body, physicsClientId=c))
                         if pb.getJointInfo(self.body, j, physicsClientId=c)[12].decode() == MOUNT_PARENT)
            for j in [mount] + [f.index for f in self.fingers]:
                pb.changeDynamics(self.body, j, lateralFriction=HAND_FRICTION, physicsClientId=c)
        ball = pb.createVisualShape(pb.GEOM_SPHERE, radius=0.02, rgbaColor=[1, 0, 0, 1], physicsClientId=c)
        self.target_body = pb.createMultiBody(
            0, -1, ball, basePosition=self.offset + np.asarray(scene.target.position), physicsClientId=c
        )
        self.image_size = image_size
        if overlay_size[0] * image_size[1] != overlay_size[1] * image_size[0]:
            raise ValueError(f"the overlay's size {overlay_size} must have the frames' aspect {image_size}")
        self.overlay_size = overlay_size
        self.set_configuration(np.asarray(scene.robot.start))
        self.view = self._framed_view()

    def _add_obstacle(self, obs) -> int:
        return add_obstacle_body(self.client, obs, self.offset)

    # --- state ---------------------------------------------------------------------------
    def set_configuration(self, q: np.ndarray) -> None:
        """Teleport (for the initial state only): planned joints to q, others to fixed."""
        for j, v in zip(self.planned, q):
            pb.resetJointState(self.body, j, float(v), 0.0, physicsClientId=self.client)
        for j, v in self.held.items():
            pb.resetJointState(self.body, j, float(v), 0.0, physicsClientId=self.client)

    def joint_positions(self) -> np.ndarray:
        """Measured planned-joint angles (rad)."""
        states = pb.getJointStates(self.body, self.planned, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def hand_position(self) -> np.ndarray:
        """The end effector's frame origin in the root frame (m)."""
        if self.hand_link is None:
            return self.robot.frame_position(self.joint_positions())
        pos = pb.getLinkState(
            self.body, self.hand_link, computeForwardKinematics=True, physicsClientId=self.client
        )[4]
        return np.asarray(pos) - self.offset

    def contacts(self) -> list[str]:
        """Names of the obstacles the robot touches now."""
        out = []
        for bid, name in self.obstacles.items():
            pts = pb.getContactPoints(self.body, bid, physicsClientId=self.client)
            if any(p[8] <= 0.0 for p in pts):
                out.append(name)
        return out

    # --- rendering -----------------------------------------------------------------------
    def _framed_view(self) -> list[float]:
        """The picture camera's view matrix, framed on the scene: it looks at the centre of
        the box around the robot's links (at the start), the target and the obstacles'
        centres, from beside the reach (the base-to-target direction turned by
        CAMERA_AZIMUTH_DEG, CAMERA_ELEVATION_DEG up), far enough for that box's sphere to
        fill the field of view."""
        c = self.client
        points = [np.asarray(pb.getLinkState(self.body, j, physicsClientId=c)[4])
                  for j in range(pb.getNumJoints(self.body, physicsClientId=c))]
        target = self.offset + np.asarray(self.scene.target.position)
        points += [target] + [self.offset + np.asarray(o.position) for o in self.scene.obstacles]
        P = np.array(points)
        lo, hi = P.min(axis=0), P.max(axis=0)
        centre, radius = 0.5 * (lo + hi), max(0.5 * float(np.linalg.norm(hi - lo)), 0.2)
        reach = target - self.offset
        azimuth = np.arctan2(reach[1], reach[0]) + np.radians(CAMERA_AZIMUTH_DEG)
        up = np.radians(CAMERA_ELEVATION_DEG)
        direction = np.array([np.cos(up) * np.cos(azimuth), np.cos(up) * np.sin(azimuth), np.sin(up)])
        distance = 1.15 * radius / np.sin(np.radians(CAMERA_FOV_DEG / 2))  # a margin round the sphere
        eye = centre + distance * direction
        self.view_centre, self.view_eye = centre, eye  # world frame (metres)
        return pb.computeViewMatrix(eye.tolist(), centre.tolist(), [0, 0, 1], physicsClientId=c)

    def _projection(self) -> list[float]:
        w, h = self.image_size
        return pb.computeProjectionMatrixFOV(CAMERA_FOV_DEG, w / h, 0.05, 10.0, physicsClientId=self.client)

    def project(self, points: np.ndarray, size: tuple[int, int] | None = None) -> np.ndarray:
        """Pixel coordinates (N, 2) (x right, y down, in `render`'s image of `size`, default
        `image_size`) of root-frame points (N, 3) metres; NaN for a point behind the camera."""
        w, h = size or self.image_size
        V = np.asarray(self.view, float).reshape(4, 4).T  # PyBullet's matrices are column-major
        P = np.asarray(self._projection(), float).reshape(4, 4).T
        X = np.c_[np.atleast_2d(points) + self.offset, np.ones(len(np.atleast_2d(points)))]
        clip = X @ (P @ V).T
        with np.errstate(divide="ignore", invalid="ignore"):
            ndc = clip[:, :2] / clip[:, 3:4]
        px = np.c_[(ndc[:, 0] + 1) * 0.5 * w, (1 - ndc[:, 1]) * 0.5 * h]
        px[clip[:, 3] <= 0] = np.nan
        return px

    def render(self, size: tuple[int, int] | None = None):
        """RGB image (H, W, 3) uint8 and the robot's pixel mask, by PyBullet's TinyRenderer,
        from the framed camera (`_framed_view`), at `size` (W, H; default `image_size`, the
        same aspect ratio for any size)."""
        w, h = size or self.image_size
        view = self.view
        proj = self._projection()
        _, _, rgb, _, seg = pb.getCameraImage(
            w,
            h,
            view,
            proj,
            renderer=pb.ER_TINY_RENDERER,
            flags=pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
            physicsClientId=self.client,
        )
        rgb = np.reshape(rgb, (h, w, 4))[:, :, :3].astype(np.uint8)
        seg = np.reshape(seg, (h, w))
        mask = (seg >= 0) & ((seg & ((1 << 24) - 1)) == self.body)
        return rgb, mask

    # --- execution -----------------------------------------------------------------------
    def add_obstacle(self, obs) -> None:
        """Put a scene obstacle into the running world (static; its contacts are recorded)."""
        self.obstacles[self._add_obstacle(obs)] = obs.name

    def remove_obstacle(self, name: str) -> None:
        """Take the named obstacle out of the running world."""
        body = self._obstacle_body(name)
        pb.removeBody(body, physicsClientId=self.client)
        del self.obstacles[body]

    def execute(self, traj: Trajectory, n_frames: int = 24, controller=None,
                control: SimulationSpec | None = None, from_current: bool = False) -> SimulationRecord:
        """Run `traj` at its own rate under the scene's control (`SimulationSpec`, or
        `control`); record what happened. The robot is first put at the trajectory's start,
        unless `from_current` (a motion that continues the last: a grasp's lift). The hand's
        fingers (`hand`) hold their `finger_command`.

        `controller(t, sim)`, when given, is called before every control step at time t (s);
        it may change the world (`add_obstacle`) and return a new trajectory to follow from
        t on (it is sampled by time, so it may start anywhere in [t, ...]), or None."""
        self.robot.check_executable(traj.joint_names, traj.q)
        control = control or self.control
        c = self.client
        if not from_current:
            self.set_configuration(traj.q[0])
        dt = float(np.mean(np.diff(traj.t))) if len(traj.t) > 1 else PHYSICS_DT
        sub = max(1, int(round(dt / PHYSICS_DT)))
        torque = control.control == "torque"
        if torque:  # free the planned joints of PyBullet's velocity motors
            pb.setJointMotorControlArray(self.body, self.planned, pb.VELOCITY_CONTROL,
                                         forces=[0.0] * len(self.planned), physicsClientId=c)
            dynamics = RobotDynamics(self.robot)
            sampled = traj.q[np.linspace(0, len(traj.t) - 1, min(INERTIA_SAMPLES, len(traj.t))).astype(int)]
            lightest = float(dynamics.joint_inertias(sampled).min())
            sub = max(sub, torque_substeps(dt, control.kp, control.kd, lightest))
        pb.setTimeStep(dt / sub, physicsClientId=c)
        held_j = list(self.held)
        held_q = [self.held[j] for j in held_j]
        steps = np.unique(np.linspace(0, len(traj.t) - 1, n_frames).round().astype(int)) if n_frames else []
        frame_at = set(np.asarray(steps).tolist())
        overlay_at = set(np.asarray(steps[::OVERLAY_EVERY]).tolist()) | set(np.asarray(steps[-1:]).tolist())
        rec = SimulationRecord(
            traj.t.copy(), traj.q.copy(), np.zeros_like(traj.q), np.zeros((len(traj.t), 3)),
            physics_hz=sub / dt,
        )
        following = traj
        for k in range(len(traj.t)):
            q_cmd, qd_cmd = traj.q[k], traj.qd[k]
            if controller is not None:
                swap = controller(float(traj.t[k]), self)
                if swap is not None:
                    following = swap
            if following is not traj:
                q_cmd, qd_cmd = following.sample(float(traj.t[k]))
                rec.q_cmd[k] = q_cmd
            if not torque:
                pb.setJointMotorControlArray(
                    self.body,
                    self.planned,
                    pb.POSITION_CONTROL,
                    targetPositions=q_cmd.tolist(),
                    targetVelocities=qd_cmd.tolist(),
                    positionGains=[POSITION_GAIN] * len(self.planned),
                    velocityGains=[VELOCITY_GAIN] * len(self.planned),
                    forces=self.forces,
                    physicsClientId=c,
                )
            if held_j:
                pb.setJointMotorControlArray(
                    self.body,
                    held_j,
                    pb.POSITION_CONTROL,
                    targetPositions=held_q,
                    forces=[40.0] * len(held_j),
                    physicsClientId=c,
                )
            self._command_fingers()
            touching = set()
            for s in range(sub):
                if torque:
                    self._torque_step(following, float(traj.t[k]) + s * dt / sub, control, dynamics)
                pb.stepSimulation(physicsClientId=c)
                touching.update(self.contacts())
            if touching:
                rec.contact_steps.append(k)
                for name in touching:
                    rec.contact_bodies[name] = rec.contact_bodies.get(name, 0) + 1
            rec.q[k] = self.joint_positions()
            rec.hand[k] = self.hand_position()
            if k in frame_at:
                if k in overlay_at:  # one render at the overlay's size, the GIF's frame from it
                    big, big_mask = self.render(self.overlay_size)
                    rec.overlay_frames.append(big)
                    rec.overlay_masks.append(big_mask)
                    img, mask = _downsampled(big, big_mask, self.image_size)
                else:
                    img, mask = self.render()
                rec.frames.append(img)
                rec.masks.append(mask)
                rec.frame_steps.append(k)
        return rec

    def _command_fingers(self) -> None:
        """Drive the hand's joints to `finger_command` under the synergy's torque and speed
        limits (`robot.hand.FINGER_TORQUE`, `FINGER_SPEED`)."""
        for f in self.fingers:
            pb.setJointMotorControl2(self.body, f.index, pb.POSITION_CONTROL,
                                     targetPosition=self.finger_command[f.index], force=FINGER_TORQUE,
                                     maxVelocity=FINGER_SPEED, physicsClientId=self.client)

    def hold(self, duration: float, closing: bool = False, frames: int = 0) -> SimulationRecord:
        """Hold the arm where it is for `duration` seconds (position control at its current
        angles), the fingers at their command; with `closing` the grasp synergy first sets
        every finger's command to its closed angle (they stop where contact holds them:
        their motors' torque is `hand.FINGER_TORQUE`). Recorded like `execute`, at 100 Hz."""
        if not self.fingers and closing:
            raise PlannerInputError("this simulation has no hand to close (Simulation(hand=True))")
        if closing:
            self.finger_command = {f.index: f.closed for f in self.fingers}
        q = self.joint_positions()
        n = max(2, int(round(duration * 100)) + 1)
        t = np.linspace(0.0, duration, n)
        still = Trajectory(t, np.tile(q, (n, 1)), np.zeros((n, len(q))), tuple(self.robot.joint_names))
        return self.execute(still, n_frames=frames, from_current=True, control=_POSITION)

    def move_obstacle(self, name: str, position: np.ndarray) -> None:
        """Put the named obstacle at `position` (root frame, m), its orientation kept: a
        moving obstacle's pose at the control step (it is kinematic: it pushes, nothing
        pushes it)."""
        body = self._obstacle_body(name)
        _, orn = pb.getBasePositionAndOrientation(body, physicsClientId=self.client)
        pb.resetBasePositionAndOrientation(body, (self.offset + np.asarray(position, float)).tolist(), orn,
                                           physicsClientId=self.client)

    def _obstacle_body(self, name: str) -> int:
        """The PyBullet body of the named obstacle."""
        body = next((b for b, n in self.obstacles.items() if n == name), None)
        if body is None:
            raise PlannerInputError(f"no obstacle named {name!r} in the simulation")
        return body

    def object_position(self, name: str) -> np.ndarray:
        """The named obstacle's position now (root frame, m)."""
        position = pb.getBasePositionAndOrientation(self._obstacle_body(name), physicsClientId=self.client)[0]
        return np.asarray(position) - self.offset

    def hand_contacts(self, name: str) -> list[str]:
        """The robot's links (names) touching the named obstacle now."""
        pts = pb.getContactPoints(self.body, self._obstacle_body(name), physicsClientId=self.client)
        return sorted({pb.getJointInfo(self.body, p[3], physicsClientId=self.client)[12].decode()
                       if p[3] >= 0 else "base" for p in pts if p[8] <= 0.0})

    def _torque_step(
        self, traj: Trajectory, t: float, control: SimulationSpec, dynamics: RobotDynamics
    ) -> None:
        """Command tau = tau_ff + kp (q_ref - q) + kd (qd_ref - qd) (N m, clipped to the
        torque limits) for one physics step at time t (s): the reference sampled from
        `traj`, tau_ff its inverse dynamics plus the joints' viscous damping."""
        c = self.client
        states = pb.getJointStates(self.body, self.planned, physicsClientId=c)
        q = np.array([st[0] for st in states])
        qd = np.array([st[1] for st in states])
        q_ref, qd_ref = traj.sample(t)
        tau = control.kp * (q_ref - q) + control.kd * (qd_ref - qd)
        if control.feedforward:
            if self._qdd is None or self._qdd[0] is not traj:
                self._qdd = (traj, traj.accelerations())
            qdd_ref = np.array([np.interp(t, traj.t, a) for a in self._qdd[1].T])
            # gravity at the measured posture: with kp below the torso's gravity stiffness
            # (about 20 N m/rad for the iCub's upper body) the reference's would tip it over
            tau += dynamics.torques(q, qd_ref, qdd_ref)[0] + self.damping * qd_ref
        tau = np.clip(tau, -dynamics.torque_limit, dynamics.torque_limit)
        pb.setJointMotorControlArray(self.body, self.planned, pb.TORQUE_CONTROL, forces=tau.tolist(),
                                     physicsClientId=c)
