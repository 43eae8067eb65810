"""A grasp executed in PyBullet: the reach and approach, the hand closing, the lift, the hold.

The robot carries the mk3 hand (`Simulation(hand=True)`), the object is a free body (the
scene gives its mass and friction). After the planned trajectory (reach to the pre-grasp
point, approach to the grasp) the synergy closes the fingers for `CLOSE_S`, the arm lifts
the grasp centre `lift_m` straight up in `LIFT_S` (the pointing IK along the line,
`ApproachMove.follow`, keeping the palm's direction) and holds for `hold_s`. The grasp
holds when the object rose at least `MIN_LIFT_M` and still touches the hand at the end.
Frames: root frame; metres, seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from factorgraph_planner.planning.approach import ApproachMove
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.scene import Scene
from factorgraph_planner.sim.simulation import Simulation, SimulationRecord
from factorgraph_planner.trajectory import Trajectory

LIFT_M = 0.10  # m the lift raises the grasp centre
CLOSE_S = 2.0  # s the synergy closes the fingers for (1.1 s at their speed limit, and the squeeze)
LIFT_S = 1.5  # s the lift takes
MIN_LIFT_M = 0.05  # m the object must rise for a grasp to count as held
LIFT_STEP_S = 0.01  # s between the lift's samples


@dataclass
class GraspOutcome:
    """What happened to the object: `held`, its rise (m) against the lift commanded (m), the
    hand's links touching it at the end, the contacts with anything else during the reach
    (obstacle -> steps), and the records of the phases (reach, close, lift, hold)."""

    held: bool
    lift_m: float
    commanded_lift_m: float
    touching: list[str]
    other_contacts: dict[str, int]
    grasp_rpy: np.ndarray  # the end effector's orientation at the grasp (rad, root frame, fixed-axis)
    records: dict[str, SimulationRecord] = field(default_factory=dict)

    def report(self) -> dict:
        """JSON-ready figures (no records)."""
        return {"held": self.held, "lift_m": round(self.lift_m, 5), "touching_links": self.touching,
                "other_contacts": self.other_contacts}

    def reason(self) -> str | None:
        """Why the grasp did not hold (None when it did)."""
        if self.held:
            return None
        why = [f"the object rose {self.lift_m * 100:.1f} cm of the {self.commanded_lift_m * 100:.0f} cm lift "
               f"(at least {MIN_LIFT_M * 100:.0f} cm needed)"]
        if not self.touching:
            why.append("the hand no longer touches it after the hold")
        if self.other_contacts:
            touched = ", ".join(f"{k} ({v} steps)" for k, v in self.other_contacts.items())
            why.append(f"the robot touched {touched}")
        return "; ".join(why)


def lift_trajectory(robot: Robot, q_from: np.ndarray, axis: np.ndarray, lift_m: float,
                    duration: float = LIFT_S, closing_axis: np.ndarray | None = None) -> Trajectory:
    """The lift from configuration q_from: the end effector straight up `lift_m` metres on
    the minimum-jerk schedule in `duration` s, its `axis` (and `closing_axis`, when given;
    end-effector frame) kept where they point at q_from."""
    M = robot.frame_placement(q_from)
    start, direction = M.translation.copy(), M.rotation @ np.asarray(axis, float)
    closing = None if closing_axis is None else M.rotation @ np.asarray(closing_axis, float)
    move = ApproachMove(start, start + [0.0, 0.0, lift_m], direction, np.asarray(axis, float), duration,
                        None if closing_axis is None else np.asarray(closing_axis, float), closing)
    t = np.arange(0.0, duration + 0.5 * LIFT_STEP_S, LIFT_STEP_S)
    q = np.vstack([q_from, move.follow(robot, q_from, 0.0, t[1:])])
    qd = np.gradient(q, t, axis=0)
    qd[[0, -1]] = 0.0
    return Trajectory(t, q, qd, tuple(robot.joint_names))


def execute_grasp(scene: Scene, robot: Robot, trajectory: Trajectory, lift_m: float = LIFT_M,
                  hold_s: float = 2.0, frames: int = 24) -> GraspOutcome:
    """Run a grasp scene's planned `trajectory` (reach and approach, `planning.grasp.grasp_scene`)
    in PyBullet with the mk3 hand, then close, lift `lift_m` and hold `hold_s` (s)."""
    name = scene.target.object
    rpy = pin.rpy.matrixToRpy(robot.frame_placement(trajectory.q[-1]).rotation)
    with Simulation(scene, robot, hand=True) as sim:
        z0 = float(sim.object_position(name)[2])
        reach = sim.execute(trajectory, n_frames=frames)
        few = 4 if frames else 0
        close = sim.hold(CLOSE_S, closing=True, frames=few)
        up = lift_trajectory(robot, sim.joint_positions(), np.asarray(scene.robot.approach_axis), lift_m,
                             closing_axis=scene.robot.closing_axis)
        lift = sim.execute(up, n_frames=2 * few, from_current=True)
        held = sim.hold(hold_s, frames=few)
        rise = float(sim.object_position(name)[2]) - z0
        touching = sim.hand_contacts(name)
    other = {k: v for k, v in reach.contact_bodies.items() if k != name}
    return GraspOutcome(rise >= MIN_LIFT_M and bool(touching), rise, lift_m, touching, other, np.asarray(rpy),
                        {"reach": reach, "close": close, "lift": lift, "hold": held})
