"""Grasp trials with the mk3 hand alone in PyBullet: the data the learned grasp scorer is fit on.

A trial puts the hand (`sim.hand`'s links and joints on a free base, no arm) at a grasp
candidate's pre-grasp pose, moves it along the approach to the grasp pose, closes the
synergy, lifts the grasp centre 10 cm and holds, as `sim.grasping.execute_grasp` does with
the whole robot, and reports whether the object was held (it rose at least `MIN_LIFT_M`
and still touches the hand). The hand is driven by a fixed constraint whose pose follows
the motion (its force capped at `HAND_FORCE`), so the hand pushes and is pushed like the
arm's; the physics (time step, solver iterations, the fingers' friction, torque and speed)
are the whole robot's. What it leaves out is the arm: whether a pose is reachable is the
planner's question (`plan_grasp` asks it before it plans), not the scorer's.

A candidate's hand pose: the grasp frame (`hand.GRASP_FRAME_XYZ` in `l_hand`, the same
orientation) at the candidate's position, the palm's normal along its approach and the
closing axis along its closing direction, in the sense that points the fingers away from
the robot (a free roll: the horizontal direction away from the robot, made perpendicular
to the approach), as the left arm reaches. Frames: root frame; metres, seconds.
"""

from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from factorgraph_planner.extras import load
from factorgraph_planner.planning.approach import minimum_jerk
from factorgraph_planner.planning.grasp import PREGRASP_DISTANCE, GraspCandidate
from factorgraph_planner.robot.hand import FINGER_SPEED, FINGER_TORQUE, GRASP_FRAME_XYZ, MOUNT_PARENT, synergy
from factorgraph_planner.scene import Scene
from factorgraph_planner.sim.grasping import CLOSE_S, LIFT_M, LIFT_S, MIN_LIFT_M
from factorgraph_planner.sim.hand import merge_hand
from factorgraph_planner.sim.simulation import (
    HAND_FRICTION,
    HAND_SOLVER_ITERATIONS,
    PHYSICS_DT,
    PyBulletClient,
    _quiet,
    add_obstacle_body,
)

pb = load("sim", "pybullet", "grasp trials in PyBullet")

APPROACH_S = 1.5  # s, as the planned approach (`planning.grasp.APPROACH_DURATION`)
HOLD_S = 2.0  # s
SETTLE_S = 0.1  # s the objects settle on the table before the hand moves
HAND_FORCE = 200.0  # N, the constraint that carries the hand
PALM_MASS = 0.3  # kg of the hand's base (the l_hand link)


def hand_pose(candidate: GraspCandidate,
              robot_base: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """root_R_lhand (3, 3) and the `l_hand` origin (3,) of the candidate's grasp pose (see
    the module's docstring); `robot_base` (root frame, default the origin) decides the
    closing axis's sense."""
    base = np.zeros(3) if robot_base is None else np.asarray(robot_base, float)
    a = np.asarray(candidate.approach, float)
    away = candidate.position - base
    away[2] = 0.0
    away /= max(np.linalg.norm(away), 1e-9)
    c = away if candidate.closing is None else np.asarray(candidate.closing, float)
    c = c - (c @ a) * a
    if np.linalg.norm(c) < 1e-6:  # the approach is horizontal along `away`: close sideways
        c = np.cross(a, [0.0, 0.0, 1.0])
    c /= np.linalg.norm(c)
    if c @ away < 0:
        c = -c
    R = np.column_stack([c, -a, np.cross(c, -a)])
    return R, candidate.position - R @ np.asarray(GRASP_FRAME_XYZ)


def hand_alone_urdf() -> Path:
    """A URDF of the mk3 hand on a free base: the `l_hand` link (`PALM_MASS`) with the hand
    merged as the arm carries it (`sim.hand.merge_hand`); written once per session."""
    out = Path(tempfile.gettempdir()) / "fgp_mk3_alone.urdf"
    if not out.is_file():
        root = ET.Element("robot", name="mk3_alone")
        link = ET.SubElement(root, "link", name=MOUNT_PARENT)
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=f"{PALM_MASS}")
        i = f"{0.4 * PALM_MASS * 0.03 ** 2:.9g}"
        ET.SubElement(inertial, "inertia", ixx=i, iyy=i, izz=i, ixy="0", ixz="0", iyz="0")
        merge_hand(root)
        tmp = out.with_suffix(".tmp")
        ET.ElementTree(root).write(tmp)
        tmp.replace(out)
    return out


