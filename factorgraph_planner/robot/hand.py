"""The iCub's left hand with fingers: icub-models' `left_hand_mk3` (11 finger joints) mounted
at the arm's `l_hand` frame, its grasp synergy, and its links in the open pre-shape as the
planner's collision geometry (the simulator mounts the same hand: `sim.hand`).

Frames. `MOUNT_*` is l_hand_M_palm, the mk3 palm link (`l_hand_palm_link`) in the arm's
`l_hand` frame. The two hands were aligned by their geometry: in `l_hand` the arm's own
(finger-less) hand mesh extends along +x, its palm faces -y and its thumb lies towards +z;
in the palm link the mk3's fingers extend along +x, they close towards -z (the palm's
inner side) and its thumb sits at -y. So the rotation is Rx(-90 deg), and the translation
puts the mk3 palm where the arm's palm is (its wrist end 1 cm behind the `l_hand` origin,
its inner face 1.4 cm in front of it, centred across the palm). `GRASP_FRAME_XYZ` is where
a grasped object's centre sits between the closing fingers and the thumb, in `l_hand`.
Metres, radians.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

HAND_MODEL = "left_hand_mk3"
HANDS = ("mk3",)  # the hands a scene's `robot.hand` may name
MOUNT_PARENT = "l_hand"
MOUNT_XYZ = (0.083, -0.008, 0.010)  # m, the palm link's origin in l_hand
MOUNT_RPY = (-np.pi / 2, 0.0, 0.0)  # rad, fixed-axis roll, pitch, yaw
# the grasp centre in l_hand (m): 2.9 cm in front of the palm's inner face (the palm's
# normal is -y of l_hand), between the closing fingers and the opposed thumb. Chosen in
# PyBullet: upright cylinders of radius 1.5-3 cm placed with their centre here (and 5 mm
# off it either way along the palm) were held in 36 of 36 closings; 4 cm nearer the wrist,
# where the thumb's tip is, the approach pushed them over
GRASP_FRAME_NAME = "l_grasp"
GRASP_FRAME_XYZ = (0.110, -0.040, 0.015)
PALM_NORMAL = (0.0, -1.0, 0.0)  # in l_hand: out of the palm, the hand's approach axis
# in l_hand: the direction the fingers and the thumb close along (either sense). The
# fingers extend along +x and curl back over the object's far side (their closed tips at x
# 9-10 cm), the thumb comes down from +z onto its near side (closed at x 6 cm): the object
# is squeezed along x, and the fingers' spread (4.6 cm, index to pinky) lies along z
CLOSING_AXIS = (1.0, 0.0, 0.0)
# the grasp synergy: each flexion joint closes `CLOSED_FRACTION` of its range under
# `FINGER_TORQUE`; the thumb's two base joints go from the pre-shape (`PRESHAPE`, rad) to
# opposition (`OPPOSED`). The pre-shape keeps the thumb's tip 4.9 cm below the palm (fully
# opposed it reaches 7.6 cm down, and hit the table over objects under 9 cm tall); closing
# from it held 35 of 36 cylinders in PyBullet, as many as from full opposition
CLOSED_FRACTION = 0.95
FINGER_TORQUE = 0.6  # N m, every finger joint's motor
FINGER_SPEED = 1.5  # rad/s, the motors' speed limit (faster fingers fling light objects away)
PRESHAPE = {"l_hand_thumb_rotation_joint": -1.0, "l_hand_metacarpus_joint": 0.4}
OPPOSED = {"l_hand_thumb_rotation_joint": -1.0, "l_hand_metacarpus_joint": 1.2}
GEOMETRY_VERSION = 2  # of the hand's planner geometry (its pre-shape): part of a robot's fingerprint


def hand_urdf() -> tuple[Path, list[str]]:
    """The mk3 hand's URDF file (icub-models' share/iCub/robots/<name>/model.urdf) and the
    directory its package://iCub/meshes paths resolve in."""
    import icub_models

    path = Path(icub_models.get_model_file(HAND_MODEL))
    return path, [str(path.parents[3])]


def mount_placement() -> pin.SE3:
    """l_hand_M_palm."""
    return pin.SE3(pin.rpy.rpyToMatrix(*MOUNT_RPY), np.array(MOUNT_XYZ))


@dataclass(frozen=True)
class FingerJoint:
    """A finger joint of the hand: its index in the simulator, limits (rad), and the angle
    the synergy opens it to (the pre-shape) and closes it towards."""

    name: str
    index: int
    lower: float
    upper: float
    open: float
    closed: float


def synergy(name: str, index: int, lower: float, upper: float) -> FingerJoint:
    """A finger joint's open and closed angles: the thumb's base joints from `PRESHAPE` to
    `OPPOSED`; the index's adduction at 0; a flexion joint open at the limit nearer 0 and
    closed `CLOSED_FRACTION` of the way to the other."""
    if name in PRESHAPE:
        return FingerJoint(name, index, lower, upper, float(np.clip(PRESHAPE[name], lower, upper)),
                           float(np.clip(OPPOSED[name], lower, upper)))
    if "adduction" in name:
        return FingerJoint(name, index, lower, upper, 0.0, 0.0)
    open_ = lower if abs(lower) <= abs(upper) else upper
    flexed = upper if open_ == lower else lower
    return FingerJoint(name, index, lower, upper, open_, open_ + CLOSED_FRACTION * (flexed - open_))


def preshape_placements() -> list[tuple[str, pin.SE3, str, np.ndarray]]:
    """The hand's collision meshes in the open pre-shape: (link name, palm_M_geometry, mesh
    file, mesh scale) per collision geometry of the mk3 URDF (pinocchio's kinematics of the
    hand alone, its joints at `synergy`'s open angles)."""
    path, dirs = hand_urdf()
    model = pin.buildModelFromUrdf(str(path))
    geometry = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.COLLISION, package_dirs=dirs)
    q = np.zeros(model.nq)
    for jid in range(1, model.njoints):
        k = model.idx_qs[jid]
        q[k] = synergy(model.names[jid], jid, model.lowerPositionLimit[k], model.upperPositionLimit[k]).open
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    out = []
    for go in geometry.geometryObjects:
        out.append((go.name.rsplit("_", 1)[0], data.oMi[go.parentJoint] * go.placement, go.meshPath,
                    np.asarray(go.meshScale, float)))
    return out
