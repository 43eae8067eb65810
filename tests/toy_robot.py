"""A four-joint toy arm for factor and graph tests: a URDF and a scene written to a folder.

The arm stands on a fixed base: a torso turning about z (`torso_yaw`), then a shoulder, an
elbow and a wrist pitching about y, the links boxes along x. Its joints and frames carry the
iCub's names (`torso_*`, `l_forearm`, `l_hand`), so every family the planner builds, the
behaviour features included, is built for it as for the iCub. Root frame z up, metres,
kilograms, radians.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

# (joint, axis, origin in the parent link's frame, child link, box size, box centre, mass,
# effort limit in N m)
_CHAIN = [
    ("torso_yaw", "0 0 1", "0 0 0.06", "torso", (0.08, 0.08, 0.20), (0.0, 0.0, 0.10), 2.0, 10.0),
    ("l_shoulder_pitch", "0 1 0", "0 0 0.22", "l_upper_arm", (0.25, 0.05, 0.05), (0.125, 0.0, 0.0), 1.0, 6.0),
    ("l_elbow", "0 1 0", "0.25 0 0", "l_forearm", (0.22, 0.045, 0.045), (0.11, 0.0, 0.0), 0.6, 3.0),
    ("l_wrist_pitch", "0 1 0", "0.22 0 0", "l_hand", (0.08, 0.04, 0.02), (0.04, 0.0, 0.0), 0.2, 1.0),
]
JOINTS = [c[0] for c in _CHAIN]
START = [0.0, 0.4, 0.9, 0.2]
GOAL = [0.7, -0.1, 0.6, 0.4]  # the target is the hand here: reachable by construction
LOWER, UPPER = -1.6, 1.6


def _box(size, centre) -> str:
    x, y, z = centre
    return (f'<origin xyz="{x} {y} {z}"/><geometry><box size="{size[0]} {size[1]} {size[2]}"/></geometry>')


def _link(name: str, size, centre, mass: float) -> str:
    a, b, c = size
    ixx, iyy, izz = (mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12, mass * (a * a + b * b) / 12)
    x, y, z = centre
    return (
        f'<link name="{name}"><inertial><origin xyz="{x} {y} {z}"/><mass value="{mass}"/>'
        f'<inertia ixx="{ixx:.6g}" iyy="{iyy:.6g}" izz="{izz:.6g}" ixy="0" ixz="0" iyz="0"/></inertial>'
        f"<collision>{_box(size, centre)}</collision><visual>{_box(size, centre)}</visual></link>"
    )


def urdf_text() -> str:
    """The toy arm's URDF (box collision geometry, effort limits tapering from torso to wrist)."""
    parts = ['<?xml version="1.0"?>', '<robot name="toy_arm">', _link("base_link", (0.12, 0.12, 0.06),
                                                                    (0.0, 0.0, 0.03), 5.0)]
    parent = "base_link"
    for joint, axis, origin, child, size, centre, mass, effort in _CHAIN:
        parts.append(_link(child, size, centre, mass))
        parts.append(
            f'<joint name="{joint}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{origin}"/><axis xyz="{axis}"/>'
            f'<limit lower="{LOWER}" upper="{UPPER}" effort="{effort}" velocity="2.0"/></joint>'
        )
        parent = child
    parts.append("</robot>")
    return "\n".join(parts)


def write_toy_scene(folder: Path, obstacles: list[dict] | None = None) -> Path:
    """Write `toy_arm.urdf` and `toy_scene.yaml` into `folder`; return the scene's path. The
    target is the hand's position at GOAL; the default obstacle is a box on the straight
    joint-space line from START to GOAL (its hinges active there)."""
    from factorgraph_planner.robot.model import Robot

    folder = Path(folder)
    urdf = folder / "toy_arm.urdf"
    urdf.write_text(urdf_text())
    robot = Robot(JOINTS, model=None, urdf=urdf)
    target = robot.frame_position(np.asarray(GOAL))
    midway = robot.frame_position(0.5 * (np.asarray(START) + np.asarray(GOAL)))
    if obstacles is None:
        obstacles = [{"name": "box", "type": "box", "size": [0.06, 0.06, 0.06],
                      "position": [float(v) for v in midway]}]
    scene = {
        "name": "toy_arm",
        "robot": {"model": None, "urdf": str(urdf), "end_effector": "l_hand", "joints": JOINTS,
                  "start": START, "velocity_limit": 0.5},
        "target": {"position": [float(v) for v in target], "tolerance": 0.01},
        "obstacles": obstacles,
        "planning": {"duration": 3.0, "support_states": 6, "steps": 60},
    }
    path = folder / "toy_scene.yaml"
    path.write_text(yaml.safe_dump(scene, sort_keys=False))
    return path