@dataclass(frozen=True)
class TrialOutcome:
    """A trial's result: `held`, the object's rise (m), and whether the hand touched the
    object at the end."""

    held: bool
    lift_m: float
    touching: bool


class HandTrials(PyBulletClient):
    """A PyBullet client (DIRECT) that runs grasp trials one after another (`run`)."""

    def __init__(self):
        with _quiet():
            self.client = pb.connect(pb.DIRECT)
        self.urdf = str(hand_alone_urdf())

    def run(self, scene: Scene, candidate: GraspCandidate) -> TrialOutcome:
        """One trial of `candidate` on `scene`'s obstacles (the object named
        `scene.target.object` and any others with a mass are free bodies)."""
        c = self.client
        pb.resetSimulation(physicsClientId=c)
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setTimeStep(PHYSICS_DT, physicsClientId=c)
        pb.setPhysicsEngineParameter(numSolverIterations=HAND_SOLVER_ITERATIONS, physicsClientId=c)
        bodies = {add_obstacle_body(c, o, np.zeros(3)): o.name for o in scene.obstacles}
        target = next(b for b, n in bodies.items() if n == candidate.object)
        R, p_grasp = hand_pose(candidate)
        a = np.asarray(candidate.approach, float)
        p_pre = p_grasp - PREGRASP_DISTANCE * a
        quat = Rotation.from_matrix(R).as_quat()
        with _quiet():
            hand = pb.loadURDF(self.urdf, basePosition=p_pre, baseOrientation=quat,
                               flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        fingers = []
        for j in range(pb.getNumJoints(hand, physicsClientId=c)):
            info = pb.getJointInfo(hand, j, physicsClientId=c)
            if info[2] == pb.JOINT_REVOLUTE:
                fingers.append(synergy(info[1].decode(), j, info[8], info[9]))
        for j in [-1] + [f.index for f in fingers]:
            pb.changeDynamics(hand, j, lateralFriction=HAND_FRICTION, physicsClientId=c)
        for f in fingers:
            pb.resetJointState(hand, f.index, f.open, physicsClientId=c)
        carry = pb.createConstraint(hand, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0], p_pre,
                                    [0, 0, 0, 1], quat, physicsClientId=c)
        z0 = pb.getBasePositionAndOrientation(target, physicsClientId=c)[0][2]

        def command(closed: bool) -> None:
            for f in fingers:
                pb.setJointMotorControl2(hand, f.index, pb.POSITION_CONTROL, targetPosition=f.closed if closed
                                         else f.open, force=FINGER_TORQUE, maxVelocity=FINGER_SPEED,
                                         physicsClientId=c)

        def move(start: np.ndarray, end: np.ndarray, duration: float, closed: bool) -> None:
            steps = max(1, int(round(duration / PHYSICS_DT)))
            for s in minimum_jerk(np.arange(1, steps + 1) / steps):
                pb.changeConstraint(carry, start + s * (end - start), quat, maxForce=HAND_FORCE,
                                    physicsClientId=c)
                command(closed)
                pb.stepSimulation(physicsClientId=c)

        move(p_pre, p_pre, SETTLE_S, False)
        move(p_pre, p_grasp, APPROACH_S, False)
        move(p_grasp, p_grasp, CLOSE_S, True)
        up = p_grasp + [0.0, 0.0, LIFT_M]
        move(p_grasp, up, LIFT_S, True)
        move(up, up, HOLD_S, True)
        rise = pb.getBasePositionAndOrientation(target, physicsClientId=c)[0][2] - z0
        touching = any(pt[8] <= 0.0 for pt in pb.getContactPoints(hand, target, physicsClientId=c))
        return TrialOutcome(bool(rise >= MIN_LIFT_M and touching), float(rise), bool(touching))
