"""Evaluation of imitation: how close planned hand paths come to people's.

- `leave_one_subject_out`: for each target height and each subject, the demo prior is
  learned from the other subjects; the planner, with and without it, reaches from that
  subject's mean start to its mean target; the RMS distance (m) of the planned hand path
  to the subject's mean path (both on the phase grid, DTW-aligned demonstrations) is
  reported, with the RMS of the prior's own mean path: how close imitating the other
  subjects could bring any plan.
- `generalization`: the prior learned on some heights, conditioned on another's target.
- `obstacle_across_path`: a ball centred on the prior's mean hand path; how far the plan
  departs from that path, where it comes back to it, and its exact clearance.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from factorgraph_planner.geometry.world import World
from factorgraph_planner.learning.demonstrations import PHASES, scene_between
from factorgraph_planner.learning.demos import Demonstration, load_demos
from factorgraph_planner.learning.imitation import align, hand_path, learn_reach_primitive, path_rms
from factorgraph_planner.planning.problem import TrajectoryProblem
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.scene import Scene, SphereObstacle


@dataclass
class LosoRow:
    """One held-out subject at one height (RMS in metres)."""

    height: str
    subject: str
    rms_without_prior: float
    rms_with_prior: float
    rms_prior_mean: float  # the prior's mean hand path (before planning) to the subject's
    success_without: bool
    success_with: bool
    final_error_with_m: float

    @property
    def reduction(self) -> float:
        """Relative RMS reduction by the prior (0.3 = 30 % lower)."""
        return 1.0 - self.rms_with_prior / self.rms_without_prior

    def as_dict(self) -> dict:
        """JSON-ready, with the reduction."""
        return asdict(self) | {"reduction": self.reduction}


def plan_pair(scene: Scene, robot: Robot, train: list[Demonstration], weight: float = 1.0):
    """(without prior, with prior) plan results on `scene`, and the prior's mean hand path
    (PHASES, 3) (root frame, m)."""
    world = World(scene, robot)
    plain = TrajectoryProblem.from_scene(scene, robot=robot, world=world).solve()
    problem = TrajectoryProblem.from_scene(scene, robot=robot, world=world)
    problem.add_demo_prior(learn_reach_primitive(train), weight=weight)
    prior_mean, _ = problem.demo_promp.distribution(np.linspace(0.0, 1.0, PHASES))
    return plain, problem.solve(), prior_mean


def leave_one_subject_out(
    data_dir: Path, scenes_dir: Path, heights=("bottom", "middle", "top"), weight: float = 1.0, progress=None
) -> list[LosoRow]:
    """The leave-one-subject-out table over the haptic reach demonstrations."""
    rows = []
    robot = None
    for height in heights:
        scene = Scene.load(scenes_dir / f"icub_heights_{height}.yaml")
        # the height scenes differ in their start configuration only: one robot for all
        robot = robot or Robot.from_spec(scene.robot, scene.source)
        demos = load_demos(Path(data_dir) / "icub_reach_demos" / height)
        for subject in sorted({d.subject for d in demos}):
            if progress:
                progress(f"{height} / {subject}")
            train = [d for d in demos if d.subject != subject]
            ref = align([d for d in demos if d.subject == subject], PHASES).mean(axis=0)
            sc = scene_between(scene, robot, ref[0], ref[-1])
            plain, prior, prior_mean = plan_pair(sc, robot, train, weight)
            rows.append(
                LosoRow(
                    height,
                    subject,
                    path_rms(hand_path(robot, plain), ref),
                    path_rms(hand_path(robot, prior), ref),
                    path_rms(prior_mean, ref),
                    plain.success,
                    prior.success,
                    prior.check.final_position_error_m,
                )
            )
    return rows


def generalization(
    data_dir: Path,
    scenes_dir: Path,
    train_heights=("bottom", "top"),
    test_height="middle",
    weight: float = 1.0,
) -> dict:
    """Prior from `train_heights`, conditioned on the `test_height` scene's target: the
    final error (m) and the RMS (m) of the plan to the test demonstrations' mean path."""
    scene = Scene.load(scenes_dir / f"icub_heights_{test_height}.yaml")
    robot = Robot.from_spec(scene.robot, scene.source)
    train = [d for h in train_heights for d in load_demos(Path(data_dir) / "icub_reach_demos" / h)]
    test_paths = align(load_demos(Path(data_dir) / "icub_reach_demos" / test_height), PHASES)
    ref = test_paths.mean(axis=0)
    problem = TrajectoryProblem.from_scene(scene, robot=robot)
    problem.add_demo_prior(learn_reach_primitive(train), weight=weight)
    result = problem.solve()
    return {
        "success": result.success,
        "final_error_m": result.check.final_position_error_m,
        "rms_to_test_mean_m": path_rms(hand_path(robot, result), ref),
        "rms_of_test_demos_to_their_mean_m": float(np.mean([path_rms(p, ref) for p in test_paths])),
    }


