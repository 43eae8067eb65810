"""What a plan's figures show, computed without matplotlib: `LimitsFigure` (limits.png),
`ClearanceFigure` (clearance.png) and `PosteriorFigure` (posterior.png) hold plain arrays and
strings, so they pickle to a
helper process (`figure_helper`) that draws them while the command goes on;
`figures.draw(job, path)` draws one."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the helper process unpickles these without loading the robot's libraries
    from factorgraph_planner.robot.model import Robot
    from factorgraph_planner.trajectory import Trajectory

CLEARANCE_SAMPLES = 150  # configurations of a trajectory the clearance figure measures exactly


@dataclass(frozen=True)
class LimitsPanel:
    """One panel of limits.png: `ratio` (N, n), each joint's |value| / limit over time;
    `limit` (n,) the limits in `unit`; `what` names the quantity ("velocity", ...)."""

    what: str
    ratio: np.ndarray
    limit: np.ndarray
    unit: str


@dataclass(frozen=True)
class LimitsFigure:
    """Velocity, acceleration and joint torque of every joint over time `t` (N,) s, each as
    a fraction of its limit (1 is the limit), as the kinodynamic check measures them.
    `acceleration_enforced` False says the acceleration limit was only reported."""

    t: np.ndarray
    joint_names: tuple[str, ...]
    panels: tuple[LimitsPanel, ...]
    title: str | None = None
    acceleration_enforced: bool = True

    @classmethod
    def of_plan(cls, robot: Robot, planned: Trajectory, dynamics, title: str | None = None,
                acceleration_enforced: bool = True) -> LimitsFigure:
        """The figure of `planned`: central differences of its dense positions (rad) and
        pinocchio's inverse dynamics (`dynamics`, a `RobotDynamics`: N m, gravity included)."""
        from factorgraph_planner.robot.kinodynamic import derivatives

        qd, qdd = derivatives(planned.t, planned.q)
        tau = dynamics.torques(planned.q, qd, qdd)
        vel, acc, torque = robot.velocity_limit, robot.acceleration_limit, dynamics.torque_limit
        panels = (LimitsPanel("velocity", np.abs(qd) / vel, vel, "rad/s"),
                  LimitsPanel("acceleration", np.abs(qdd) / acc, acc, "rad/s^2"),
                  LimitsPanel("torque", np.abs(tau) / torque, torque, "N m"))
        t = np.asarray(planned.t, float)
        return cls(t, tuple(robot.joint_names), panels, title, acceleration_enforced)


@dataclass(frozen=True)
class ClearanceFigure:
    """Each obstacle's smallest distance to the robot (`distances` (B, O), m; the exact
    meshes) at times `t` (B,) s, where the robot touches itself (`self_contact` (B,)), the
    required `clearance` (m), and how many steps the trajectory has (`steps`)."""

    t: np.ndarray
    distances: np.ndarray
    self_contact: np.ndarray
    obstacle_names: tuple[str, ...]
    clearance: float
    steps: int
    title: str | None = None

    @classmethod
    def of_plan(cls, world, planned: Trajectory, clearance: float, title: str | None = None,
                samples: int = CLEARANCE_SAMPLES) -> ClearanceFigure:
        """The figure of `planned` in `world` (`World.clearance_profile` at `samples`
        evenly spread configurations)."""
        n = len(planned.t)
        idx = np.unique(np.linspace(0, n - 1, min(samples, n)).round().astype(int))
        distances, self_contact = world.clearance_profile(planned.q[idx])
        return cls(np.asarray(planned.t[idx], float), distances, self_contact,
                   tuple(o.name for o in world.obstacles), float(clearance), n, title)


POSTERIOR_SAMPLES = 20  # trajectories drawn from the posterior for posterior.png's hand paths
POSTERIOR_POINTS = 120  # times of the dense output posterior.png draws


@dataclass(frozen=True)
class PosteriorFigure:
    """The plan's posterior (`PlanResult.posterior`) over time `t` (M,) s: each joint's mean
    `q` (M, n) rad and standard deviation `q_std` (M, n), the hand's standard deviation
    `hand_std` (M,) m (first order), and the hand paths (root frame, m) of the plan (`hand`,
    (M, 3)) and of trajectories drawn from the posterior (`sampled_hands` (S, M, 3))."""

    t: np.ndarray
    joint_names: tuple[str, ...]
    q: np.ndarray
    q_std: np.ndarray
    hand_std: np.ndarray
    hand: np.ndarray
    sampled_hands: np.ndarray
    title: str | None = None

    @classmethod
    def of_plan(cls, result, posterior, hand_std: np.ndarray, title: str | None = None,
                sampled_hands: np.ndarray | None = None) -> PosteriorFigure:
        """The figure of `result` (a `PlanResult`) and its `posterior` (`hand_std` from
        `result.hand_std(posterior)`; `sampled_hands` from `result.sample_hand_paths`,
        default POSTERIOR_SAMPLES of them, seed 0)."""
        from factors.gp import interpolation_operator

        p = result.problem
        traj = result.trajectory if p.approach is None else p.dense(result.support_states)
        W = interpolation_operator(p.context.times, traj.t, p.context.order)
        q_std = np.sqrt(np.clip(np.einsum("mjj->mj", posterior.dense_covariance(W, p.robot.nq)), 0.0, None))
        hand = p.kinematics.frame_positions(traj.q, p.robot.end_effector)
        sampled = result.sample_hand_paths(POSTERIOR_SAMPLES) if sampled_hands is None else sampled_hands
        # the figure's resolution: POSTERIOR_POINTS times of the dense output (the last kept)
        k = np.unique(np.linspace(0, len(traj.t) - 1, min(POSTERIOR_POINTS, len(traj.t))).round().astype(int))
        return cls(np.asarray(traj.t, float)[k], tuple(p.robot.joint_names), np.asarray(traj.q, float)[k],
                   q_std[k], np.asarray(hand_std, float)[k], hand[k], np.asarray(sampled)[:, k], title)
