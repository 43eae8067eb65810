"""A grasp's approach: the straight, timed move that ends a reach with `target.approach_distance`.

The factor graph plans the reach to the pre-grasp point p_pre = target - distance * a (a: the
unit approach direction, root frame), arriving at rest with the hand's approach axis along a
(`reach_part`: the scene's reach with that target, over `planning.duration`). The approach
follows it, `approach_duration` seconds more, as a Cartesian move, as grasping pipelines
make it: the hand goes from where the reach left it to the target along the straight line
between them on a minimum-jerk schedule (at rest at both ends), its approach axis turning
from where the reach left it to a on the same schedule, each step's configuration from the
pointing IK warm-started at the previous one (`ApproachMove.follow`). The exact check then
verifies the whole trajectory, the line and the pre-grasp point included (`World.check`).
Frames: root frame; metres, seconds, radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from factorgraph_planner.robot.ik import solve_pointing_ik
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.scene import Scene

LIMIT_MARGIN_RAD = 0.01  # the approach's IK stays this far inside the joint limits
PATH_DEGREE = 5  # of the approach's joint path in its schedule s
IK_SAMPLES = 30  # times of the approach the IK solves at (the path's fit reads them); at most all


def minimum_jerk(s: np.ndarray) -> np.ndarray:
    """The minimum-jerk profile 10 s^3 - 15 s^4 + 6 s^5 of the elapsed fractions s in [0, 1]:
    0 to 1 with zero velocity and acceleration at both ends."""
    s = np.clip(np.asarray(s, float), 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


# Fractions of an approach at which a grasp candidate's is checked before its reach is planned
# (`ApproachMove.hand_clash`, `TrajectoryProblem.approach_end_clash`): the hand's last stretch,
# where it comes among the object's neighbours.
APPROACH_PROBES = (0.5, 0.75, 1.0)


@dataclass(frozen=True)
class ApproachMove:
    """The approach of a scene with `target.approach_distance`: its pre-grasp point and
    target (3,), direction a and the end effector's approach axis (unit, root and end-effector
    frames) and its duration (s); with a roll, the direction the end effector's
    `closing_axis` keeps (`closing`, root frame, either sense)."""

    pregrasp: np.ndarray
    target: np.ndarray
    direction: np.ndarray
    axis: np.ndarray
    duration: float
    closing_axis: np.ndarray | None = None
    closing: np.ndarray | None = None

    @staticmethod
    def of(scene: Scene) -> ApproachMove | None:
        """The scene's approach, or None when it asks for none (no `target.approach_distance`)."""
        tgt = scene.target
        if tgt.approach_distance is None:
            return None
        scene.check_approach()  # the end effector's approach axis is given
        a = np.asarray(tgt.approach, float)
        target = np.asarray(tgt.position, float)
        rolled = tgt.closing is not None
        return ApproachMove(target - tgt.approach_distance * a, target, a,
                            np.asarray(scene.robot.approach_axis, float), float(tgt.approach_duration),
                            np.asarray(scene.robot.closing_axis, float) if rolled else None,
                            np.asarray(tgt.closing, float) if rolled else None)

    def hand_clash(self, world, frame: str, clearance: float,
                   fractions: tuple[float, ...] = APPROACH_PROBES) -> tuple[float, float, str, str] | None:
        """With a named roll (`closing`): the links rigid with `frame` (a hand's, `frame` the
        end effector) posed as a body on this approach's line at the `fractions` of its
        length (1: the target) in its orientation, the approach axis along `direction` and
        the closing axis along `closing`, with either sense of it: None where one sense keeps
        `clearance` (m) from every obstacle of `world` (a `geometry.world.World`) they may not
        touch at every fraction, else the first sense's first clash (fraction, distance in m,
        link, obstacle). Without a named roll None: the hand's roll is the IK's to choose."""
        if self.closing is None:
            return None
        body = np.stack([self.axis, self.closing_axis, np.cross(self.axis, self.closing_axis)], axis=1)
        first = None
        for sense in (1.0, -1.0):
            c = sense * self.closing
            root_R_frame = np.stack([self.direction, c, np.cross(self.direction, c)], axis=1) @ body.T
            for fraction in fractions:
                at = self.pregrasp + fraction * (self.target - self.pregrasp)
                clash = world.rigid_links_clash(frame, root_R_frame, at, clearance)
                if clash is not None:
                    first = first or (fraction, *clash)
                    break
            else:
                return None
        return first

    def reach_part(self, scene: Scene) -> Scene:
        """The scene whose plan the approach continues: the target at the pre-grasp point,
        within half the approach's line tolerance (so the line from where it ends stays
        within the tolerance), the same approach direction, the scene's duration and steps
        (the approach takes its `duration` after them)."""
        tgt = scene.target
        return scene.model_copy(update={"target": tgt.model_copy(update={
            "position": tuple(float(x) for x in self.pregrasp), "approach_distance": None,
            "tolerance": min(tgt.tolerance, 0.5 * tgt.approach_line_tolerance)})})

    def follow(self, robot: Robot, q_from: np.ndarray, t_from: float, times: np.ndarray,
               joint_damping: np.ndarray | None = None) -> np.ndarray:
        """Configurations (len(times), n) of the approach at `times` (s, after t_from, the
        last at t_from + duration), from configuration q_from: the hand on the straight line
        from its place at q_from to the target, its axis turning from its direction at
        q_from to the approach direction, both on the minimum-jerk schedule s(t).

        At `IK_SAMPLES` of the times, evenly spread and the last among them, the configuration
        comes from the pointing IK warm-started at the previous one, `LIMIT_MARGIN_RAD`
        inside the joint limits, with `joint_damping` (n,) on the joints that should move
        least (the torso's, which would swing the rest of the body). The joint path at every
        time is then the least-squares polynomial
        q(s) = q_from + sum_k c_k s^k (k = 1..`PATH_DEGREE`) through them: a joint reaching
        its (narrowed) limit bends the IK's path, which the polynomial smooths (a kink is an
        acceleration step), and its overshoot stays inside the true limits. As s has zero
        velocity and acceleration at both ends, so has the path. The exact check measures
        what the smoothing costs the line."""
        M = robot.frame_placement(q_from)
        p0, v0 = M.translation.copy(), M.rotation @ self.axis
        s = minimum_jerk((np.asarray(times, float) - t_from) / self.duration)
        q_from = np.asarray(q_from, float)
        lower = np.minimum(robot.lower + LIMIT_MARGIN_RAD, q_from)
        upper = np.maximum(robot.upper - LIMIT_MARGIN_RAD, q_from)
        at = np.unique(np.linspace(0, len(s) - 1, min(IK_SAMPLES, len(s))).round().astype(int))
        samples = np.empty((len(at), robot.nq))
        q = q_from
        for k, sk in enumerate(s[at]):
            direction = (1.0 - sk) * v0 + sk * self.direction
            direction /= np.linalg.norm(direction)
            # converged to 1e-10 rad: the samples are the fit's data
            q, _, _ = solve_pointing_ik(robot, p0 + sk * (self.target - p0), self.axis, direction, q,
                                        iterations=50, stall=1e-10, lower=lower, upper=upper,
                                        joint_damping=joint_damping, closing_axis=self.closing_axis,
                                        closing=self.closing)
            samples[k] = q
        basis = np.stack([s**k for k in range(1, PATH_DEGREE + 1)], axis=1)
        coefficients, *_ = np.linalg.lstsq(basis[at], samples - q_from, rcond=None)
        return np.clip(q_from + basis @ coefficients, robot.lower, robot.upper)
