"""Generated replanning scenarios: the seed plan with an obstacle dropped on its path.

Used by the replanning benchmarks and tests. An event is a time (s) and a box placed on
the planned hand path some time ahead of it, not touching the robot at the event time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from factorgraph_planner.planning.problem import PlanResult, TrajectoryProblem
from factorgraph_planner.scene import BoxObstacle, EventSpec, MotionSpec, SphereObstacle


@dataclass(frozen=True)
class ReplanScenario:
    """At `t_event` seconds `box` appears (root frame)."""

    t_event: float
    box: BoxObstacle


def drop_scenarios(problem: TrajectoryProblem, plan: PlanResult, n: int = 20, size: float = 0.05,
                   times=(0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0),
                   leads=(0.6, 1.0, 1.4, 1.8, 2.2, 2.6)) -> list[ReplanScenario]:
    """Up to n scenarios: for each event time and lead, a cube of `size` metres centred on
    the hand's planned position `lead` seconds after the event; kept if the robot at the
    event time is clear of it by the scene's clearance and the target can still be reached
    (`_goal_left`): a box that takes the target leaves no plan to find."""
    traj = plan.trajectory
    out = []
    for t in times:
        q_now = traj.q[int(np.searchsorted(traj.t, t))]
        for lead in leads:
            t_box = t + lead
            if t_box >= traj.t[-1] - 0.3:
                continue
            centre = problem.robot.frame_position(traj.q[int(np.searchsorted(traj.t, t_box))])
            box = BoxObstacle(type="box", name=f"drop_{t:.1f}_{lead:.1f}", size=(size,) * 3,
                              position=tuple(np.round(centre, 4).tolist()))
            scene = problem.scene.model_copy(update={"obstacles": list(problem.scene.obstacles) + [box]})
            world = problem.world.with_scene(scene)
            d, _, obs = world.distance(q_now)
            if d > problem.scene.planning.clearance + 0.01 and _goal_left(problem, plan, scene, world):
                out.append(ReplanScenario(float(t), box))
            if len(out) == n:
                return out
    return out


def _goal_left(problem: TrajectoryProblem, plan: PlanResult, scene, world) -> bool:
    """Whether the changed `scene` (its `world`) keeps a collision-free configuration within
    the target's tolerance: the plan's own final one, else one of the goal IK's restarts
    (`TrajectoryProblem.goal_restarts`, 104 seeds on the seed scene). Boxes dropped next to
    the target on the jerk prior's plan left none in 8 of its 75 held-out scenarios (three
    with the target inside the box)."""
    if world.configuration_free(plan.trajectory.q[-1], scene.planning.clearance):
        return True
    changed = TrajectoryProblem.from_scene(scene, robot=problem.robot, world=world, spheres=problem.spheres,
                                           prior=problem.prior)
    return changed.goal_restarts()[3]


HELD_OUT_SETS = {
    # not the 20 benchmark scenarios the replanner's settings were chosen on: other leads,
    # a larger and a smaller box at other event times (other_leads was also looked at while
    # choosing run 12's damping, BENCHMARKS.md: it is the less held out of the three)
    "other_leads": {"size": 0.05, "leads": (0.8, 1.2, 1.6, 2.0, 2.4)},
    "larger_box": {"size": 0.07, "times": (0.75, 1.25, 1.75, 2.25, 2.75), "leads": (0.7, 1.1, 1.5, 1.9, 2.3)},
    "smaller_box": {"size": 0.035, "times": (0.75, 1.25, 1.75, 2.25, 2.75), "leads": (0.9, 1.3, 1.7, 2.1)},
}


def held_out_scenarios(problem: TrajectoryProblem, plan: PlanResult) -> dict[str, list[ReplanScenario]]:
    """Every scenario of each `HELD_OUT_SETS` entry (53 on the seed plan), by set name."""
    return {name: drop_scenarios(problem, plan, n=1000, **kw) for name, kw in HELD_OUT_SETS.items()}


@dataclass(frozen=True)
class ReactiveScenario:
    """A world that changes mid-reach, for the camera in the loop: its `kind` (dropped,
    removed, slid, swung), a name, and the world's events (root frame, seconds)."""

    kind: str
    name: str
    events: tuple[EventSpec, ...]


