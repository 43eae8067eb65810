"""The reactive reach: PyBullet executes the plan, the world changes, iSAM2 updates it.

At an event's time the new obstacle appears in the simulation (or the target moves). The
robot keeps following its current plan while the update is computed; the update is posed
at `t_event + latency` (the state the old plan reaches by then) and the robot switches to
the new plan at that time, without stopping. The simulation does not advance during the
computation, so each update's measured wall time is compared with the latency budget: an
update slower than its budget would have switched too late on a real robot and is reported
as such. Times in seconds, positions in the root frame (metres).
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.extras import load
from factorgraph_planner.geometry.motion import Truth, check_over_time
from factorgraph_planner.perception.change import ChangeParams
from factorgraph_planner.planning.problem import TrajectoryProblem
from factorgraph_planner.planning.replan import Replanner, escape_clearance, scratch_problem
from factorgraph_planner.scene import BoxObstacle, EventSpec, Scene, SphereObstacle
from factorgraph_planner.sim.simulation import Simulation, execution_verdict
from factorgraph_planner.trajectory import Trajectory

pb = load("sim", "pybullet", "simulation in PyBullet")

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_VEC = rf"\[\s*({_NUM})\s*,\s*({_NUM})\s*,\s*({_NUM})\s*\]"


def parse_event(text: str, index: int = 0) -> EventSpec:
    """An event from the command line: "t=1.5: box [x,y,z] size [sx,sy,sz]",
    "t=1.5: sphere [x,y,z] radius r" or "t=1.0: target [x,y,z]" (root frame, metres)."""
    where = f"--event {index + 1}"
    m = re.fullmatch(rf"\s*t\s*=\s*({_NUM})\s*:\s*(\w+)\s+{_VEC}\s*(.*)", text)
    if not m:
        raise PlannerInputError(
            f"cannot read {text!r}; expected 't=1.5: box [x,y,z] size [sx,sy,sz]', "
            "'t=1.5: sphere [x,y,z] radius r' or 't=1.0: target [x,y,z]'",
            field=where,
        )
    t, kind, rest = float(m.group(1)), m.group(2), m.group(6).strip()
    position = (float(m.group(3)), float(m.group(4)), float(m.group(5)))
    try:
        if kind == "target" and not rest:
            return EventSpec(t=t, target=position)
        if kind == "box" and (size := re.fullmatch(rf"size\s+{_VEC}", rest)):
            extents = tuple(float(v) for v in size.groups())
            return EventSpec(
                t=t,
                add=BoxObstacle(type="box", name=f"event{index + 1}_box", position=position, size=extents),
            )
        if kind == "sphere" and (radius := re.fullmatch(rf"radius\s+({_NUM})", rest)):
            r = float(radius.group(1))
            return EventSpec(
                t=t,
                add=SphereObstacle(
                    type="sphere", name=f"event{index + 1}_sphere", position=position, radius=r
                ),
            )
    except ValueError as exc:  # pydantic: sizes not positive and the like
        raise PlannerInputError(str(exc).splitlines()[-1].strip(), field=where) from None
    raise PlannerInputError(f"cannot read {text!r}: unknown kind {kind!r} or its parameters", field=where)


@dataclass
class Reaction:
    """One event and the update that answered it: `update_time_s` (s) the computation
    of the answer without its exact checks (the replanner's `ReplanUpdate.update_time_s`,
    plus the plan from scratch's `solve_time_s` when that answered), `wall_time_s` (s)
    everything from the event to the answer, the checks too, which `in_time` compares
    with the latency budget."""

    t_event: float
    t_switch: float
    change: str
    update_time_s: float
    wall_time_s: float
    iterations: int
    verified: bool
    reason: str | None
    in_time: bool
    # "isam2"; "from scratch" when the update did not verify; "kept" (the followed plan still
    # passes) or "hold" (the robot holds still) when neither did; "from scratch (held)"
    method: str = "isam2"

    def as_dict(self) -> dict:
        """JSON-ready dict."""
        return dict(self.__dict__)


@dataclass
class ReactiveRun:
    """The simulated run: what was executed, each reaction, and the simulation's record."""

    scene: Scene
    plan_success: bool
    executed: Trajectory
    reactions: list[Reaction]
    record: object
    record_robot: object
    report: dict = field(default_factory=dict)
    # with the camera in the loop: each obstacle the events add or move, its true centre at
    # the record's times (N, 3), NaN while it is not there (root frame, m)
    tracks: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        """Every update verified and in time, no contact at all, hand within 2 cm at the end."""
        return bool(self.report.get("success"))


HAND_TOLERANCE_M = 0.02
# seconds from an event to the switch: several times the wall time of an update with its
# verification (BENCHMARKS.md, "Replanning"), so the switch does not wait on a slow one; a
# plan from scratch may need more
DEFAULT_LATENCY_S = 0.5
# with the camera in the loop: from the frame that saw a change to the switch (the latency
# bar of an update from image to plan is 20 ms median, 40 ms p95; this leaves room for a
# plan from scratch less)
DEFAULT_PERCEIVE_LATENCY_S = 0.2
DEFAULT_CAMERA_HZ = 30.0


def _shifted(traj: Trajectory, offset: float) -> Trajectory:
    """The trajectory with its clock moved by `offset` seconds."""
    return Trajectory(traj.t + offset, traj.q, traj.qd, traj.joint_names)


def run_reactive(
    scene: Scene,
    events: list[EventSpec] | None = None,
    latency: float | None = None,
    n_frames: int = 24,
    progress: Callable[[str], None] | None = None,
    fallback: bool = True,
    perceive: bool = False,
    camera_hz: float = DEFAULT_CAMERA_HZ,
    change_params: ChangeParams | None = None,
) -> ReactiveRun:
    """Plan `scene`, execute it in PyBullet and answer each event (default: the scene's
    `events`) with an iSAM2 update switched in `latency` seconds (default
    `DEFAULT_LATENCY_S`) after the event. With `fallback`, an update that does not verify is
    replaced by a plan of the rest from scratch (same latency budget; the reaction records
    which one answered). An answer that verifies neither way is never executed: the robot
    keeps the plan it follows where that passes the check in the changed world, else holds
    still (`_keep_or_hold`) and plans again from where it holds every `RETRY_S` until a plan
    verifies (`_plan_from_hold`). The stages: the events checked (`_pending_events`), the plan,
    each event applied to the simulated world (`_apply_event`) and answered (`_answer`), the
    run's report (`_run_report`).

    With `perceive`, the obstacle events only change the simulated world (they add, remove
    or move obstacles): the planner is not told (a new target, the user's command, it is).
    The scene's depth camera renders at `camera_hz` while the robot moves, and what it sees
    change against the static scene of its first frames (`sim.sensing.SensingLoop`) is
    answered `latency` (default `DEFAULT_PERCEIVE_LATENCY_S`) after the frame; each answer is
    also checked against the true geometry of the moment, a robot holding still plans again
    from where it holds, and the executed motion is checked against the true, moving world
    (`geometry.motion.check_over_time`). The report's `perception` gives every frame's
    latency (perception, update, check; rendering apart)."""
    _check_removals(scene, events if events is not None else scene.events)
    if perceive:
        return _run_perceiving(scene, events, DEFAULT_PERCEIVE_LATENCY_S if latency is None else latency,
                               n_frames, progress, fallback, camera_hz, change_params)
    latency = DEFAULT_LATENCY_S if latency is None else latency
    say = progress or (lambda _m: None)
    pending = _pending_events(scene, events, latency)
    moving = [i for i, ev in enumerate(events if events is not None else scene.events) if ev.move is not None]
    if moving:
        raise PlannerInputError("an obstacle's motion is seen, not told: run it with the camera in the loop "
                                "(--perceive)", file=scene.source_file, field=f"events.{moving[0]}.move")
    horizon = scene.planning.duration
    say("planning the reach")
    problem = TrajectoryProblem.from_scene(scene)
    plan = problem.solve()
    active = _Active(Replanner(problem, initial=plan), 0.0, plan.trajectory,
                     clearance=scene.planning.clearance)
    reactions: list[Reaction] = []
    switches: list[tuple[float, Trajectory]] = []
    target = np.asarray(scene.target.position, float)
    next_retry = 0.0

    def controller(t: float, sim) -> Trajectory | None:
        nonlocal target, next_retry
        while pending and t >= pending[0].t - 1e-9:
            ev = pending.pop(0)
            t_switch = min(t + latency, horizon)
            change, target = _apply_event(sim, ev, target)
            say(f"t = {t:.2f} s: {change}; updating for t = {t_switch:.2f} s")
            reaction, traj = _answer(active, ev, t, t_switch, change, latency, fallback, say)
            reactions.append(reaction)
            switches.append((t_switch, traj))
        # holding still (its switch made, no other pending): plan again from where it holds,
        # every RETRY_S until one verifies, as the perceiving run does
        if active.holding and not switches and t >= next_retry and t + latency < horizon:
            next_retry = _retry_from_hold(active, t, latency, say, reactions, switches)[1]
        if switches and t >= switches[0][0] - 1e-9:
            return switches.pop(0)[1]
        return None

    say("executing in PyBullet")
    with Simulation(scene, problem.robot) as sim:
        rec = sim.execute(plan.trajectory, n_frames=n_frames, controller=controller)
    executed = Trajectory(
        rec.t, rec.q_cmd, np.gradient(rec.q_cmd, rec.t, axis=0), plan.trajectory.joint_names
    )
    report = _run_report(scene, plan, reactions, rec.report(target), latency, target)
    return ReactiveRun(scene, plan.success, executed, reactions, rec, problem.robot, report)


def _run_perceiving(scene: Scene, events: list[EventSpec] | None, latency: float, n_frames: int,
                    progress: Callable[[str], None] | None, fallback: bool, camera_hz: float,
                    change_params: ChangeParams | None) -> ReactiveRun:
    """`run_reactive` with the sensing loop (its `perceive`)."""
    from factorgraph_planner.sim.sensing import latency_summary

    if not (math.isfinite(camera_hz) and 0.5 <= camera_hz <= 200):
        raise PlannerInputError(f"a camera rate of 0.5-200 Hz, got {camera_hz}", field="--camera-hz")
    say = progress or (lambda _m: None)
    pending = sorted(events if events is not None else scene.events, key=lambda e: e.t)
    truth = Truth(scene, pending)  # the world's events checked before the plan
    say("planning the reach")
    problem = TrajectoryProblem.from_scene(scene)
    plan = problem.solve()
    run = _Perceiving(scene, problem, Replanner(problem, initial=plan), latency, fallback, camera_hz,
                      change_params, say, pending, truth)
    say(f"executing in PyBullet with the camera at {camera_hz:g} Hz")
    with Simulation(scene, problem.robot) as sim:
        rec = sim.execute(plan.trajectory, n_frames=n_frames, controller=run.controller)
    executed = Trajectory(rec.t, rec.q_cmd, np.gradient(rec.q_cmd, rec.t, axis=0),
                          plan.trajectory.joint_names)
    report = _run_report(scene, plan, run.reactions, rec.report(run.target), latency, run.target)
    # what was executed, against the world as it was at each moment (moving obstacles too)
    say("checking the executed motion against the true world")
    executed_check = check_over_time(problem.world, run.world, rec.t, rec.q_cmd)
    report["executed_check"] = executed_check.as_dict()
    report["success"] = (report["success"] and executed_check.success
                         and all(f.true_verified is not False for f in run.frames))
    loop = run.loop
    report["perception"] = {
        "camera_hz": camera_hz, "static_render_s": loop.static_render_s if loop else None,
        "static_perception_s": loop.static_perception_s if loop else None,
        "summary": latency_summary(run.frames), "frames": [f.as_dict() for f in run.frames]}
    return ReactiveRun(scene, plan.success, executed, run.reactions, rec, problem.robot, report,
                       _tracks(truth, rec.t))


def _tracks(truth: Truth, t: np.ndarray) -> dict[str, np.ndarray]:
    """The true centre (N, 3) at times t of each obstacle the events add or move (NaN while
    it is not there)."""
    names = [ev.add.name if ev.add is not None else ev.move.obstacle for ev in truth.events
             if ev.add is not None or ev.move is not None]
    out = {n: np.full((len(t), 3), np.nan) for n in dict.fromkeys(names)}
    for k, when in enumerate(t.tolist()):
        for o in truth.obstacles_at(when):
            if o.name in out:
                out[o.name][k] = o.position
    return out


class _Perceiving:
    """The controller of a perceiving run: the world's events applied to the simulation,
    the camera's frames at its rate, what they show changed answered by the replanner."""

    def __init__(self, scene: Scene, problem: TrajectoryProblem, replanner: Replanner, latency: float,
                 fallback: bool, camera_hz: float, change_params: ChangeParams | None,
                 say: Callable[[str], None], pending: list[EventSpec], truth: Truth):
        self.scene, self.problem, self.latency, self.fallback = scene, problem, latency, fallback
        self.period, self.params, self.say, self.pending = 1.0 / camera_hz, change_params, say, pending
        self.active = _Active(replanner, 0.0, replanner.initial.trajectory,
                              clearance=scene.planning.clearance)
        self.next_retry = 0.0
        self.reactions: list[Reaction] = []
        self.switches: list[tuple[float, Trajectory]] = []
        self.frames: list = []
        self.target = np.asarray(scene.target.position, float)
        self.world = truth  # the world as it is at any time: the scene and its events
        self.loop = None
        self.next_frame = 0.0

    def controller(self, t: float, sim) -> Trajectory | None:
        """`Simulation.execute`'s controller: events, then a frame when one is due, then the
        switch to an answer whose time has come."""
        from factorgraph_planner.sim.sensing import SensingLoop

        if self.loop is None:  # the static scene: the first frame, before anything moves
            self.loop = SensingLoop(sim, self.scene.perception, self.problem.world, self.problem.spheres,
                                    np.asarray(self.scene.robot.start, float), self.params)
            self.next_frame = self.period
        while self.pending and t >= self.pending[0].t - 1e-9:
            ev = self.pending.pop(0)
            change, self.target = _apply_event(sim, ev, self.target)
            if ev.target is not None and t + self.latency < self.scene.planning.duration:
                # a new target is the user's command, not something to see: the planner is told
                reaction, traj = _answer(self.active, ev, t, t + self.latency, change, self.latency,
                                         self.fallback, self.say)
                self.reactions.append(reaction)
                self.switches.append((t + self.latency, traj))  # in time order: one latency for all
            else:
                self.say(f"t = {t:.2f} s: {change} (the planner is not told)")
        present = set(sim.obstacles.values())
        for name, motion in self.world.motions():  # moving obstacles where they are now
            if motion.t0 <= t <= motion.t1 + self.period and name in present:
                sim.move_obstacle(name, motion.position(t))
        if t >= self.next_frame - 1e-9:
            self.next_frame += self.period
            self._frame(t, sim)
        if self.switches and t >= self.switches[0][0] - 1e-9:
            return self.switches.pop(0)[1]
        return None

    def _frame(self, t: float, sim) -> None:
        record, seen = self.loop.frame(t, sim.joint_positions())
        self.frames.append(record)
        if t + self.latency >= self.scene.planning.duration:
            return
        if not seen:
            if self.active.holding and t >= self.next_retry:
                self._retry(t, record)
            return
        t_switch = t + self.latency
        change = "; ".join([f"{n} gone" for n in seen.remove]
                           + [f"box {o.name} at {list(o.position)} size {list(o.size)}" for o in seen.add])
        reaction, traj = answer_change(self.active, t, t_switch, f"seen: {change}", self.latency,
                                          self.fallback, self.say, add=seen.add, remove=seen.remove)
        record.update_s = reaction.update_time_s
        record.check_s = max(0.0, reaction.wall_time_s - reaction.update_time_s)
        record.change, record.verified = change, reaction.verified
        ahead = traj.t >= t_switch - 1e-9  # the answer from its switch on
        if ahead.sum() > 1:  # against the true geometry of the moment (not in the latency)
            true_world = self.problem.world.with_scene(self.world.scene_at(t))
            checked = true_world.check(traj.t[ahead], traj.q[ahead], start=traj.q[ahead][0], fail_fast=True)
            record.true_verified = bool(checked.success)
        self.say(f"t = {t:.2f} s: seen {change}; update {reaction.update_time_s * 1e3:.1f} ms")
        self.reactions.append(reaction)
        self.switches.append((t_switch, traj))

    def _retry(self, t: float, record) -> None:
        """The robot holds still (no verified answer to a change): plan the rest from scratch
        from where it holds (`_plan_from_hold`), switched in at t + latency when it verifies;
        else try again `RETRY_S` later."""
        reaction, self.next_retry = _retry_from_hold(self.active, t, self.latency, self.say, self.reactions,
                                                     self.switches)
        record.update_s, record.check_s = reaction.update_time_s, max(0.0, reaction.wall_time_s
                                                                       - reaction.update_time_s)
        record.change, record.verified = reaction.change, reaction.verified


def _plan_from_hold(active: _Active, t: float, t_switch: float, change: str, latency: float,
                    say: Callable[[str], None]) -> tuple[Reaction, Trajectory]:
    """The robot holds still: the rest planned from scratch from where it holds, at rest,
    for the switch at t_switch (s); when it verifies it becomes the active replanner's plan
    and the robot moves again, else it keeps holding. Returns the reaction and the
    trajectory to follow."""
    rp = active.replanner
    t0 = time.perf_counter()
    state = np.zeros_like(rp.state_at(0.0))
    state[: len(active.following.q[0])] = active.following.q[-1]  # held: at rest
    fresh = None
    try:
        fresh_problem = _scratch(rp.problem, state, t_switch - active.offset, active.clearance)
    except PlannerInputError as exc:
        ok, reason, computed = False, f"no plan from where the robot holds: {exc.reason}", 0.0
    else:
        fresh = fresh_problem.solve()
        ok, reason, computed = fresh.success, fresh.report.reason, fresh.report.solve_time_s
    wall = time.perf_counter() - t0
    reaction = Reaction(t, t_switch, change, computed, wall, 0, ok, reason, wall <= latency,
                        "from scratch (held)")
    if not ok:
        return reaction, active.following
    say(f"t = {t:.2f} s: planned again from where the robot holds")
    traj = _shifted(fresh.trajectory, t_switch)
    active.replanner, active.offset = Replanner(fresh_problem, initial=fresh), t_switch
    active.following, active.holding = traj, False
    return reaction, traj


RETRY_S = 0.5  # s of the reach between two plans from scratch while the robot holds still


def _retry_from_hold(active: _Active, t: float, latency: float, say: Callable[[str], None],
                     reactions: list[Reaction], switches: list[tuple[float, Trajectory]]
                     ) -> tuple[Reaction, float]:
    """A robot holding still at t (s) plans again from where it holds (`_plan_from_hold`),
    for the switch at t + latency: the reaction goes to `reactions` and, when it verifies,
    its plan to `switches`. Returns the reaction and when to try next (`RETRY_S` later when it
    did not verify)."""
    reaction, traj = _plan_from_hold(active, t, t + latency, "retry from the held state", latency, say)
    reactions.append(reaction)
    if reaction.verified:
        switches.append((reaction.t_switch, traj))
        return reaction, t
    return reaction, t + RETRY_S


def _scratch(problem: TrajectoryProblem, state: np.ndarray, t_now: float,
             clearance: float | None = None) -> TrajectoryProblem:
    """`scratch_problem` from `state` at t_now (s); where the state's configuration is nearer
    an obstacle than the scene's clearance (the robot kept moving while the change was
    answered, or holds next to a box the camera saw late), the plan is to keep 80 % of the
    distance it starts at instead (`replan.escape_clearance`): every plan from there would
    fail the clearance at its first step. `clearance` (m) is the scene's (default: the problem's,
    which an earlier such plan lowered); the new problem's `scene.planning.clearance` says
    which was kept."""
    clearance = problem.scene.planning.clearance if clearance is None else clearance
    keep = escape_clearance(problem.world, state[: problem.robot.nq], clearance)
    return scratch_problem(problem, state, t_now, clearance=keep)


def _check_removals(scene: Scene, events: list[EventSpec]) -> None:
    """Each `remove` and `move` event names an obstacle there at its time: the scene's, or
    one an earlier event added (the input error names the event)."""
    present = {o.name for o in scene.obstacles}
    for i, ev in sorted(enumerate(events), key=lambda ie: ie[1].t):
        if ev.add is not None:
            present.add(ev.add.name)
        elif ev.remove is not None or ev.move is not None:
            name, what = (ev.remove, "remove") if ev.remove is not None else (ev.move.obstacle, "move")
            if name not in present:
                raise PlannerInputError(f"no obstacle {name!r} to {what} at t = {ev.t} s (there: "
                                        f"{', '.join(sorted(present)) or 'none'})", file=scene.source_file,
                                        field=f"events.{i}.{what}" + (".obstacle" if what == "move" else ""))
            if ev.remove is not None:
                present.discard(ev.remove)


@dataclass
class _Active:
    """The replanner whose plan the robot follows, the time (s) its plan starts at, the
    trajectory the robot was last handed (absolute times), and whether it holds still (no
    verified plan since a change)."""

    replanner: Replanner
    offset: float
    following: Trajectory | None = None
    holding: bool = False
    clearance: float | None = None  # m, the scene's (a plan from scratch may have lowered its problem's)


def _pending_events(scene: Scene, events: list[EventSpec] | None, latency: float) -> list[EventSpec]:
    """The events (default: the scene's) in time order; each must leave time for its
    answer before the end of the reach."""
    pending = sorted(events if events is not None else scene.events, key=lambda e: e.t)
    if not pending:
        raise PlannerInputError("no events: give --event or list `events` in the scene", field="events")
    horizon = scene.planning.duration
    late = [e.t for e in pending if e.t + latency >= horizon]
    if late:
        raise PlannerInputError(
            f"events at t = {late} s leave no time before the end of the reach ({horizon} s) "
            f"with a latency of {latency} s",
            field="events",
        )
    return pending


def _apply_event(sim, ev: EventSpec, target: np.ndarray) -> tuple[str, np.ndarray]:
    """Make the event happen in the simulated world: an obstacle appears, or the target
    (its marker) moves. Returns what changed, in words, and the target (m, root frame)."""
    if ev.add is not None:
        sim.add_obstacle(ev.add)
        return f"{ev.add.type} {ev.add.name} at {list(ev.add.position)}", target
    if ev.remove is not None:
        sim.remove_obstacle(ev.remove)
        return f"{ev.remove} removed", target
    if ev.move is not None:  # the controller moves it at each step from now on
        m = ev.move
        how = (f"slides at {list(m.velocity)} m/s" if m.velocity is not None
               else f"swings about {list(m.pivot)} (period {m.period} s)")
        return f"{m.obstacle} {how} for {m.duration} s", target
    target = np.asarray(ev.target, float)
    _, orn = pb.getBasePositionAndOrientation(sim.target_body, physicsClientId=sim.client)
    pb.resetBasePositionAndOrientation(
        sim.target_body, (sim.offset + target).tolist(), orn, physicsClientId=sim.client
    )
    return f"target to {list(ev.target)}", target


def _answer(active: _Active, ev: EventSpec, t: float, t_switch: float, change: str, latency: float,
            fallback: bool, say: Callable[[str], None]) -> tuple[Reaction, Trajectory]:
    """The answer to an event at t for the switch at t_switch (s): the active replanner's
    update, or, when it does not verify and `fallback` is on, a plan of the rest from
    scratch from the predicted state at the switch (which then becomes the active
    replanner's). Returns the reaction and the trajectory to switch to (absolute times)."""
    return answer_change(active, t, t_switch, change, latency, fallback, say,
                         add=[ev.add] if ev.add is not None else (),
                         remove=[ev.remove] if ev.remove is not None else (), target=ev.target)


def answer_change(active: _Active, t: float, t_switch: float, change: str, latency: float, fallback: bool,
                  say: Callable[[str], None], add=(), remove=(), target=None) -> tuple[Reaction, Trajectory]:
    """`_answer` for any change: obstacles to `add` (specs), to `remove` (names), a new
    `target`."""
    t0 = time.perf_counter()
    rp, offset = active.replanner, active.offset
    if active.holding:  # the replanner's plan is not what the robot does: plan from where it holds
        if add or remove:
            known = {o.name for o in rp.problem.scene.obstacles}
            rp.problem.change_obstacles(add=list(add), remove=[n for n in remove if n in known])
        if target is not None:
            rp.problem.move_target(np.asarray(target, float))
        return _plan_from_hold(active, t, t_switch, change, latency, say)
    X_before = rp.X.copy()
    upd = rp.update(t_switch - offset, add_obstacles=list(add), remove_obstacles=list(remove), target=target,
                    escape=True)
    traj, ok, method = _shifted(upd.trajectory, offset), upd.success, "isam2"
    if upd.clearance_m is not None:
        say(f"t = {t:.2f} s: the arm is within the clearance at the switch; the update keeps "
            f"{upd.clearance_m * 1e3:.1f} mm")
    computed = upd.update_time_s
    reason = "; ".join(upd.check.reasons) or None
    if not ok and fallback:
        # the update does not verify: plan the rest from the predicted state instead
        say(f"t = {t:.2f} s: the update does not verify ({reason}); replanning the rest")
        try:
            fresh_problem = _scratch(rp.problem, rp.state_at(t_switch - offset), t_switch - offset,
                                     active.clearance)
        except PlannerInputError as exc:  # the old plan runs into the obstacle first
            reason = f"no plan from the state at the switch: {exc.reason}"
        else:
            fresh = fresh_problem.solve()
            traj, ok, method = _shifted(fresh.trajectory, t_switch), fresh.success, "from scratch"
            computed += fresh.report.solve_time_s
            reason = fresh.report.reason
            active.replanner, active.offset = Replanner(fresh_problem, initial=fresh), t_switch
    if ok:
        active.holding = False
    elif active.following is not None:  # nothing verified: never hand the robot an unverified plan
        traj, ok, method, reason = _keep_or_hold(active, rp, offset, X_before, t_switch, reason, say)
    active.following = traj
    wall = time.perf_counter() - t0
    reaction = Reaction(t, t_switch, change, computed, wall, upd.iterations, ok, reason, wall <= latency,
                        method)
    return reaction, traj


def _keep_or_hold(active: _Active, rp: Replanner, offset: float, X_before: np.ndarray, t_switch: float,
                  reason: str | None, say: Callable[[str], None]) -> tuple[Trajectory, bool, str, str | None]:
    """No answer verified: keep what the robot follows when, from the switch on, it passes
    the exact check in the changed world (the replanner `rp`, whose plan starting at `offset`
    was `X_before`, is put back on it), else hold still at the state it reaches at the switch
    (`active.holding`: the perceiving run retries from there). Returns the trajectory, whether
    it verified, how it was answered and why."""
    world = rp.problem.world
    following = active.following
    rest = following.t >= t_switch
    t_rest = np.r_[t_switch, following.t[rest]]
    q_rest = np.vstack([following.sample(t_switch)[0], following.q[rest]])
    if not active.holding and len(t_rest) > 1:
        kept = world.check(t_rest, q_rest, start=q_rest[0], fail_fast=True)
        if kept.success:
            start = replace(rp.initial, support_states=X_before)
            active.replanner = Replanner(rp.problem, initial=start,
                                         settings=replace(rp.settings, gp_scale=1.0))  # scaled already
            active.offset = offset
            say(f"t = {t_switch:.2f} s: keeping the plan the robot follows: it passes the check")
            return following, True, "kept", None
    q_hold = q_rest[0]
    if not active.holding:
        say(f"t = {t_switch:.2f} s: no verified plan ({reason}); holding still")
    active.holding = True
    t_hold = t_rest if len(t_rest) > 1 else np.array([t_switch, t_switch + 1e-3])
    hold = Trajectory(t_hold, np.tile(q_hold, (len(t_hold), 1)), np.zeros((len(t_hold), len(q_hold))),
                      following.joint_names)
    where = "clear" if world.configuration_free(q_hold, 0.0) else "in contact"
    return hold, False, "hold", f"holding still at t = {t_switch:.2f} s ({where}): {reason}"


def _run_report(scene: Scene, plan, reactions: list[Reaction], sim_report: dict, latency: float,
                target: np.ndarray) -> dict:
    """`react_report.json`'s content: the run succeeds when the plan and every reaction
    verified in time, nothing touched and the hand ended within `HAND_TOLERANCE_M`."""
    ok = (
        plan.success
        and all(r.verified and r.in_time for r in reactions)
        and execution_verdict(sim_report, HAND_TOLERANCE_M)["success"]
    )
    return {
        "scene": scene.name,
        "success": ok,
        "initial_plan_success": plan.success,
        "initial_plan_reason": plan.report.reason,
        "latency_budget_s": latency,
        "reactions": [r.as_dict() for r in reactions],
        "target": target.tolist(),
    } | sim_report
