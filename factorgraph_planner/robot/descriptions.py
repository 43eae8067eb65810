"""Robots by name: the URDFs other packages ship (`robot: {description: NAME}` in a scene).

`example-robot-data` (the [robots] extra) ships its robots' URDFs and meshes as data in its
wheel (under cmeel.prefix/share/example-robot-data/robots, their meshes addressed as
package://example-robot-data/...); `pybullet_data` (the [sim] extra) ships a few more. Each
name maps to the package and the URDF's path inside its data folder.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, distribution
from importlib.util import find_spec
from pathlib import Path

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.extras import missing_extra

# name -> (the package that ships it, the extra that installs it, the URDF inside its data)
DESCRIPTIONS: dict[str, tuple[str, str, str]] = {
    "panda": ("example-robot-data", "robots", "panda_description/urdf/panda.urdf"),
    "ur5": ("example-robot-data", "robots", "ur_description/urdf/ur5_robot.urdf"),
    "iiwa": ("pybullet_data", "sim", "kuka_iiwa/model.urdf"),
    "panda_pybullet": ("pybullet_data", "sim", "franka_panda/panda.urdf"),
}


def _data_dir(package: str) -> Path | None:
    """Where `package` keeps its robots, or None when it is not installed."""
    if package == "example-robot-data":
        try:
            return Path(distribution(package).locate_file("cmeel.prefix/share/example-robot-data/robots"))
        except PackageNotFoundError:
            return None
    spec = find_spec(package)
    return Path(spec.origin).parent if spec and spec.origin else None


def description_urdf(name: str) -> Path:
    """The URDF file of the robot description `name` (a key of DESCRIPTIONS); an input
    error naming the field when the name is unknown, the extra when its package is missing."""
    if name not in DESCRIPTIONS:
        known = ", ".join(sorted(DESCRIPTIONS))
        raise PlannerInputError(f"unknown robot description {name!r}; known: {known}",
                                field="robot.description")
    package, extra, rel = DESCRIPTIONS[name]
    base = _data_dir(package)
    if base is None:
        raise missing_extra(extra, f"robot.description {name!r} ({package})")
    path = base / rel
    if not path.is_file():
        raise PlannerInputError(f"{package} has no {rel}", field="robot.description")
    return path