def _hand_at(problem: TrajectoryProblem, plan: PlanResult, t: float) -> np.ndarray:
    traj = plan.trajectory
    return problem.robot.frame_position(traj.q[min(int(np.searchsorted(traj.t, t)), len(traj.t) - 1)])


def _clear_of(problem: TrajectoryProblem, plan: PlanResult, obs, times, margin: float = 0.01) -> bool:
    """Whether the plan's configurations at `times` keep the clearance plus `margin` from `obs`."""
    traj = plan.trajectory
    world = problem.world
    need = problem.scene.planning.clearance + margin
    return all(world.distance_to(obs, traj.q[min(int(np.searchsorted(traj.t, t)), len(traj.t) - 1)]) > need
               for t in times)


def reactive_scenarios(problem: TrajectoryProblem, plan: PlanResult,
                       per_kind: int = 5) -> list[ReactiveScenario]:
    """`per_kind` scenarios of each kind on `plan`'s hand path (the camera's benchmark):

    - dropped: `drop_scenarios`' cubes the camera can see (not under the table), every fourth;
    - removed: the same cubes taken away again 1.2 s after they fell;
    - slid: a 5 cm wide box standing on the table, its top as high as the hand's planned
      point at 4.4-5.3 s, appearing 0.5 s in 12 cm to one side of it and pushed there
      (0.06-0.1 m/s), stopping 1.5-2 s before the hand is due; kept where it starts clear
      of the whole plan and leaves the plan's goal configuration clear where it stops;
    - swung: a 3 cm sphere on a 0.3 m pendulum over the hand's planned point at 2.5-5.25 s,
      appearing 0.5 s in at the top of its swing (0.5 rad out, clear of the whole plan), let
      go so that it passes through the point 1-2 s before the hand is due and swings up to
      the other side, where it stops (half a period of 3 s; 0.31 m/s at the bottom).

    A drop is kept only if the plan keeps the clearance plus 1 cm from it when it appears
    (no obstacle hits the robot before it can be seen)."""
    table_top = max(o.position[2] + o.size[2] / 2 for o in problem.scene.obstacles if o.name == "table")
    seen = [d for d in drop_scenarios(problem, plan, n=40) if d.box.position[2] > table_top]  # not under it
    drops = seen[::4][:per_kind]
    out = [ReactiveScenario("dropped", d.box.name, (EventSpec(t=d.t_event, add=d.box),)) for d in drops]
    out += [ReactiveScenario("removed", f"{d.box.name}_removed", (
        EventSpec(t=d.t_event, add=d.box), EventSpec(t=d.t_event + 1.2, remove=d.box.name))) for d in drops]
    slides = []
    for i, t_box in enumerate((4.4, 4.6, 4.8, 5.0, 5.2, 4.5, 4.7, 4.9, 5.1, 5.3)):
        for sign in (1, -1):  # pushed in from either side of the hand's way, where it starts clear
            slide = _slide(problem, plan, t_box, (0.06, 0.08, 0.1)[i % 3], (1.5, 2.0)[i % 2], sign, table_top)
            if slide is not None:
                slides.append(slide)
                break
    out += slides[:per_kind]
    swings = []
    for i, t_box in enumerate((2.5, 3.0, 3.5, 4.0, 4.5, 2.75, 3.25, 3.75, 4.25, 4.75, 5.0, 5.25)):
        for sign in (1, -1):  # let go on either side of the hand's way, where it starts clear
            swing = _swing(problem, plan, t_box, (1.0, 1.5, 2.0)[i % 3], sign)
            if swing is not None:
                swings.append(swing)
                break
    return out + swings[:per_kind]


