"""Obstacles that move: where a scene's obstacles are at any time of a reach, and bounds on
the space a moving one sweeps over a time window.

A scene's `events` add, remove and move obstacles (`scene.MotionSpec`: a slide at constant
velocity, or a pendulum's swing; rigid translations). `Truth` replays them: `scene_at(t)` is
the world at time t, and `spans` cuts a time interval into windows, each with a scene in which
every obstacle moving during the window is grown by the farthest it gets from its place at
the window's middle (rho <= max speed x half the window). Whatever keeps a clearance from the
grown obstacles over a window keeps it from the moving one: the exact check run on those
scenes verifies a trajectory against the moving world. Root frame, metres, seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.geometry.risk import face_sigmas
from factorgraph_planner.geometry.risk import grown as faces_grown
from factorgraph_planner.geometry.world import World
from factorgraph_planner.scene import (
    MAX_OBSTACLE_SPEED,
    BoxObstacle,
    CylinderObstacle,
    EventSpec,
    MotionSpec,
    Scene,
    SphereObstacle,
)


def _turned(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """v (3,) turned by `angle` rad about the unit `axis` (Rodrigues)."""
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * (axis @ v) * (1.0 - c)


@dataclass(frozen=True)
class ObstacleMotion:
    """One obstacle's motion (`spec`) from time `t0` (s), when it was at `start` (m)."""

    spec: MotionSpec
    t0: float
    start: np.ndarray

    @property
    def t1(self) -> float:
        """When the motion ends (s)."""
        return self.t0 + self.spec.duration

    def position(self, t: float) -> np.ndarray:
        """The obstacle's position (3,) at time t (s): its start before t0, its last place
        after the motion's end."""
        m, tau = self.spec, min(max(t - self.t0, 0.0), self.spec.duration)
        if m.velocity is not None:
            return self.start + tau * np.asarray(m.velocity, float)
        pivot, axis = np.asarray(m.pivot, float), np.asarray(m.axis, float)
        angle = m.amplitude * (1.0 - math.cos(2 * math.pi * tau / m.period))
        return pivot + _turned(self.start - pivot, axis, angle)

    @property
    def max_speed(self) -> float:
        """An upper bound on its speed (m/s): the slide's, or the swing's at the bottom
        (amplitude x 2 pi / period x the bob's distance from the axis)."""
        m = self.spec
        if m.velocity is not None:
            return float(np.linalg.norm(m.velocity))
        arm = self.start - np.asarray(m.pivot, float)
        axis = np.asarray(m.axis, float)
        radius = float(np.linalg.norm(arm - axis * (axis @ arm)))
        return m.amplitude * 2 * math.pi / m.period * radius

    def moves_within(self, t0: float, t1: float) -> bool:
        """Whether it moves at some time in (t0, t1)."""
        return t0 < self.t1 and t1 > self.t0


def grown(obs, rho: float, position: np.ndarray):
    """The primitive obstacle spec `obs` at `position`, grown by `rho` m on every side
    (`geometry.risk.grown` with one margin for every face): it contains every copy of `obs`
    translated by at most rho from there."""
    if not isinstance(obs, BoxObstacle | SphereObstacle | CylinderObstacle):
        raise PlannerInputError(f"a {obs.type} obstacle cannot move (boxes, spheres and cylinders can)",
                                field=f"obstacles.{obs.name}")
    placed = obs.model_copy(update={"position": tuple(float(v) for v in position)})
    return faces_grown(placed, dict.fromkeys(face_sigmas(placed), rho))


