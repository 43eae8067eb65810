"""factorgraph_planner: iCub reaching by MAP inference on GTSAM factor graphs.

The public API: `Scene` (YAML scenes), `Robot` (pinocchio model), `World` (exact
python-fcl geometry), `TrajectoryProblem` (factor families + GTSAM inference, its
`SolveSettings`) and `PlanResult` with its typed `PlanReport`, and the iSAM2 `Replanner`
with its `ReplanSettings`. Frames: the robot's root frame; units metres, radians, seconds.

The names are imported when first used (`from factorgraph_planner import Scene` loads the
scene module only), so that importing the package, and the command line's start, stay
fast: the planner's modules bring GTSAM, pinocchio, numba and python-fcl with them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING


def _installed_version() -> str:
    """The installed distribution's version (importlib.metadata, read when first asked:
    it imports the email package, 40 ms of the command line's start)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("factorgraph-planner")
    except PackageNotFoundError:  # run from a checkout that was never installed
        return "0+unknown"

# each public name and the module that defines it
_WHERE = {
    "PlannerInputError": "factorgraph_planner.errors",
    "World": "factorgraph_planner.geometry.world",
    "DEFAULT_WEIGHTS": "factorgraph_planner.planning.problem",
    "SOLVE_SETTINGS": "factorgraph_planner.planning.problem",
    "PlanResult": "factorgraph_planner.planning.problem",
    "SolveSettings": "factorgraph_planner.planning.problem",
    "TrajectoryProblem": "factorgraph_planner.planning.problem",
    "Replanner": "factorgraph_planner.planning.replan",
    "ReplanSettings": "factorgraph_planner.planning.replan",
    "PlanReport": "factorgraph_planner.planning.report",
    "PlanStatus": "factorgraph_planner.planning.report",
    "Robot": "factorgraph_planner.robot.model",
    "Scene": "factorgraph_planner.scene",
    "Trajectory": "factorgraph_planner.trajectory",
}

__all__ = [
    "DEFAULT_WEIGHTS", "PlanReport", "PlanResult", "PlanStatus", "PlannerInputError", "ReplanSettings",
    "Replanner", "Robot", "SOLVE_SETTINGS", "Scene", "SolveSettings", "Trajectory", "TrajectoryProblem",
    "World",
]

if TYPE_CHECKING:
    from factorgraph_planner.errors import PlannerInputError
    from factorgraph_planner.geometry.world import World
    from factorgraph_planner.planning.problem import (
        DEFAULT_WEIGHTS,
        SOLVE_SETTINGS,
        PlanResult,
        SolveSettings,
        TrajectoryProblem,
    )
    from factorgraph_planner.planning.replan import Replanner, ReplanSettings
    from factorgraph_planner.planning.report import PlanReport, PlanStatus
    from factorgraph_planner.robot.model import Robot
    from factorgraph_planner.scene import Scene
    from factorgraph_planner.trajectory import Trajectory


def __getattr__(name: str):
    """A public name, its module imported on first use (PEP 562)."""
    if name == "__version__":
        globals()[name] = value = _installed_version()
        return value
    if name not in _WHERE:
        raise AttributeError(f"module 'factorgraph_planner' has no attribute {name!r}")
    value = getattr(importlib.import_module(_WHERE[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE) | {"__version__"})
