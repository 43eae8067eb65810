"""factorgraph_planner: iCub reaching by MAP inference on GTSAM factor graphs.

The public API: `Scene` (YAML scenes), `Robot` (pinocchio model), `World` (exact
python-fcl geometry), `TrajectoryProblem` (factor families + GTSAM inference, its
`SolveSettings`) and `PlanResult` with its typed `PlanReport`, and the iSAM2 `Replanner`
with its `ReplanSettings`. Frames: the robot's root frame; units metres, radians, seconds.
"""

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

__all__ = [
    "DEFAULT_WEIGHTS",
    "PlanReport",
    "PlanResult",
    "PlanStatus",
    "PlannerInputError",
    "ReplanSettings",
    "Replanner",
    "Robot",
    "SOLVE_SETTINGS",
    "SolveSettings",
    "Scene",
    "Trajectory",
    "TrajectoryProblem",
    "World",
]