def _slide(problem: TrajectoryProblem, plan: PlanResult, t_box: float, speed: float, stop_ahead: float,
           sign: int, table_top: float) -> ReactiveScenario | None:
    """The slid box of `reactive_scenarios` for the hand's planned point at t_box (s), pushed
    at `speed` (m/s) from the `sign` side of the hand's way, stopping `stop_ahead` s before the
    hand is due; None where it would not start clear of the plan or would block its goal."""
    traj = plan.trajectory
    p = _hand_at(problem, plan, t_box)
    side = _across_path(problem, plan, t_box) * sign
    height = p[2] - table_top  # its top as high as the hand's planned point
    end = np.r_[p[:2], table_top + height / 2]
    start = end - np.r_[0.12 * side, 0.0]
    box = BoxObstacle(type="box", name=f"slid_{t_box:.1f}", size=(0.05, 0.05, round(float(height), 4)),
                      position=tuple(np.round(start, 4).tolist()))
    moved = box.model_copy(update={"position": tuple(np.round(end, 4).tolist())})
    t_move = t_box - stop_ahead - 0.12 / speed
    if (t_move < 1.0 or not _on_table(problem, box) or not _on_table(problem, moved)
            or not _clear_of(problem, plan, box, traj.t[::10])
            or not _clear_of(problem, plan, moved, traj.t[-1:])):
        return None
    return ReactiveScenario("slid", box.name, (
        EventSpec(t=0.5, add=box),
        EventSpec(t=round(float(t_move), 3), move=MotionSpec(
            obstacle=box.name, velocity=tuple((speed * np.r_[side, 0.0]).tolist()),
            duration=round(0.12 / speed, 3)))))


def _swing(problem: TrajectoryProblem, plan: PlanResult, t_box: float, ahead: float,
           sign: int) -> ReactiveScenario | None:
    """The swung sphere of `reactive_scenarios` over the hand's planned point at t_box (s),
    let go on the `sign` side of the hand's way so that it passes the point `ahead` s before
    the hand is due; None where it would not start clear of the plan."""
    arm, amplitude, period = 0.3, 0.5, 3.0
    p = _hand_at(problem, plan, t_box)
    across = _across_path(problem, plan, t_box) * sign
    axis = np.r_[across[1], -across[0], 0.0]  # horizontal, along the hand's way: it swings across it
    side = np.cross(axis, (0, 0, 1))
    pivot = p + (0, 0, arm)
    start = pivot + arm * (np.sin(amplitude) * side - np.cos(amplitude) * np.array([0, 0, 1.0]))
    bob = SphereObstacle(type="sphere", name=f"swung_{t_box:.2f}", radius=0.03,
                         position=tuple(np.round(start, 4).tolist()))
    t_move = t_box - ahead - period / 4
    if t_move < 0.8 or not _clear_of(problem, plan, bob, plan.trajectory.t[::10]):
        return None
    # a turn about `axis` (right hand) takes the bob from `side` down through the point
    return ReactiveScenario("swung", bob.name, (
        EventSpec(t=0.5, add=bob),
        EventSpec(t=round(t_move, 3), move=MotionSpec(
            obstacle=bob.name, pivot=tuple(np.round(pivot, 4).tolist()), axis=tuple(axis.tolist()),
            amplitude=amplitude, period=period, duration=period / 2))))


def _across_path(problem: TrajectoryProblem, plan: PlanResult, t: float) -> np.ndarray:
    """The horizontal unit vector (2,) across the hand's planned way at time t (s): its
    horizontal velocity turned by 90 degrees (the y axis where the hand moves vertically)."""
    way = (_hand_at(problem, plan, t + 0.1) - _hand_at(problem, plan, t - 0.1))[:2]
    if np.linalg.norm(way) < 1e-6:
        return np.array([0.0, 1.0])
    way /= np.linalg.norm(way)
    return np.array([-way[1], way[0]])


def _on_table(problem: TrajectoryProblem, box: BoxObstacle) -> bool:
    """Whether the box's footprint lies on the table (the scene's obstacle named table)."""
    table = next(o for o in problem.scene.obstacles if o.name == "table")
    lo = np.asarray(table.position[:2]) - np.asarray(table.size[:2]) / 2
    hi = np.asarray(table.position[:2]) + np.asarray(table.size[:2]) / 2
    half = np.asarray(box.size[:2]) / 2
    c = np.asarray(box.position[:2])
    return bool(((c - half) >= lo).all() and ((c + half) <= hi).all())