class Truth:
    """The world of a reach over time: `scene`'s obstacles changed by `events` (added,
    removed, set moving) at their times."""

    def __init__(self, scene: Scene, events: list[EventSpec]):
        self.scene = scene
        ordered = sorted(enumerate(events), key=lambda ie: ie[1].t)  # i: the event's place in `events`
        self.events = [ev for _, ev in ordered]
        present = {o.name: o for o in scene.obstacles}
        self._motions: list[tuple[str, ObstacleMotion]] = []
        for i, ev in ordered:
            if ev.add is not None:
                present[ev.add.name] = ev.add
            elif ev.remove is not None:
                present.pop(ev.remove, None)
            elif ev.move is not None:
                name = ev.move.obstacle
                if name not in present:
                    raise PlannerInputError(f"no obstacle {name!r} to move at t = {ev.t} s",
                                            file=scene.source_file, field=f"events.{i}.move.obstacle")
                start = self._where(name, ev.t, np.asarray(present[name].position, float))
                motion = ObstacleMotion(ev.move, ev.t, start)
                grown(present[name], 0.0, start)  # a mesh cannot move: the error names it now
                if motion.max_speed > MAX_OBSTACLE_SPEED + 1e-9:
                    raise PlannerInputError(f"the swing of {name!r} reaches {motion.max_speed:.2f} m/s, more "
                                            f"than {MAX_OBSTACLE_SPEED} m/s", file=scene.source_file,
                                            field=f"events.{i}.move")
                self._motions.append((name, motion))

    def _where(self, name: str, t: float, placed: np.ndarray) -> np.ndarray:
        """Where obstacle `name` is at time t given where it was placed: after its last
        motion started before t, that motion's position."""
        last = [m for n, m in self._motions if n == name and m.t0 <= t]
        return last[-1].position(t) if last else placed

    def motions(self) -> list[tuple[str, ObstacleMotion]]:
        """(obstacle name, motion) of every `move` event, in time order."""
        return list(self._motions)

    def obstacles_at(self, t: float) -> list:
        """The obstacle specs present at time t (s), each where it is then."""
        present = {o.name: o for o in self.scene.obstacles}
        for ev in self.events:
            if ev.t > t:
                break
            if ev.add is not None:
                present[ev.add.name] = ev.add
            elif ev.remove is not None:
                present.pop(ev.remove, None)
        return [o.model_copy(update={"position": tuple(float(v) for v in self._where(
            o.name, t, np.asarray(o.position, float)))}) if self._moving(o.name, t) else o
            for o in present.values()]

    def _moving(self, name: str, t: float) -> bool:
        return any(n == name and m.t0 <= t for n, m in self._motions)

    def scene_at(self, t: float) -> Scene:
        """The scene as the world is at time t (s)."""
        return self.scene.model_copy(update={"obstacles": self.obstacles_at(t)})

    def spans(self, t_start: float, t_end: float,
              max_growth: float = 0.002) -> list[tuple[float, float, Scene]]:
        """[t_start, t_end] cut at every event and into windows over which no moving obstacle
        gets farther than `max_growth` m from its place at the window's middle: (t0, t1, the
        scene over the window, each obstacle that moves in it grown by that distance)."""
        cuts = {t_start, t_end} | {e.t for e in self.events if t_start < e.t < t_end}
        for _, m in self._motions:
            for edge in (m.t0, m.t1):
                if t_start < edge < t_end:
                    cuts.add(edge)
        edges = sorted(cuts)
        out = []
        for a, b in zip(edges[:-1], edges[1:]):
            speeds = [m.max_speed for _, m in self._motions if m.moves_within(a, b)]
            n = max(1, math.ceil((b - a) * max(speeds, default=0.0) / (2 * max_growth)))
            for k in range(n):
                t0, t1 = a + (b - a) * k / n, a + (b - a) * (k + 1) / n
                out.append((t0, t1, self._window_scene(t0, t1)))
        return out

    def _window_scene(self, t0: float, t1: float) -> Scene:
        """The scene over [t0, t1] (no event strictly inside): what is present at its start,
        each obstacle moving in it at its middle position, grown by its speed x half the window."""
        mid = 0.5 * (t0 + t1)
        obstacles = []
        for o in self.obstacles_at(t0 + 1e-9 if t1 > t0 else t0):
            moving = [m for n, m in self._motions if n == o.name and m.moves_within(t0, t1)]
            if moving:
                rho = max(m.max_speed for m in moving) * (t1 - t0) / 2
                o = grown(o, rho, self._where(o.name, mid, np.asarray(o.position, float)))
            obstacles.append(o)
        return self.scene.model_copy(update={"obstacles": obstacles})


@dataclass
class MovingCheck:
    """A trajectory checked against a world that changes over time (`check_over_time`): the
    smallest clearance found (m), its (link, obstacle) pair and time (s), how many windows
    were checked and in how many, and from when (s), the clearance was not kept."""

    success: bool
    min_clearance_m: float
    min_clearance_pair: tuple[str, str]
    min_clearance_t: float | None
    windows: int
    failed_windows: int
    first_failure_t: float | None

    def as_dict(self) -> dict:
        """JSON-ready dict."""
        return dict(self.__dict__)


def check_over_time(world: World, truth: Truth, t: np.ndarray, q: np.ndarray, clearance: float | None = None,
                    max_growth: float = 0.002) -> MovingCheck:
    """Check the trajectory (t (N,) s, q (N, n) scene joint order) against `truth` with the
    exact obstacle check (`World.obstacle_contacts`, `world` giving the robot's geometry):
    over each of `truth.spans` windows, the rows whose steps reach into it against its scene
    (its moving obstacles grown to cover their motion over the window), so every configuration
    between two rows is checked against the world at its time. `clearance` defaults to the
    scene's."""
    t, q = np.asarray(t, float), np.asarray(q, float)
    best, pair, when = math.inf, ("", ""), None
    failed, first, spans = 0, None, truth.spans(float(t[0]), float(t[-1]), max_growth)
    for t0, t1, scene in spans:
        lo = max(int(np.searchsorted(t, t0, side="right")) - 1, 0)
        hi = min(int(np.searchsorted(t, t1, side="left")), len(t) - 1)
        rows = slice(lo, max(hi, lo + 1) + 1)
        found = world.with_scene(scene).obstacle_contacts(q[rows], clearance)
        if found.min_d < best:
            best, pair = found.min_d, found.min_pair
            when = float(t[lo + max(found.min_step, 0)])
        if found.colliding:
            failed += 1
            first = t0 if first is None else first
    return MovingCheck(failed == 0, float(best), pair, when, len(spans), failed, first)
