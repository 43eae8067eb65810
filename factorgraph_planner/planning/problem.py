"""A reach as MAP inference: support states, factor families, GTSAM optimization.

`TrajectoryProblem.from_scene(scene)` builds the default families (GP prior, start and
goal-rest priors, reach, obstacle clearance, self-collision, joint, velocity and, with the
constant-acceleration prior, acceleration and torque limits); `add` takes a family of the
user's own, `add_demo_prior` one learned from demonstrations; `solve` optimizes with GTSAM
(Levenberg-Marquardt by default), GP-interpolates the dense trajectory and verifies it on
the exact geometry (collisions, limits, accelerations and joint torques).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import gtsam
import numpy as np

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.geometry.kernel_warm_up import warm_up_kernels
from factorgraph_planner.geometry.world import CheckReport, Failure, World
from factorgraph_planner.perception.pipeline import scene_world
from factorgraph_planner.perception.risk_models import risk_world
from factorgraph_planner.planning.approach import APPROACH_PROBES, ApproachMove
from factorgraph_planner.planning.posterior import Posterior, laplace_posterior
from factorgraph_planner.planning.report import PlanReport
from factorgraph_planner.robot.ik import solve_pose_ik_batch, solve_position_ik, solve_position_ik_batch
from factorgraph_planner.robot.kinematics import BatchedKinematics
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.robot.spheres import BodySpheres, fit_body_spheres, self_collision_sphere_pairs
from factorgraph_planner.scene import Scene, check_weight
from factorgraph_planner.trajectory import Trajectory
from factors import (
    AccelerationLimits,
    ElbowHeight,
    FactorFamily,
    GoalVelocity,
    GPPrior,
    HandPathLength,
    JointLimits,
    ObstacleClearance,
    Reach,
    SelfCollision,
    StartState,
    TaskSpaceDemoPrior,
    TorqueLimits,
    TorsoVelocity,
    TrajectoryContext,
    VelocityLimits,
    build_graph,
)
from factors.gp import (
    interpolate,
    interpolated_parts,
    interpolation_operator,
    prior_mean_through,
    prior_order,
)
from factors.weights import DEFAULT_WEIGHTS, default_weights

log = logging.getLogger(__name__)  # stage timings at INFO (`fgplan --verbose` shows them)


def describe_clash(fraction: float, distance: float, link: str, obstacle: str, clearance: float) -> str:
    """A clash on an approach in words: where on it, the pair and its distance (cm)."""
    return (f"at {fraction:.0%} of the approach {link} {distance * 100:.1f} cm from {obstacle} "
            f"(clearance {clearance * 100:.1f} cm)")


@dataclass(frozen=True)
class Damping:
    """Levenberg-Marquardt's damping schedule: the initial lambda, and the factor it grows
    by after a rejected step and shrinks by after an accepted one (GTSAM's defaults)."""

    initial: float = 1e-5
    factor: float = 10.0


@dataclass(frozen=True)
class SolveSettings:
    """How `TrajectoryProblem.solve` optimizes and what it does when a plan fails its check.

    Attributes:
        damping: Levenberg-Marquardt's damping in the solves at the full weights.
        max_iterations: of each optimization.
        tolerances: relative decreases of the cost at which the optimization stops: the
            first solve of an attempt, then the refinement of a plan that fails its check.
        continuation: each attempt first solves with the GP prior's weight times this
            fraction, loosely, so obstacles can push the path out of a table its
            initialization crosses; None: no such solve. Skipped when an initial trajectory
            is given.
        continuation_tolerance: the relative decrease that ends that loose solve.
        continuation_iterations: its iteration cap.
        continuation_damping: its damping (the hinges dominate it: small steps' damping).
        continuation_without: families left out of that loose solve (the full solves price
            them): the jerk prior's acceleration and torque limits, never active on the way out
            of an obstacle, whose pass costs a fifth of each of its evaluations.
        penalty_escalation: a plan that misses only the clearance, touching nothing, is
            solved once more with the hinge families (`HINGE_FAMILIES`) this many times
            heavier (a penalty method's next step); None: never.
    """

    damping: Damping = Damping()
    max_iterations: int = 100
    tolerances: tuple[float, ...] = (1e-3, 1e-6)
    continuation: float | None = None
    continuation_tolerance: float = 1e-2
    continuation_iterations: int = 100
    continuation_damping: Damping = Damping()
    continuation_without: tuple[str, ...] = ()
    penalty_escalation: float | None = 10.0


# Each prior's settings. The constant-velocity prior's are GTSAM's defaults, with which its
# plans were tuned. At the jerk prior's full weight a straight line through a table top
# stays there (10 of 40 generated table scenes failed without the continuation). Its loose
# solve capped at 8 iterations, and the full-weight solves started at lambda 0.1 with
# factor 3 (fewer rejected steps), took the median solve of the 61 generated scenes from
# 0.43 / 0.48 s to 0.39-0.43 / 0.37-0.39 s (table / hard, two runs), every scene still
# verified; that damping in the loose solve too left hard_14's straight line in the table
# (BENCHMARKS.md). The loose solve's steps are the hinges', which take lambda 10-100: from
# GTSAM's 1e-5 its first rejected step climbed there in 6-8 trials; from 10, 7 % fewer
# evaluation passes on the table sets, 24 % and 6 % on the hard ones, the same verdicts.
# Leaving the acceleration and torque limits out of the loose solve changed no iteration of
# any of the 122 generated and held-out scenes and took 5 % off their median solve.
SOLVE_SETTINGS: dict[str, SolveSettings] = {
    "constant_velocity": SolveSettings(),
    "constant_acceleration": SolveSettings(
        damping=Damping(initial=0.1, factor=3.0), continuation=0.01, continuation_iterations=8,
        continuation_damping=Damping(initial=10.0, factor=10.0),
        continuation_without=("acceleration_limits", "torque_limits"),
    ),
}

# How much more the approach's IK damps the torso's steps than the arm's (`solve_pointing_ik`):
# the torso moves in only where the arm cannot do it alone, as turning it swings the held
# arm toward the body. On the generated table scenes 0.01 verified 28 / 40 (0.003 25, 0.1 21,
# the torso held 14; trying them in turn until one verifies 29); BENCHMARKS.md.
APPROACH_TORSO_DAMPING = 0.01

# Each prior's support states over the horizon unless a scene or caller sets them. The jerk
# prior's states hold accelerations and its interpolation is C2, so it spans longer intervals:
# 7 states (with its mean through the waypoints as initialization) verified the same
# generated scenes as 10, 40 / 40 and 21 / 21 (and 40 / 40, 18 / 21 on a held-out pair of sets),
# at 0.8x the solve time (BENCHMARKS.md).
DEFAULT_SUPPORT_STATES: dict[str, int] = {"constant_velocity": 10, "constant_acceleration": 7}

# the hard families: constraints during inverse planning, never fitted (theta_coll >> theta_i)
HARD_FAMILIES = (
    "start_state", "goal_velocity", "reach", "obstacle", "joint_limits", "velocity_limits",
    "acceleration_limits", "torque_limits", "self_collision",
)
BEHAVIOUR_FEATURES = ("torso_velocity", "hand_path", "preferred_clearance", "elbow_height")
PREFERRED_CLEARANCE_M = 0.08  # the clearance people keep beyond the hard hinge (metres)

OPTIMIZERS = ("lm", "dogleg", "gn")

# largest sphere radius (m) of the self-collision model: coarser than the obstacle model's,
# since sphere pairs grow with the square of the count (pairs overlapping at the start are
# held at their start distance, and the exact check verifies every step)
SELF_COLLISION_SPHERE_RADIUS = 0.035

# the families a penalty escalation makes heavier (`SolveSettings.penalty_escalation`)
HINGE_FAMILIES = ("obstacle", "self_collision", "joint_limits", "velocity_limits", "acceleration_limits",
                  "torque_limits")

# goal IK restarts (`TrajectoryProblem.goal_restarts`): random seeds within the joint limits
# tried besides the start and the via points' configurations, from a fixed generator, in
# rounds until one finds a collision-free goal
GOAL_IK_RANDOM_SEEDS = 24  # per round, at most GOAL_IK_ROUNDS rounds
GOAL_IK_ROUNDS = 4
GOAL_IK_RNG_SEED = 20261218
# iterations of a round's batched IK: the rows that reach the target do so within about 40
# (40 and 150 chose the same goal in all 61 generated scenes and 61 held-out ones); the
# others would run the batch to the cap
GOAL_IK_ITERATIONS = 60
# with a target orientation (`target.approach`), the batched pose IK's iterations that turn
# a round's solutions to it (`_oriented`)
GOAL_POSE_ITERATIONS = 60

# task-space detours (metres, root frame) tried as via points when the straight line fails
_VIA_OFFSETS = np.array(
    [
        [0.15, 0.0, 0.10],
        [0.0, 0.0, 0.15],
        [0.15, 0.0, 0.0],
        [0.0, -0.15, 0.10],
        [0.0, 0.15, 0.10],
        [-0.10, 0.0, 0.15],
        [0.20, 0.0, 0.20],
    ]
)


@dataclass
class PlanResult:
    """A plan: the dense trajectory, its exact verification and the solve's `PlanReport`
    (its `as_dict()` is report.json)."""

    trajectory: Trajectory
    support_times: np.ndarray
    support_states: np.ndarray
    check: CheckReport
    report: PlanReport
    problem: TrajectoryProblem | None = field(default=None, repr=False, compare=False)  # what was solved

    @property
    def success(self) -> bool:
        """True only if the exact World check passed."""
        return self.check.success

    def __repr__(self) -> str:
        verdict = "verified" if self.success else f"failed: {self.report.reason}"
        return (f"PlanResult({verdict}; {len(self.trajectory.t)} steps over {self.trajectory.t[-1]:.2f} s, "
                f"{len(self.support_times)} support states, solve {self.report.solve_time_s:.3f} s)")

    def posterior(self) -> Posterior:
        """The plan's posterior over its support states: the Laplace approximation at these
        MAP states, from the graph linearized there (`planning.posterior`; each family's
        weight reads as 1 / sigma^2). For a scene with an approach, the reach's."""
        if self.problem is None:
            raise ValueError("this PlanResult does not know its problem (not from TrajectoryProblem.solve)")
        p = self.problem
        return laplace_posterior(p.families, p.keys, self.support_times, self.support_states)

    def hand_std(self, posterior: Posterior | None = None) -> np.ndarray:
        """The end effector's position standard deviation (M,) in metres at the dense output's
        times (the reach's, for a scene with an approach): the square root of the largest
        eigenvalue of J q(t)'s covariance under `posterior()` (default: computed here), J
        the end effector's position Jacobian at the plan (first order, root frame)."""
        if self.problem is None:
            raise ValueError("this PlanResult does not know its problem (not from TrajectoryProblem.solve)")
        p = self.problem
        posterior = posterior or self.posterior()
        t = p.output_times(len(self.trajectory.t) if p.approach is None else None)
        W = interpolation_operator(p.context.times, t, p.context.order)
        Q = interpolated_parts(W, self.support_states)[0]
        jid, pt = p.kinematics.frame_point(p.robot.end_effector)
        _, J = p.kinematics.point_jacobians(Q, np.array([jid]), pt[None])
        cov = posterior.dense_covariance(W, p.robot.nq, J[:, 0])
        return np.sqrt(np.clip(np.linalg.eigvalsh(cov)[:, -1], 0.0, None))

    def sample_hand_paths(self, count: int, seed: int = 0) -> np.ndarray:
        """The end effector's paths (count, M, 3) in metres, root frame, of `sample(count,
        seed)`'s trajectories at their M dense times."""
        p = self.problem
        if p is None:
            raise ValueError("this PlanResult does not know its problem (not from TrajectoryProblem.solve)")
        paths = [p.kinematics.frame_positions(d.q, p.robot.end_effector) for d in self.sample(count, seed)]
        return np.array(paths).reshape(count, -1, 3)

    def sample(self, count: int, seed: int = 0) -> list[Trajectory]:
        """`count` trajectories drawn from `posterior()`, each its support states through the
        GP interpolation at the plan's output times (dense `Trajectory`s; for a scene with an
        approach, the reach's times, without the approach)."""
        if self.problem is None:
            raise ValueError("this PlanResult does not know its problem (not from TrajectoryProblem.solve)")
        draws = self.posterior().sample(count, seed)
        steps = len(self.trajectory.t) if self.problem.approach is None else None
        return [self.problem.dense(X, steps) for X in draws]

    def show(self, port: int = 0, host: str = "127.0.0.1", samples: int = 20):
        """The plan in an interactive 3D viewer in the browser (`planning.viewer.PlanViewer`,
        the [viz] extra): the robot under a time slider, the obstacles, target, hand path,
        body spheres and clearance, and the hand paths of `samples` trajectories drawn from
        the posterior (0: none). Returns the viewer (its `port`; `close()` stops it)."""
        from factorgraph_planner.planning.viewer import PlanViewer

        if self.problem is None:
            raise ValueError("this PlanResult does not know its problem (not from TrajectoryProblem.solve)")
        p = self.problem
        hands = self.sample_hand_paths(samples) if samples else None
        return PlanViewer(p.full_scene, p.robot, self.trajectory, world=p.full_world, spheres=p.spheres,
                          host=host, port=port, sampled_hands=hands)


class TrajectoryProblem:
    """Support states over a time grid, a set of factor families, and how to solve them.

    Frames: positions in the robot's root frame; states x = [q; qd; qdd] (rad, rad/s,
    rad/s^2) with the constant-acceleration (jerk) prior, the default, x = [q; qd] with the
    constant-velocity prior, in the scene's joint order. A `prior` given apart from the
    scene's replaces it in the problem's scene (and world): the plan is checked as one of
    that prior.

    A scene ending in a grasp's approach (`target.approach_distance`): the problem is that of
    its reach to the pre-grasp point (`scene`, `world`, `target`: the reach's; `full_scene`,
    `full_world`: the scene's own), and `solve` appends the approach (`approach`,
    `planning.approach.ApproachMove`) and checks the whole trajectory on `full_world`.
    """

    def __init__(
        self,
        scene: Scene,
        robot: Robot | None = None,
        world: World | None = None,
        spheres: BodySpheres | None = None,
        support_states: int | None = None,
        qc: float = 1.0,
        interp_per_interval: int = 6,
        prior: str | None = None,
    ):
        t0 = time.perf_counter()
        self.prior = prior or scene.planning.prior
        try:
            order = prior_order(self.prior)
        except ValueError as exc:
            raise PlannerInputError(str(exc), field="planning.prior") from None
        if self.prior != scene.planning.prior:  # a prior given apart from the scene: its scene says it,
            # so that the check holds its plans to that prior's limits (`World.acceleration_enforced`)
            scene = scene.with_updates(prior=self.prior)
            world = world.with_scene(scene) if world is not None else None
        warm_up_kernels()  # compiled once per process, never inside a timed solve
        t1 = time.perf_counter()
        self.robot = robot or Robot.from_spec(scene.robot, scene.source)
        t2 = time.perf_counter()
        world = world or scene_world(scene, self.robot)
        # `planning.collision_risk`: the uncertain obstacles (and perceived models) grown by the
        # margins of their chance constraints (`geometry.risk`, `perception.risk_models`); the
        # problem plans and checks in that scene
        self.nominal_scene, self.nominal_world = scene, world
        scene, world, self.inflations = risk_world(scene, world)
        # a scene ending in a grasp's approach: the graph plans the reach to its pre-grasp
        # point (`reach_part`), `solve` appends the approach and checks it all on `full_world`
        self.approach = ApproachMove.of(scene)
        self.full_scene, self.full_world = scene, world
        if self.approach is not None:
            scene = self.approach.reach_part(scene)
            world = world.with_scene(scene)
            grasped = self.full_scene.target.object
            if grasped is not None:  # the hand may touch the grasped object, in the approach only:
                # the reach (self.world) keeps it whole, as an obstacle of every link
                hand = self.full_world.rigid_with(self.full_scene.robot.end_effector)
                self.full_world = self.full_world.ignoring(grasped, hand)
        self.scene, self.world = scene, world
        t3 = time.perf_counter()
        self.kinematics: BatchedKinematics = self.world.kin
        self.spheres = spheres or fit_body_spheres(self.robot)
        log.info("problem of %s: kernels %.3f s, robot %.3f s, world %.3f s, body spheres %.3f s", scene.name,
                 t1 - t0, t2 - t1, t3 - t2, time.perf_counter() - t3)
        # (target, q, error, whether q is the collision-free solution the restarts looked for)
        self._goal_ik: tuple[np.ndarray, np.ndarray, float, bool] | None = None
        self._vias: tuple[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None
        self.goal_ik_tried = 0  # how many seeds the last goal IK tried (`goal_restarts`)
        self.demo_promp = None  # the conditioned ProMP once a demo prior is added
        self.demo_prior_weight = 1.0  # used by add_demo_prior unless it is given a weight
        K = support_states or scene.planning.support_states or DEFAULT_SUPPORT_STATES[self.prior]
        if K < 3:
            raise PlannerInputError("at least 3 support states", field="planning.support_states")
        times = np.linspace(0.0, scene.planning.duration, K)
        self.settings: SolveSettings = SOLVE_SETTINGS[self.prior]  # `solve`'s unless it is given others
        self.context = TrajectoryContext(
            times, self.robot.nq, np.full(self.robot.nq, qc), interp_per_interval, order
        )
        self.dynamics = self.world.dynamics
        self.keys = [gtsam.symbol("x", i) for i in range(K)]
        self.families: list[FactorFamily] = []
        self.q_start = np.asarray(scene.robot.start, float)
        scene.require_position_target("planning")
        self.target = np.asarray(scene.target.position, float)

    def risk_summary(self) -> dict | None:
        """report.json's `collision_risk`: the chance constraint's delta and each uncertain
        obstacle's growth and the contact bound it keeps (`geometry.risk.Inflation`); None
        for a deterministic plan."""
        if not self.inflations:
            return None
        return {"delta": self.nominal_scene.planning.collision_risk,
                "bound": float(sum(f.bound for f in self.inflations)),
                "obstacles": [f.as_dict() for f in self.inflations]}

    # --- composition ---------------------------------------------------------------------
    @classmethod
    def from_scene(
        cls,
        scene: Scene,
        obstacles: bool = True,
        weights: dict[str, float] | None = None,
        **kwargs,
    ) -> TrajectoryProblem:
        """The default problem of a scene: every family at its default (or given) weight."""
        problem = cls(scene, **kwargs)
        problem.world.validate_start()
        where = scene.source_file
        given = {name: check_weight(value, f"weights.{name}", where)
                 for name, value in (scene.family_weights() | (weights or {})).items()}
        # the demo prior needs demonstrations: its weight waits for add_demo_prior
        problem.demo_prior_weight = given.pop("demo_prior", 1.0)
        unknown = set(given) - set(DEFAULT_WEIGHTS)
        if unknown:
            raise PlannerInputError(
                f"unknown factor families {sorted(unknown)}; known: {sorted(DEFAULT_WEIGHTS)}",
                file=where, field="weights",
            )
        w = default_weights(problem.prior) | given
        robot, kin = problem.robot, problem.kinematics
        problem.add(GPPrior(weight=w["gp_prior"]))
        problem.add(StartState(problem.q_start, weight=w["start_state"]))
        problem.add(GoalVelocity(weight=w["goal_velocity"]))
        jid, pt = kin.frame_point(robot.end_effector)
        scene.check_approach()
        approach = scene.target.approach
        problem.add(Reach(
            kin, jid, pt, problem.target, weight=w["reach"],
            approach_axis=scene.robot.approach_axis if approach is not None else None,
            approach_direction=approach,
            frame_rotation=lambda Q: kin.frame_rotation_jacobian(Q, robot.end_effector),
            closing_axis=scene.robot.closing_axis if scene.target.closing is not None else None,
            closing_direction=scene.target.closing,
        ))
        if obstacles and problem.world.obstacles:
            sp = problem.spheres
            problem.add(
                ObstacleClearance(
                    kin,
                    problem.world.field,
                    sp.joint_ids,
                    sp.centres,
                    sp.radii,
                    epsilon=scene.planning.clearance + 0.01,
                    weight=w["obstacle"],
                    sphere_groups=np.array(sp.links),
                )
            )
        if w["self_collision"] > 0:
            problem.add(problem.self_collision_family(weight=w["self_collision"]))
        problem.add(JointLimits(robot.lower, robot.upper, weight=w["joint_limits"]))
        problem.add(VelocityLimits(robot.velocity_limit, weight=w["velocity_limits"]))
        if problem.context.order >= 3:
            if w["acceleration_limits"] > 0:
                problem.add(AccelerationLimits(robot.acceleration_limit, weight=w["acceleration_limits"]))
            if w["torque_limits"] > 0:
                problem.add(TorqueLimits(problem.dynamics, weight=w["torque_limits"]))
        for name in BEHAVIOUR_FEATURES:
            if w[name] > 0 and (name != "preferred_clearance" or (obstacles and problem.world.obstacles)):
                problem.add(problem.feature_family(name, w[name]))
        return problem

    def feature_family(self, name: str, weight: float) -> FactorFamily:
        """One of the behaviour features (`BEHAVIOUR_FEATURES`) built for this problem."""
        robot, kin, spec = self.robot, self.kinematics, self.scene.robot
        where = self.scene.source_file
        if name == "torso_velocity":
            torso = self.torso_indices()
            if not torso:
                raise PlannerInputError(
                    "the robot has no torso among its planned joints (none is named torso*): list the "
                    "joints this feature prices in robot.torso_joints",
                    file=where, field="weights.torso_velocity")
            return TorsoVelocity(torso, weight=weight)
        if name == "hand_path":
            jid, pt = kin.frame_point(robot.end_effector)
            return HandPathLength(kin, jid, pt, weight=weight)
        if name == "elbow_height":
            frame = spec.elbow_frame_name()
            if not robot.model.existFrame(frame):
                raise PlannerInputError(
                    f"the robot has no frame {frame!r}: name the frame whose height this feature prices "
                    "in robot.elbow_frame", file=where, field="weights.elbow_height")
            jid, pt = kin.frame_point(frame)
            z0 = kin.point_positions(self.q_start[None], np.array([jid]), pt[None])[0, 0, 2]
            return ElbowHeight(kin, jid, pt, z0, weight=weight)
        if name == "preferred_clearance":
            sp = self.spheres
            return ObstacleClearance(
                kin, self.world.field, sp.joint_ids, sp.centres, sp.radii,
                epsilon=self.scene.planning.clearance + PREFERRED_CLEARANCE_M, weight=weight,
                sphere_groups=np.array(sp.links), name="preferred_clearance",
            )
        raise PlannerInputError(
            f"unknown behaviour feature {name!r}; one of {BEHAVIOUR_FEATURES}", field="weights"
        )

    def torso_indices(self) -> list[int]:
        """Indices of the torso's joints in the planned joint vector (`RobotSpec.torso_joint_names`)."""
        names = self.scene.robot.torso_joint_names()
        return [self.robot.joint_names.index(j) for j in names]

    def self_collision_family(self, weight: float, epsilon: float = 0.01) -> SelfCollision:
        """Self-collision on spheres of every link (moving and fixed) for the link pairs the
        World checks. A sphere pair already closer than `epsilon` at the start (the sphere
        model overlaps there, the meshes do not) may not get more than 1 mm closer."""
        robot = self.robot
        body = fit_body_spheres(robot, robot.links, max_radius=SELF_COLLISION_SPHERE_RADIUS)
        link_pairs = [(self.world.links[a].name, self.world.links[b].name) for a, b in self.world.self_pairs]
        pairs = self_collision_sphere_pairs(
            body,
            link_pairs,
            self.kinematics,
            robot.lower,
            robot.upper,
            margin=0.0,
            cache_key=robot.fingerprint,
        )
        c = self.kinematics.point_positions(self.q_start[None], body.joint_ids, body.centres)[0]
        gap = (
            np.linalg.norm(c[pairs[:, 0]] - c[pairs[:, 1]], axis=1)
            - body.radii[pairs[:, 0]]
            - body.radii[pairs[:, 1]]
        )
        eps = np.minimum(epsilon, gap - 1e-3)
        return SelfCollision(
            self.kinematics,
            body.joint_ids,
            body.centres,
            body.radii,
            pairs,
            epsilon=eps,
            weight=weight,
            sphere_groups=np.array(body.links),
            fixed=self.kinematics.fixed_to_root(body.joint_ids),
        )

    def add_demo_prior(self, primitive, weight: float | None = None, std: float = 1e-3):
        """Add the task-space demo prior of a reach primitive learned from demonstrations
        (`learning.imitation.learn_reach_primitive`: a ProMP in the reach frame; anything
        with its `for_reach(start, target, std)`), mapped onto this problem's start hand
        position and target and conditioned on them (within `std` m), its mean and
        covariance at each support state's phase. The weight defaults to the scene's
        `demo_prior` weight (1 when it sets none)."""
        weight = self.demo_prior_weight if weight is None else weight
        hand0 = self.robot.frame_position(self.q_start)
        self.demo_promp = primitive.for_reach(hand0, self.target, std)
        means, covs = self.demo_promp.distribution(self.context.times / self.context.times[-1])
        jid, pt = self.kinematics.frame_point(self.robot.end_effector)
        return self.add(TaskSpaceDemoPrior(self.kinematics, jid, pt, means, covs, weight=weight))

    def demo_prior_initialization(self) -> np.ndarray | None:
        """Support states following the demo prior's mean hand path (IK at each phase)."""
        if self.demo_promp is None:
            return None
        r = self.robot
        means, _ = self.demo_promp.distribution(self.context.times / self.context.times[-1])
        q = [self.q_start]
        for m in means[1:]:
            q.append(solve_position_ik(r, m, q[-1], iterations=100)[0])
        return self.states_from_waypoints(self.context.times, np.array(q))

    def add_obstacles(self, obstacles) -> list[FactorFamily]:
        """Add obstacles (scene obstacle specs, root frame): `change_obstacles(add=obstacles)`."""
        return self.change_obstacles(add=obstacles)

    def remove_obstacles(self, names) -> list[FactorFamily]:
        """Remove the obstacles named `names`: `change_obstacles(remove=names)`."""
        return self.change_obstacles(remove=names)

    def change_obstacles(self, add=(), remove=()) -> list[FactorFamily]:
        """Remove the obstacles named in `remove` (a name not in the scene is an error), then
        add the obstacle specs in `add` (root frame; a moved obstacle is in both), in the scene
        and the exact world at once, and hand the obstacle families (the hard hinge and the
        preferred clearance alike) the new distance field. Returns the families whose data
        changed: their cached evaluations are stale (`BatchEvaluator.invalidate`)."""
        names = set(remove)
        missing = names - {o.name for o in self.scene.obstacles}
        if missing:
            raise ValueError(f"no obstacles named {sorted(missing)} to remove")
        kept = [o for o in self.scene.obstacles if o.name not in names]
        self.scene = self.scene.model_copy(update={"obstacles": kept + list(add)})
        self.world = self.world.with_scene(self.scene)
        changed = [f for f in self.families if isinstance(f, ObstacleClearance)]
        for fam in changed:
            fam.field = self.world.field
        return changed

    def move_target(self, target: np.ndarray) -> list[FactorFamily]:
        """Move the reach target to `target` (m, root frame) in the scene, the world and the
        reach family. Returns the families whose data changed (the reach family)."""
        target = np.asarray(target, float)
        self.scene = self.scene.model_copy(update={"target": self.scene.target.model_copy(
            update={"position": tuple(target.tolist())})})
        self.world = self.world.with_scene(self.scene)
        self.target = target
        reach = next(f for f in self.families if isinstance(f, Reach))
        reach.target = target
        return [reach]

    def add(self, family: FactorFamily) -> FactorFamily:
        """Add a factor family (it is bound to this problem's time grid)."""
        if any(f.name == family.name for f in self.families):
            raise ValueError(f"a family named {family.name!r} is already in the problem")
        family.bind(self.context)
        self.families.append(family)
        return family

    def remove(self, name: str) -> None:
        """Drop the family called `name`."""
        self.families = [f for f in self.families if f.name != name]

    def family(self, name: str) -> FactorFamily:
        """The family called `name`."""
        for f in self.families:
            if f.name == name:
                return f
        raise KeyError(name)

    def family_of(self, cls: type[FactorFamily]) -> FactorFamily | None:
        """The first family that is a `cls` (e.g. the GP prior, whatever its name), or None."""
        return next((f for f in self.families if isinstance(f, cls)), None)

    # --- costs ---------------------------------------------------------------------------
    def cost_by_family(self, X: np.ndarray) -> dict[str, float]:
        """Weighted cost of each family at support states X (K, 2n)."""
        return {f.name: f.weighted_cost(X) for f in self.families}

    def total_cost(self, X: np.ndarray) -> float:
        """Sum of the weighted costs."""
        return float(sum(self.cost_by_family(X).values()))

    # --- initialization ------------------------------------------------------------------
    def goal_configuration(self, q_seed: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """IK configuration reaching the target (root frame) from `q_seed`; without a seed,
        the best of the restarts `goal_restarts` runs (cached per target)."""
        if q_seed is not None:
            return solve_position_ik(self.robot, self.target, q_seed)
        # cached for the target it was solved for (the replanner may move the target)
        if self._goal_ik is None or not np.array_equal(self._goal_ik[0], self.target):
            q, err, tried, found = self.goal_restarts()
            self._goal_ik = (self.target.copy(), q, err, found)
            self.goal_ik_tried = tried
        return self._goal_ik[1], self._goal_ik[2]

    def goal_pose_reachable(self) -> bool:
        """Whether the goal IK (`goal_configuration`) found a collision-free configuration
        at the target within its tolerance and, with `target.approach` (and `closing`), in
        the target's orientation: a grasp candidate that fails this is not planned."""
        self.goal_configuration()
        return self._goal_ik[3]

    def hand_clash(self, fractions: tuple[float, ...] = APPROACH_PROBES) -> str | None:
        """With an approach that names the roll (`target.approach`, `target.closing`): where
        the hand alone (the links rigid with the end effector), posed on the approach line at
        the `fractions` of its length (the last 1: the grasp pose) in the target's orientation,
        would come within the scene's clearance of an obstacle it may not touch, with either
        sense of the closing direction (`ApproachMove.hand_clash` on `full_world`); None where
        one sense keeps it at every fraction, or without a named roll. No IK: a grasp
        candidate is tested before the arm is posed (`approach_end_clash` then tests the arm)."""
        if self.approach is None:
            return None
        clearance = self.full_scene.planning.clearance
        clash = self.approach.hand_clash(self.full_world, self.full_scene.robot.end_effector, clearance,
                                         fractions)
        return None if clash is None else describe_clash(*clash, clearance)

    def approach_end_clash(self, fractions: tuple[float, ...] = APPROACH_PROBES) -> str | None:
        """With an approach (`target.approach_distance`): where the hand would come within the
        scene's clearance of an obstacle in it, None where it would not. The approach is
        followed (`ApproachMove.follow`, as `solve` does) from the goal configuration at the
        pre-grasp pose to the `fractions` of its duration (the last 1: the grasp pose), and
        each configuration is checked on `full_world` (the hand may touch the grasped
        object); the answer names the first configuration that fails, its fraction and
        nearest link-obstacle pair. A grasp candidate whose approach clashes is not
        planned, though the reach may end in another configuration than the goal IK's, whose
        approach passes (1 of 36 clashing candidates verified on clutter scenes, BENCHMARKS.md)."""
        if self.approach is None:
            return None
        q_goal, _ = self.goal_configuration()
        times = self.approach.duration * np.asarray(fractions, float)
        damping = np.zeros(self.robot.nq)
        damping[self.torso_indices()] = APPROACH_TORSO_DAMPING
        path = self.approach.follow(self.robot, q_goal, 0.0, times, joint_damping=damping)
        clearance = self.full_scene.planning.clearance
        for fraction, q in zip(fractions, path):
            if not self.full_world.configuration_free(q, clearance):
                d, link, obstacle = self.full_world.distance(q)
                if d < clearance:
                    return describe_clash(fraction, d, link, obstacle, clearance)
                return f"at {fraction:.0%} of the approach the robot touches itself"
        return None

    def goal_restarts(self, random_seeds: int = GOAL_IK_RANDOM_SEEDS,
                      rounds: int = GOAL_IK_ROUNDS) -> tuple[np.ndarray, float, int, bool]:
        """Goal IK from several seeds: the start first; if that misses the target's
        tolerance or collides (the exact World check of the configuration: obstacles within
        the scene's clearance, or self-contact), also from the IK of the via points
        (`_via_configurations`), then, round by round (at most `rounds`), from
        `random_seeds` configurations drawn uniformly within the joint limits (a fixed
        generator, so a scene always gets the same goal), until a round finds a
        collision-free solution within tolerance. Returns (q, error in metres, how many
        seeds were tried, whether q is such a solution): the collision-free solution within
        tolerance (and orientation, `_oriented`) nearest the start in joint space, else the
        one with the smallest error."""
        r = self.robot
        tol = self.scene.target.tolerance
        Q, E = solve_position_ik_batch(self.kinematics, r.end_effector, self.target, self.q_start, r.lower,
                                       r.upper)
        q, err = Q[0], float(E[0])
        if err <= tol:
            posed, err_posed, aligned = self._oriented(Q[:1], E[:1])
            if aligned[0] and err_posed[0] <= tol and self._configuration_free(posed[0]):
                return posed[0], float(err_posed[0]), 1, True
        rng = np.random.default_rng(GOAL_IK_RNG_SEED)
        Q_all, E_all = q[None], np.array([err])
        seeds = self._via_configurations(self.q_start)[2]
        for _ in range(rounds):
            seeds = np.vstack([seeds, rng.uniform(r.lower, r.upper, (random_seeds, r.nq))])
            targets = np.tile(self.target, (len(seeds), 1))
            Q, E = solve_position_ik_batch(self.kinematics, r.end_effector, targets, seeds, r.lower, r.upper,
                                           iterations=GOAL_IK_ITERATIONS)
            Q_all, E_all = np.vstack([Q_all, Q]), np.concatenate([E_all, E])
            by_distance = np.argsort(np.linalg.norm(Q - self.q_start, axis=1), kind="stable")
            reached = np.array([i for i in by_distance if E[i] <= tol], int)
            posed, err_posed, aligned = self._oriented(Q[reached], E[reached])
            for k in range(len(reached)):
                if aligned[k] and err_posed[k] <= tol and self._configuration_free(posed[k]):
                    return posed[k], float(err_posed[k]), len(Q_all), True
            seeds = np.empty((0, r.nq))
        i = int(np.argmin(E_all))
        return Q_all[i], float(E_all[i]), len(Q_all), False

    def _oriented(self, Q: np.ndarray, E: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Goal IK solutions Q (B, n) at the target's position (their errors E (B,), m)
        turned to the target's orientation when it has one (`target.approach`, and
        `target.closing`: the batched pose IK from each row): (Q, their position errors (B,)
        in metres, whether both axes are within half their tolerances (B,)). Without an
        orientation (Q, E) themselves, aligned."""
        tgt, spec, r = self.scene.target, self.scene.robot, self.robot
        if tgt.approach is None or not len(Q):
            return Q, E, np.ones(len(Q), bool)
        rolled = tgt.closing is not None
        Q, err, angles = solve_pose_ik_batch(
            self.kinematics, r.end_effector, self.target, np.asarray(spec.approach_axis, float),
            np.asarray(tgt.approach, float), Q, r.lower, r.upper,
            closing_axis=np.asarray(spec.closing_axis, float) if rolled else None,
            closings=np.asarray(tgt.closing, float) if rolled else None, iterations=GOAL_POSE_ITERATIONS)
        aligned = (angles[:, 0] <= 0.5 * tgt.approach_tolerance_deg) & (
            angles[:, 1] <= 0.5 * tgt.closing_tolerance_deg)
        return Q, err, aligned

    def _configuration_free(self, q: np.ndarray) -> bool:
        """q keeps the scene's clearance from every obstacle and has no self-contact (the
        exact World models)."""
        return self.world.configuration_free(q, self.scene.planning.clearance)

    def states_from_waypoints(self, t_way: np.ndarray, q_way: np.ndarray) -> np.ndarray:
        """Support states (K, d) of a joint path through waypoints (the first and last at the
        first and last support times), at rest at both ends: with the jerk prior its mean
        through them (the minimum-jerk motion, `prior_mean_through`; from the start state's
        velocity and acceleration when it moves, as a replanned start does); with the
        constant-velocity prior the piecewise-linear path (velocities by differences), the
        initialization its figures were measured with."""
        times = self.context.times
        if self.context.order == 3:  # from the start's own motion (a replanned start moves)
            start = self.family_of(StartState)
            moving = start is not None and (np.any(start.qd_start) or np.any(start.qdd_start))
            derivatives = np.stack([start.qd_start, start.qdd_start]) if moving else None
            return prior_mean_through(times, t_way, q_way, 3, start_derivatives=derivatives)
        q = np.stack([np.interp(times, t_way, q_way[:, j]) for j in range(q_way.shape[1])], axis=1)
        qd = np.gradient(q, times, axis=0)
        qd[0] = 0.0
        qd[-1] = 0.0
        return self.stack_states(times, q, qd)

    def stack_states(self, times: np.ndarray, q: np.ndarray, qd: np.ndarray,
                     qdd: np.ndarray | None = None) -> np.ndarray:
        """States (K, d) of this problem's order from positions and velocities (K, n) at
        `times`: [q | qd], or [q | qd | qdd] with qdd (default: differences of qd, 0 at the
        last state)."""
        if self.context.order == 2:
            return np.hstack([q, qd])
        if qdd is None:
            qdd = np.gradient(qd, times, axis=0) if len(times) > 1 else np.zeros_like(qd)
            qdd[-1] = 0.0
        return np.hstack([q, qd, qdd])

    def straight_line(self, q_goal: np.ndarray) -> np.ndarray:
        """Support states of the straight line in joint space, start to q_goal."""
        T = self.scene.planning.duration
        return self.states_from_waypoints(np.array([0.0, T]), np.stack([self.q_start, q_goal]))

    def initial_candidates(self) -> list[tuple[str, np.ndarray]]:
        """Straight line and via-point initializations, cheapest first.

        The via points are task-space detours around the midpoint of the hand's start and
        the target (IK for all of them in one batched solve). Candidates are ranked by
        their cost under every family but self-collision (the expensive one; the ranking
        is a heuristic and the plan is verified anyway)."""
        q_goal, _ = self.goal_configuration()
        T = self.scene.planning.duration
        cands = [("straight line", self.straight_line(q_goal))]
        for v, qv, qe in zip(*self._via_configurations(self.q_start)):
            X = self.states_from_waypoints(np.array([0.0, T / 2, T]), np.stack([self.q_start, qv, qe]))
            cands.append((f"via {np.round(v, 3).tolist()}", X))
        ordered = self._cheapest_first(cands)
        X_demo = self.demo_prior_initialization()
        return ([("demo prior mean", X_demo)] if X_demo is not None else []) + ordered

    def detours(
        self, X_base: np.ndarray, k: int, t_from: float, q_from: np.ndarray
    ) -> list[tuple[str, np.ndarray]]:
        """Via-point detours from configuration q_from at t_from (s) to the target: X_base
        with the support states after k replaced by each detour (piecewise linear in joints
        through the via point's IK), cheapest first under every family but self-collision.
        The replanner's way out when a new obstacle sits on the current plan."""
        times, T = self.context.times, self.context.times[-1]
        later = times[k + 1 :]
        t_way = np.array([t_from, 0.5 * (t_from + T), T])
        out = []
        for v, qv, qe in zip(*self._via_configurations(q_from)):
            X = X_base.copy()
            X[k + 1 :] = self.piecewise_linear_states(later, t_way, np.stack([q_from, qv, qe]))
            out.append((f"detour via {np.round(v, 3).tolist()}", X))
        return self._cheapest_first(out)

    def piecewise_linear_states(self, times: np.ndarray, t_way: np.ndarray, q_way: np.ndarray) -> np.ndarray:
        """States (len(times), d) at `times` (s) of the joint path piecewise linear through the
        three waypoints q_way (3, n) at t_way (s): each segment's slope as the velocity, at
        rest at the last time (a detour's states after the update's time)."""
        n = q_way.shape[1]
        q = np.stack([np.interp(times, t_way, q_way[:, j]) for j in range(n)], axis=1)
        slope = np.diff(q_way, axis=0) / np.diff(t_way)[:, None]
        qd = slope[(times > t_way[1]).astype(int)]
        qd[-1] = 0.0
        return self.stack_states(times, q, qd)

    def _via_configurations(self, q_from: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Via points (V, 3) around the midpoint of the hand at q_from and the target, their
        IK from q_from and the IK of the target from each (one batched solve each); the
        last answer is kept for its (q_from, target), which the goal IK's restarts and the
        initializations both ask for."""
        key = np.concatenate([q_from, self.target]).tobytes()
        if self._vias is None or self._vias[0] != key:
            self._vias = (key, self._solve_vias(q_from))
        return self._vias[1]

    def _solve_vias(self, q_from: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`_via_configurations` without its cache."""
        r, kin = self.robot, self.kinematics
        vias = 0.5 * (r.frame_position(q_from) + self.target) + _VIA_OFFSETS
        q_via, _ = solve_position_ik_batch(kin, r.end_effector, vias, q_from, r.lower, r.upper, iterations=60)
        q_end, _ = solve_position_ik_batch(kin, r.end_effector, np.tile(self.target, (len(vias), 1)), q_via,
                                           r.lower, r.upper, iterations=100)
        return vias, q_via, q_end

    def _cheapest_first(self, cands: list[tuple[str, np.ndarray]]) -> list[tuple[str, np.ndarray]]:
        """Candidates ordered by their cost under every family but self-collision (the
        expensive one; a heuristic, the plan is verified anyway)."""
        ranking = [f for f in self.families if f.name != "self_collision"]
        costs = [sum(f.weighted_cost(X) for f in ranking) for _, X in cands]
        return [cands[i] for i in np.argsort(costs, kind="stable")]

    # --- inference -----------------------------------------------------------------------
    def optimize(
        self,
        X0: np.ndarray,
        optimizer: str = "lm",
        max_iterations: int = 100,
        relative_tolerance: float = 1e-3,
        damping: Damping | None = None,
    ) -> tuple[np.ndarray, int, gtsam.NonlinearFactorGraph]:
        """MAP support states from X0 with GTSAM; returns (X, iterations, graph).
        Levenberg-Marquardt's `damping` defaults to the problem's settings'."""
        if optimizer not in OPTIMIZERS:
            raise PlannerInputError(
                f"unknown optimizer {optimizer!r}; one of {OPTIMIZERS}", field="planning.optimizer"
            )
        graph, _ = build_graph(self.families, self.keys, X0)
        values = gtsam.Values()
        for k, x in zip(self.keys, X0):
            values.insert(k, x)
        if optimizer == "lm":
            damping = damping or self.settings.damping
            params = gtsam.LevenbergMarquardtParams()
            params.setlambdaInitial(damping.initial)
            params.setlambdaFactor(damping.factor)
            params.setMaxIterations(max_iterations)
            params.setRelativeErrorTol(relative_tolerance)
            params.setAbsoluteErrorTol(1e-8)
            opt = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
        elif optimizer == "dogleg":
            params = gtsam.DoglegParams()
            params.setMaxIterations(max_iterations)
            params.setRelativeErrorTol(relative_tolerance)
            # QR, not Cholesky: the jerk prior over many short intervals (its Q(dt)^-1 ~ dt^-5) is
            # too badly conditioned for Cholesky's pivots, and these optimizers have no damping
            params.setLinearSolverType("MULTIFRONTAL_QR")
            opt = gtsam.DoglegOptimizer(graph, values, params)
        else:
            params = gtsam.GaussNewtonParams()
            params.setMaxIterations(max_iterations)
            params.setRelativeErrorTol(relative_tolerance)
            params.setLinearSolverType("MULTIFRONTAL_QR")
            opt = gtsam.GaussNewtonOptimizer(graph, values, params)
        result = opt.optimize()
        X = np.array([result.atVector(k) for k in self.keys])
        return X, int(opt.iterations()), graph

    @staticmethod
    def _near_miss(check: CheckReport) -> bool:
        """The plan fails only by coming closer than the clearance to an obstacle, without
        touching it (nothing else: no contact, self-contact, limit or reach failure)."""
        clearance_only = all(f is Failure.CLEARANCE for f in check.failures)
        return clearance_only and check.min_clearance_m > 0

    @contextmanager
    def _weights_scaled(self, names: tuple[str, ...], factor: float):
        """The weights of the families named in `names` times `factor` inside the block,
        restored after (the continuation of the GP prior, the penalty escalation of the
        hinges, `HINGE_FAMILIES`)."""
        scaled = [f for f in self.families if f.name in names]
        saved = [f.weight for f in scaled]
        try:
            for f in scaled:
                f.weight *= factor
            yield
        finally:
            for f, w in zip(scaled, saved):
                f.weight = w

    def _solve_verified(self, X: np.ndarray, optimizer: str, tol: float, settings: SolveSettings,
                        tally: _Tally) -> tuple[np.ndarray, Trajectory, CheckReport]:
        """Optimize from X at relative tolerance `tol`, interpolate and check exactly:
        (X, dense trajectory, its check); the times and iterations go to `tally`."""
        t1 = time.perf_counter()
        X, its, _ = self.optimize(X, optimizer, settings.max_iterations, tol, settings.damping)
        traj = self.dense(X)
        t2 = time.perf_counter()
        check = self.world.check(traj.t, traj.q)
        tally.add(its, t2 - t1, time.perf_counter() - t2)
        return X, traj, check

    def output_times(self, steps: int | None = None) -> np.ndarray:
        """The `steps` (default: the scene's) evenly spaced times (s) of a dense trajectory."""
        return np.linspace(0.0, self.scene.planning.duration, steps or self.scene.planning.steps)

    def dense(self, X: np.ndarray, steps: int | None = None) -> Trajectory:
        """GP interpolation of support states X to `steps` evenly spaced times."""
        t = self.output_times(steps)
        S = interpolate(self.context.times, X, t, self.context.qc)
        ctx = self.context
        qdd = S[:, ctx.part(2)] if ctx.order >= 3 else None
        return Trajectory(t, S[:, ctx.part(0)], S[:, ctx.part(1)], tuple(self.robot.joint_names), qdd)

    def solve(
        self,
        optimizer: str | None = None,
        initial: np.ndarray | Trajectory | None = None,
        max_attempts: int = 4,
        progress: Callable[[str], None] | None = None,
        all_attempts: bool = False,
        settings: SolveSettings | None = None,
    ) -> PlanResult:
        """Optimize, interpolate and verify. Tries initializations in order of their
        sphere-model cost until one verifies (at most `max_attempts`); with `all_attempts`
        it solves from all `max_attempts` of them and keeps the cheapest verified plan (a
        multi-start search for the best local optimum). A given `initial` (support states
        (K, d) or a Trajectory) is used alone. `settings` (default: the problem's, its
        prior's `SOLVE_SETTINGS`) say how each attempt optimizes (`attempt`)."""
        optimizer = optimizer or self.scene.planning.optimizer
        settings = settings or self.settings
        t0 = time.perf_counter()
        candidates = self.initializations(initial, max_attempts)
        tally = _Tally(solve_time=time.perf_counter() - t0)
        if initial is not None or self.family_of(GPPrior) is None:
            settings = replace(settings, continuation=None)
        log.info("initializations: %d in %.3f s (goal IK from %d seeds)", len(candidates), tally.solve_time,
                 self.goal_ik_tried)
        best = None
        for attempt, (label, X0) in enumerate(candidates):
            if progress:
                progress(f"attempt {attempt + 1}/{len(candidates)}: {label}")
            before = (tally.iterations, tally.solve_time, tally.check_time)
            X, traj, check = self.attempt(X0, optimizer, settings, tally)
            verdict = "verified" if check.success else (check.reasons or ["failed"])[0]
            log.info("attempt %d (%s): %d iterations, optimizing %.3f s, checking %.3f s: %s", attempt + 1,
                     label, tally.iterations - before[0], tally.solve_time - before[1],
                     tally.check_time - before[2], verdict)
            cost = self.total_cost(X)
            if best is None or (check.success, -cost) > (best[2].success, -best[3]):
                best = (X, traj, check, cost, label, attempt + 1)
            if check.success and not all_attempts:
                break
        result = self._result(*best, optimizer, tally)
        return result if self.approach is None else self._with_approach(result)

    def _with_approach(self, reach: PlanResult) -> PlanResult:
        """The reach's plan with the scene's approach appended (`_approach_trajectory`),
        checked whole against the full scene (its line and pre-grasp point too). The solve
        time includes the approach's IK, the verify time its check; the support states,
        costs and goal IK figures stay the reach's."""
        t0 = time.perf_counter()
        traj = self._approach_trajectory(reach.trajectory, APPROACH_TORSO_DAMPING)
        t1 = time.perf_counter()
        check = self.full_world.check(traj.t, traj.q)
        rep = replace(reach.report, check=check, steps=len(traj.t),
                      solve_time_s=reach.report.solve_time_s + t1 - t0,
                      verify_time_s=reach.report.verify_time_s + time.perf_counter() - t1,
                      torso_excursion_rad=_torso_excursion(self.torso_indices(), traj.q),
                      jerk_rms=traj.jerk_rms(), mean_sq_jerk=traj.mean_sq_jerk(),
                      target_tolerance_m=self.full_scene.target.tolerance)
        return replace(reach, trajectory=traj, check=check, report=rep)

    def _approach_trajectory(self, r: Trajectory, torso_damping: float) -> Trajectory:
        """The reach's trajectory r with the approach (`ApproachMove.follow`, the torso's
        IK steps damped by `torso_damping`) appended at r's output spacing, `approach_duration`
        seconds after it; its velocities and accelerations by differences."""
        move = self.approach
        steps = max(2, int(round(move.duration / (r.t[1] - r.t[0]))))
        t2 = r.t[-1] + np.linspace(0.0, move.duration, steps + 1)[1:]
        damping = np.zeros(self.robot.nq)
        damping[self.torso_indices()] = torso_damping
        q2 = move.follow(self.robot, r.q[-1], r.t[-1], t2, joint_damping=damping)
        t = np.concatenate([r.t, t2])
        q = np.concatenate([r.q, q2])
        qd2 = np.gradient(q, t, axis=0)[len(r.t):]
        qd2[-1] = 0.0
        qd = np.concatenate([r.qd, qd2])
        qdd = None if r.qdd is None else np.concatenate([r.qdd, np.gradient(qd, t, axis=0)[len(r.t):]])
        return Trajectory(t, q, qd, r.joint_names, qdd)

    def initializations(self, initial: np.ndarray | Trajectory | None, max_attempts: int
                        ) -> list[tuple[str, np.ndarray]]:
        """The labelled initial support states `solve` tries: the given `initial` alone
        (support states (K, d), or a Trajectory sampled at the support times), else the
        first `max_attempts` of `initial_candidates`."""
        if initial is None:
            return self.initial_candidates()[:max_attempts]
        if isinstance(initial, Trajectory):
            X0 = interpolate_trajectory(initial, self.context.times, self.robot.nq, self.context.order)
        else:
            X0 = np.asarray(initial, float)
        if X0.shape != (self.context.n_states, self.context.state_dim):
            raise PlannerInputError(
                f"initial states must be {(self.context.n_states, self.context.state_dim)}, got {X0.shape}"
            )
        return [("given", X0)]

    def attempt(self, X0: np.ndarray, optimizer: str, settings: SolveSettings,
                tally: _Tally | None = None) -> tuple[np.ndarray, Trajectory, CheckReport]:
        """One initialization's way to a verified plan: the loose solve of the
        continuation (if `settings` have one), a solve at each of the `tolerances` until
        the plan verifies, and a penalty escalation of a near miss. Returns the support
        states, the dense trajectory and its exact check; times go to `tally`."""
        tally = tally or _Tally()
        X = X0
        if settings.continuation is not None:
            t1 = time.perf_counter()
            with self._weights_scaled(("gp_prior",), settings.continuation), \
                    self._weights_scaled(settings.continuation_without, 0.0):
                X, its, _ = self.optimize(X, optimizer, settings.continuation_iterations,
                                          settings.continuation_tolerance, settings.continuation_damping)
            tally.add(its, time.perf_counter() - t1, 0.0)
        for tol in settings.tolerances:
            X, traj, check = self._solve_verified(X, optimizer, tol, settings, tally)
            if check.success:
                return X, traj, check
        if settings.penalty_escalation is not None and self._near_miss(check):
            # a near miss pressed the obstacle hinge into its margin, and a heavier obstacle
            # hinge alone pushes the joints past their limits: all hinges get heavier
            with self._weights_scaled(HINGE_FAMILIES, settings.penalty_escalation):
                hard = self._solve_verified(X, optimizer, settings.tolerances[0], settings, tally)
            if hard[2].success:
                return hard
        return X, traj, check

    def _result(self, X: np.ndarray, traj: Trajectory, check: CheckReport, cost: float, label: str,
                attempt: int, optimizer: str, tally: _Tally) -> PlanResult:
        """The PlanResult of the chosen attempt, its report with the solve's figures. A family
        whose residuals are NaN or infinite at the plan (a user's residual, say) leaves the
        optimizer nothing to follow: the check says so first, naming it, rather than let its
        findings on the unoptimized plan stand alone."""
        _, ik_err = self.goal_configuration()
        costs = self.cost_by_family(X)
        bad = [name for name, c in costs.items() if not np.isfinite(c)]
        if bad:
            check.add(Failure.NON_FINITE, f"the family {', '.join(bad)} gave NaN or infinite residuals at "
                      "the plan: nothing was optimized", first=True)
        report = PlanReport(
            check, solve_time_s=tally.solve_time, verify_time_s=tally.check_time, iterations=tally.iterations,
            attempts=attempt, initialization=label, optimizer=optimizer, support_states=self.context.n_states,
            steps=len(traj.t), final_cost=cost, cost_by_family=costs,
            torso_excursion_rad=_torso_excursion(self.torso_indices(), traj.q), jerk_rms=traj.jerk_rms(),
            mean_sq_jerk=traj.mean_sq_jerk(), prior=self.prior, goal_ik_error_m=ik_err,
            goal_ik_seeds=self.goal_ik_tried, target_tolerance_m=self.scene.target.tolerance,
            collision_risk=self.risk_summary(),
        )
        return PlanResult(traj, self.context.times.copy(), X, check, report, problem=self)


@dataclass
class _Tally:
    """What a solve spent: optimizing and interpolating (s), checking (s), iterations."""

    solve_time: float = 0.0
    check_time: float = 0.0
    iterations: int = 0

    def add(self, iterations: int, solve_time: float, check_time: float) -> None:
        self.iterations += iterations
        self.solve_time += solve_time
        self.check_time += check_time


def interpolate_trajectory(traj: Trajectory, times: np.ndarray, n: int, order: int = 2) -> np.ndarray:
    """Support states (K, o n): the trajectory's positions, velocities (and, for order 3,
    accelerations) at `times`, linearly interpolated between its samples."""
    parts = [traj.q, traj.qd] + ([traj.accelerations()] if order >= 3 else [])
    return np.hstack([np.stack([np.interp(times, traj.t, a[:, j]) for j in range(n)], axis=1) for a in parts])


def _torso_excursion(torso: list[int], q: np.ndarray) -> float | None:
    """The torso joints' largest excursion from their start (rad); None without a torso."""
    if not torso:
        return None
    return float(np.abs(q[:, torso] - q[:1, torso]).max())
