"""factorgraph_planner: iCub reaching by MAP inference on GTSAM factor graphs.

The public API: `Scene` (YAML scenes), `Robot` (pinocchio model), `World` (exact
python-fcl geometry), `TrajectoryProblem` (factor families + GTSAM inference) and
`PlanResult`. Frames: the robot's root frame; units metres, radians, seconds.
"""

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.geometry.world import World
from factorgraph_planner.planning.problem import DEFAULT_WEIGHTS, PlanResult, TrajectoryProblem
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.scene import Scene
from factorgraph_planner.trajectory import Trajectory

__all__ = [
    "DEFAULT_WEIGHTS",
    "PlanResult",
    "PlannerInputError",
    "Robot",
    "Scene",
    "Trajectory",
    "TrajectoryProblem",
    "World",
]
