"""The mk3 hand in PyBullet (`robot.hand`): its links and joints merged into the robot's
PyBullet URDF, the palm fixed at the arm's `l_hand` frame (`robot.hand.MOUNT_*`)."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

from factorgraph_planner.robot.hand import MOUNT_PARENT, MOUNT_RPY, MOUNT_XYZ, hand_urdf

# links of the hand: their inertia that of a 1.5 cm solid sphere of their mass (the URDF's
# 0.01 kg m^2 placeholders make a finger as sluggish as a torso), their mass at least
# MIN_LINK_MASS: with the URDF's 10 g, PyBullet's contact solver flung the grasped object
# away at 10-20 m/s in 5 of 36 closings (at 30 g none of 36, and all 36 held)
LINK_RADIUS = 0.015
MIN_LINK_MASS = 0.03


def merge_hand(root: ET.Element, package_dirs: list[str] | None = None) -> list[str]:
    """Add the mk3 hand's links and joints to a robot URDF tree (in place), its palm fixed to
    `MOUNT_PARENT`; the parent's own visuals and collisions (the finger-less hand) go. Mesh
    paths are made absolute, inertias replaced by small spheres' (`LINK_RADIUS`). Returns
    the finger joints' names in URDF order."""
    path, dirs = hand_urdf()
    text = re.sub(r"<gazebo.*?</gazebo>", "", path.read_text(), flags=re.S)
    hand = ET.fromstring(text)
    parent = next((lk for lk in root.findall("link") if lk.get("name") == MOUNT_PARENT), None)
    if parent is None:
        raise ValueError(f"the robot has no link {MOUNT_PARENT!r} to mount the hand on")
    for el in parent.findall("visual") + parent.findall("collision"):
        parent.remove(el)
    for mesh in hand.iter("mesh"):
        fn = mesh.get("filename", "")
        if fn.startswith("package://"):
            rel = fn[len("package://"):]
            for base in (package_dirs or []) + dirs:
                if (Path(base) / rel).is_file():
                    mesh.set("filename", str(Path(base) / rel))
                    break
    for link in hand.findall("link"):
        for inertial in link.findall("inertial"):
            mass = max(float(inertial.find("mass").get("value")), MIN_LINK_MASS)
            inertial.find("mass").set("value", f"{mass:.9g}")
            i = 0.4 * mass * LINK_RADIUS ** 2
            el = inertial.find("inertia")
            for k in ("ixy", "ixz", "iyz"):
                el.set(k, "0")
            for k in ("ixx", "iyy", "izz"):
                el.set(k, f"{i:.9g}")
        root.append(link)
    fingers = []
    for joint in hand.findall("joint"):
        if joint.get("type") == "revolute":
            fingers.append(joint.get("name"))
            dyn = joint.find("dynamics")
            if dyn is None:
                dyn = ET.SubElement(joint, "dynamics")
            dyn.set("damping", "0.01")
            dyn.set("friction", "0")
        root.append(joint)
    mount = ET.SubElement(root, "joint", name="l_hand_mk3_mount", type="fixed")
    ET.SubElement(mount, "origin", xyz=" ".join(f"{v:.9g}" for v in MOUNT_XYZ),
                  rpy=" ".join(f"{v:.9g}" for v in MOUNT_RPY))
    ET.SubElement(mount, "parent", link=MOUNT_PARENT)
    ET.SubElement(mount, "child", link=hand.find("link").get("name"))
    return fingers