@dataclass
class DetourReport:
    """A plan with the demo prior around a ball centred on the prior's mean hand path."""

    success: bool
    reason: str | None
    ball_centre: np.ndarray  # (3,) root frame, m
    ball_radius: float  # m
    ball_phase: float  # the phase of the mean path at the ball's centre
    clearance: np.ndarray  # (steps,) m, exact clearance of each planned configuration
    final_error_m: float
    plan_hand: np.ndarray  # (PHASES, 3)
    prior_mean: np.ndarray  # (PHASES, 3)
    free_hand: np.ndarray  # (PHASES, 3) the plan with the prior and no ball
    plan_q: np.ndarray  # (steps, n) rad, the plan around the ball
    free_q: np.ndarray  # (steps, n) rad, the plan without it
    world: World  # the scene with the ball (exact distances)

    @property
    def deviation(self) -> np.ndarray:
        """Distance (PHASES,) m of the plan's hand path from the prior's mean, phase by phase."""
        return np.linalg.norm(self.plan_hand - self.prior_mean, axis=1)

    def deviation_from_free(self, lo: float, hi: float) -> float:
        """Largest distance (m) of the hand from the plan without the ball over phases [lo, hi]."""
        a, b = int(round(lo * (PHASES - 1))), int(round(hi * (PHASES - 1)))
        return float(np.linalg.norm(self.plan_hand - self.free_hand, axis=1)[a:b + 1].max())

    def shrunk_clearance(self, alpha: float) -> float:
        """Exact clearance (m) of the detour shrunk toward the plan without the ball:
        q_free + alpha (q_plan - q_free) at every step. If a detour shrunk a little is no
        longer clear, the plan departs only about as far as it must."""
        q = self.free_q + alpha * (self.plan_q - self.free_q)
        return float(min(self.world.distance(x)[0] for x in q))


def obstacle_across_path(
    data_dir: Path, scenes_dir: Path, height: str = "top", radius: float = 0.02
) -> DetourReport:
    """The demo prior of all subjects at `height`; a ball of `radius` m centred on the
    prior's mean hand path, at the phase (in the middle half of the path by arc length)
    where it is farthest from both the start posture and the final posture of the plan
    without the ball (exact distances), so neither end of the reach touches it; then the
    plan with the prior and the ball."""
    scene = Scene.load(scenes_dir / f"icub_heights_{height}.yaml")
    robot = Robot.from_spec(scene.robot, scene.source)
    demos = load_demos(Path(data_dir) / "icub_reach_demos" / height)
    z = np.linspace(0.0, 1.0, PHASES)
    free = TrajectoryProblem.from_scene(scene, robot=robot)
    free.add_demo_prior(learn_reach_primitive(demos))
    mean, _ = free.demo_promp.distribution(z)
    free_plan = free.solve()
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(mean, axis=0), axis=1))])
    arc = arc / arc[-1]
    ends = free_plan.trajectory.q[[0, -1]]

    def ball_at(k: int) -> SphereObstacle:
        centre = tuple(float(v) for v in mean[k])
        return SphereObstacle(type="sphere", name="ball", radius=radius, position=centre)

    def scene_with(ball: SphereObstacle) -> Scene:
        obstacles = list(scene.obstacles) + [ball]
        return scene.model_copy(update={"obstacles": obstacles, "name": f"{scene.name}_ball"})

    candidates = np.where((arc >= 0.25) & (arc <= 0.75))[0]
    room = [min(free.world.with_scene(scene_with(ball_at(k))).distance(q)[0] for q in ends)
            for k in candidates]
    k = int(candidates[int(np.argmax(room))])
    ball = ball_at(k)
    sc = scene_with(ball)
    problem = TrajectoryProblem.from_scene(sc, robot=robot)
    problem.add_demo_prior(learn_reach_primitive(demos))
    result = problem.solve()
    plan_hand = hand_path(robot, result)
    clearance = np.array([problem.world.distance(q)[0] for q in result.trajectory.q])
    return DetourReport(
        success=result.success,
        reason=result.report.reason,
        ball_centre=mean[k].copy(),
        ball_radius=radius,
        ball_phase=float(z[k]),
        clearance=clearance,
        final_error_m=result.check.final_position_error_m,
        plan_hand=plan_hand,
        prior_mean=mean,
        free_hand=hand_path(robot, free_plan),
        plan_q=result.trajectory.q,
        free_q=free_plan.trajectory.q,
        world=problem.world,
    )
