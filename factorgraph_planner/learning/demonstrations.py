"""Demonstrations for inverse planning from people's reaches: the robot's rendition of a
person's hand paths (the plan whose demo prior outweighs smoothness), scenes moved to the
people's start and target, and `demonstrations_from`, which reads a file or a folder of
them. Root frame, metres, seconds."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.learning.demos import load_demos
from factorgraph_planner.learning.imitation import align, learn_reach_primitive
from factorgraph_planner.learning.inverse import DemonstratedPlan
from factorgraph_planner.planning.problem import BEHAVIOUR_FEATURES, TrajectoryProblem, interpolate_trajectory
from factorgraph_planner.robot.ik import solve_position_ik
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.scene import Scene
from factorgraph_planner.trajectory import Trajectory

PHASES = 100
"""Phases a set of hand paths is aligned on (DTW)."""

FEATURE_WEIGHTS_ON = {f: 1.0 for f in BEHAVIOUR_FEATURES}  # features present, for learning


def scene_between(scene: Scene, robot: Robot, start_hand: np.ndarray, target: np.ndarray) -> Scene:
    """`scene` with the start configuration put (IK, from the scene's start) where the hand
    is at `start_hand`, and the target at `target` (root frame, m)."""
    q0, _ = solve_position_ik(robot, start_hand, np.asarray(scene.robot.start), iterations=1500)
    return scene.model_copy(
        update={
            "robot": scene.robot.model_copy(update={"start": [float(v) for v in q0]}),
            "target": scene.target.model_copy(update={"position": tuple(float(v) for v in target)}),
        }
    )


RENDITION_WEIGHT = 100.0  # demo-prior weight of the robot's rendition of a person's reach


def rendition(scene: Scene, robot: Robot, demos) -> np.ndarray:
    """The robot's closest feasible rendition of a person's reaches: the support states of
    the plan whose demo prior (fitted on `demos` alone) outweighs smoothness a hundredfold.
    IK along the hand path gives joint paths no smooth planner produces (kinks where the IK
    branch turns); the rendition is a trajectory of the planner's own kind."""
    p = TrajectoryProblem.from_scene(scene, robot=robot)
    p.add_demo_prior(learn_reach_primitive(demos), weight=RENDITION_WEIGHT)
    return p.solve().support_states


def demonstrations_from(path: Path, scene: Scene, robot: Robot | None = None) -> list[DemonstratedPlan]:
    """Demonstrations for `learn_weights` from a file or folder: a trajectory .npz (joint
    space, as `fgplan plan` writes) is used as is; hand paths (haptic records, kinesthetic
    logs, CSV/NPZ of t,x,y,z) become the robot's rendition of them in `scene` moved to their
    mean start and end, with a demo prior fitted on them among the features."""
    path = Path(path)
    robot = robot or Robot.from_spec(scene.robot, scene.source)
    if path.suffix == ".npz" and _holds_joint_trajectory(path):
        traj = Trajectory.load(path)  # validates shapes, finiteness, time order
        start = [float(v) for v in traj.q[0]]
        sc = scene.model_copy(update={"robot": scene.robot.model_copy(update={"start": start})})
        p = TrajectoryProblem.from_scene(sc, weights=FEATURE_WEIGHTS_ON, robot=robot)
        X = interpolate_trajectory(traj, p.context.times, robot.nq, p.context.order)
        return [DemonstratedPlan(p, X, str(path))]
    demos = load_demos(path)
    mean = align(demos, PHASES).mean(axis=0)
    sc = scene_between(scene, robot, mean[0], mean[-1])
    p = TrajectoryProblem.from_scene(sc, weights=FEATURE_WEIGHTS_ON, robot=robot)
    p.add_demo_prior(learn_reach_primitive(demos))
    return [DemonstratedPlan(p, rendition(sc, robot, demos), f"{path} (rendition of {len(demos)})")]


def _holds_joint_trajectory(path: Path) -> bool:
    """The .npz at `path` holds joint positions `q` (a trajectory, not a hand path); an
    input error naming the file when it is missing or no .npz archive."""
    if not path.is_file():
        raise PlannerInputError("no such demonstration file", file=str(path))
    try:
        with np.load(path) as data:
            return "q" in data.files
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise PlannerInputError(f"not a readable .npz archive ({exc})", file=str(path)) from None
