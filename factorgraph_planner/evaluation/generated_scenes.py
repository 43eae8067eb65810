"""Generated benchmark scenes with a known solution: each is made from a collision-free goal
configuration of the iCub's left arm and torso, whose hand position becomes the target.

Two sets, each from a fixed seed (so the same scenes every run, on every machine):
- `table_scenes`: the seed scene's table with 0-3 boxes or cylinders on it near the hand's
  way to the target;
- `hard_scenes`: a shelf gap (a board under and over the target), a cubby (an open box
  around it) or clutter (4-6 objects on the table around it).

A scene is kept only when its goal configuration clears every obstacle by `GOAL_CLEARANCE`
and has no self-contact, and its start clears them by `START_CLEARANCE` (exact geometry,
`World.distance`). Frames: the iCub's root frame (x backward, y to the right, z up), metres.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from factorgraph_planner.geometry.world import World
from factorgraph_planner.paths import REPO_ROOT
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.scene import Scene

SEED_SCENE = REPO_ROOT / "scenes" / "icub_table_reach.yaml"
TABLE_SEED, HARD_SEED = 20261218, 20261219
GOAL_CLEARANCE = 0.03  # m, goal configuration to every obstacle
START_CLEARANCE = 0.02  # m
TABLE_TOP = 0.09  # m: the seed table's top (box centre 0.075, 0.03 thick)
# where generated targets lie (root frame, m): in front of the robot, over the table, left arm
TARGET_BOX = (np.array([-0.48, -0.32, TABLE_TOP + 0.04]), np.array([-0.24, 0.05, 0.33]))


def _base(seed_scene: Path = SEED_SCENE) -> Scene:
    return Scene.load(seed_scene)


def _obstacle(kind: str, name: str, position, size, away=(0.0, 0.0, 0.0)) -> dict:
    """A box (size: extents) or an upright cylinder (size: radius, length) at `position`;
    `away` (unit, or 0) is the direction it moves in when it comes too close to the goal
    configuration (`_Generator.clear_of`)."""
    shape = ({"type": "box", "size": [float(s) for s in size]} if kind == "box"
             else {"type": "cylinder", "radius": float(size[0]), "length": float(size[1])})
    return {"name": name, **shape, "position": [float(p) for p in position], "away": np.asarray(away, float)}


class _Generator:
    """Samples goal configurations and builds checked scenes around them."""

    def __init__(self, seed: int, seed_scene: Path = SEED_SCENE):
        self.rng = np.random.default_rng(seed)
        self.base = _base(seed_scene)
        self.robot = Robot.from_spec(self.base.robot, self.base.source)
        self.start = np.asarray(self.base.robot.start, float)
        self.table = self.base.obstacles[0].model_dump(exclude_none=True) | {"away": np.zeros(3)}
        self.world = World(self.base, self.robot)  # each scene's is this one's `with_scene`
        self.elbow_frame = f"{self.robot.end_effector.split('_')[0]}_forearm"

    def goal(self, frontal: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """A configuration (torso within +-0.35 rad, arm within 90 % of its range) whose hand
        lies in `TARGET_BOX`, and that hand position. `frontal`: the forearm also points
        back toward the robot (elbow at least 10 cm behind the hand, within 7 cm of its
        height and side), the posture that reaches into a shelf or a cubby."""
        r = self.robot
        lo, hi = r.lower.copy(), r.upper.copy()
        mid, half = (lo + hi) / 2, (hi - lo) / 2 * 0.9
        lo, hi = mid - half, mid + half
        torso = [i for i, n in enumerate(r.joint_names) if n.startswith("torso")]
        lo[torso], hi[torso] = np.maximum(lo[torso], -0.35), np.minimum(hi[torso], 0.35)
        while True:
            q = self.rng.uniform(lo, hi)
            hand = r.frame_position(q)
            if not (np.all(hand >= TARGET_BOX[0]) and np.all(hand <= TARGET_BOX[1])):
                continue
            if frontal:
                elbow = r.frame_position(q, self.elbow_frame)
                if elbow[0] < hand[0] + 0.10 or np.abs(elbow[1:] - hand[1:]).max() > 0.07:
                    continue
            return q, hand

    def _scene(self, name: str, obstacles: list[dict], hand: np.ndarray, origin: str = "") -> Scene:
        data = self.base.model_dump(exclude={"source"}, exclude_none=True)
        target = {"position": [float(v) for v in hand], "tolerance": 0.01}
        clean = [{k: v for k, v in o.items() if k != "away"} for o in obstacles]
        data.update(name=name, description=origin, obstacles=clean, target=target)
        return Scene.model_validate(data)

    def clear_of(self, obstacles: list[dict], q_goal: np.ndarray, hand: np.ndarray) -> list[dict]:
        """Each obstacle with an `away` direction moved along it (up to 6 times) until the
        goal configuration clears it by `GOAL_CLEARANCE` (exact geometry), so that shelves,
        cubbies and clutter hug the arm's goal posture instead of being rejected."""
        out = []
        for obs in obstacles:
            obs = dict(obs)
            if np.any(obs["away"]):
                for _ in range(6):
                    d = self.world.with_scene(self._scene("probe", [obs], hand)).distance(q_goal)[0]
                    if d >= GOAL_CLEARANCE + 0.002:
                        break
                    obs["position"] = [float(v) for v in np.asarray(obs["position"]) + obs["away"] * (
                        GOAL_CLEARANCE + 0.006 - d)]
            out.append(obs)
        return out

    def scene(self, name: str, obstacles: list[dict], q_goal: np.ndarray, hand: np.ndarray) -> Scene | None:
        """The scene if its goal and start configurations are clear, else None."""
        obstacles = self.clear_of(obstacles, q_goal, hand)
        origin = f"generated from goal configuration {np.round(q_goal, 4).tolist()}"
        scene = self._scene(name, obstacles, hand, origin)
        world = self.world.with_scene(scene)
        if world.distance(q_goal)[0] < GOAL_CLEARANCE or world.self_collisions(q_goal):
            return None
        if world.distance(self.start)[0] < START_CLEARANCE:
            return None
        return scene

    def around_path(self, hand: np.ndarray, count: int) -> list[dict]:
        """`count` boxes or cylinders on the table, 6-14 cm beside the hand's last 25 cm to
        the target (where the arm comes over the table's edge)."""
        out = []
        approach = np.array([0.25, 0.0, 0.0])  # the hand arrives from the robot's side (+x)
        for k in range(count):
            s = self.rng.uniform(0.0, 1.0)
            along = hand + s * approach
            side = self.rng.choice([-1.0, 1.0]) * self.rng.uniform(0.06, 0.14)
            x, y = along[0], along[1] + side
            x = float(np.clip(x, -0.62, -0.18))
            h = self.rng.uniform(0.05, 0.16)
            away = (0.0, float(np.sign(side)), 0.0)
            names = (f"box{k}", f"cylinder{k}")
            out.append(self.table_object(names, x, y, h, (0.03, 0.07), (0.02, 0.04), away))
        return out

    def table_object(self, names: tuple[str, str], x: float, y: float, h: float, sides: tuple[float, float],
                     radius: tuple[float, float], away) -> dict:
        """A box (sides drawn in `sides`, m) or an upright cylinder (radius drawn in `radius`),
        even odds, `h` m tall, standing on the table at (x, y); named names[0] or names[1]."""
        centre = (x, y, TABLE_TOP + h / 2)
        if self.rng.uniform() < 0.5:
            size = self.rng.uniform(*sides, 2)
            return _obstacle("box", names[0], centre, (*size, h), away)
        return _obstacle("cylinder", names[1], centre, (self.rng.uniform(*radius), h), away)

    def shelf_gap(self, hand: np.ndarray) -> list[dict]:
        """A board under the target and one over it, reaching back from 4 cm in front of it."""
        below = self.rng.uniform(0.05, 0.08)
        above = self.rng.uniform(0.07, 0.10)
        front = hand[0] + 0.04
        depth, width = 0.30, self.rng.uniform(0.35, 0.5)
        cx = front - depth / 2
        board = (depth, width, 0.02)
        return [_obstacle("box", "shelf_low", (cx, hand[1], hand[2] - below - 0.01), board, (0, 0, -1)),
                _obstacle("box", "shelf_high", (cx, hand[1], hand[2] + above + 0.01), board, (0, 0, 1))]

    def cubby(self, hand: np.ndarray) -> list[dict]:
        """An open box around the target, its opening toward the robot: floor, roof, two
        walls and a back, 16-22 cm wide and 14-18 cm high inside."""
        w, h, d = self.rng.uniform(0.16, 0.22), self.rng.uniform(0.14, 0.18), 0.20
        front = hand[0] + self.rng.uniform(0.03, 0.06)
        cx, cy = front - d / 2, hand[1] + self.rng.uniform(-0.03, 0.03)
        z0 = hand[2] - self.rng.uniform(0.05, 0.07)  # the floor's top
        t = 0.015
        span = w + 0.12  # floor and roof wide enough for walls pushed out a little
        zc, wall = z0 + h / 2, h + 0.1
        return [
            _obstacle("box", "cubby_floor", (cx, cy, z0 - t / 2), (d, span, t), (0, 0, -1)),
            _obstacle("box", "cubby_roof", (cx, cy, z0 + h + t / 2), (d, span, t), (0, 0, 1)),
            _obstacle("box", "cubby_left", (cx, cy - w / 2 - t / 2, zc), (d, t, wall), (0, -1, 0)),
            _obstacle("box", "cubby_right", (cx, cy + w / 2 + t / 2, zc), (d, t, wall), (0, 1, 0)),
            _obstacle("box", "cubby_back", (front - d - t / 2, cy, zc), (t, span, wall), (-1, 0, 0)),
        ]

    def clutter(self, hand: np.ndarray) -> list[dict]:
        """4-6 boxes or cylinders on the table within 8-20 cm of the target (any side)."""
        out = []
        for k in range(int(self.rng.integers(4, 7))):
            ang, rad = self.rng.uniform(0, 2 * np.pi), self.rng.uniform(0.08, 0.20)
            x, y = hand[0] + rad * np.cos(ang), hand[1] + rad * np.sin(ang)
            h = self.rng.uniform(0.05, 0.14)
            away = (np.cos(ang), np.sin(ang), 0.0)
            out.append(self.table_object((f"clutter{k}",) * 2, x, y, h, (0.03, 0.06), (0.02, 0.035), away))
        return out

    def generate(self, n: int, prefix: str, make: Callable[[int, np.ndarray], list[dict]],
                 frontal: Callable[[int], bool] = lambda i: False) -> list[Scene]:
        """`n` checked scenes named prefix_00...: obstacles `make(i, hand)` beside the table
        around the goal of scene i (sampled `frontal` or not)."""
        scenes: list[Scene] = []
        while len(scenes) < n:
            q_goal, hand = self.goal(frontal(len(scenes)))
            extra = make(len(scenes), hand)
            scene = self.scene(f"{prefix}_{len(scenes):02d}", [self.table] + extra, q_goal, hand)
            if scene is not None:
                scenes.append(scene)
        return scenes


def table_scenes(n: int = 40, seed: int = TABLE_SEED) -> list[Scene]:
    """`n` table scenes, 0-3 obstacles beside the path (scene i has i % 4)."""
    gen = _Generator(seed)
    return gen.generate(n, "table", lambda i, hand: gen.around_path(hand, i % 4))


def hard_scenes(n: int = 21, seed: int = HARD_SEED) -> list[Scene]:
    """`n` harder scenes in turn: shelf gap, cubby, clutter."""
    gen = _Generator(seed)
    kinds = (gen.shelf_gap, gen.cubby, gen.clutter)
    return gen.generate(n, "hard", lambda i, hand: kinds[i % 3](hand), frontal=lambda i: i % 3 < 2)
