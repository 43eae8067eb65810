"""Obstacles that move (`scene.MotionSpec`, `geometry.motion`): their positions over time, the
world replayed from a scene's events, the grown windows and the check of a trajectory against
a moving world."""

from __future__ import annotations

import math

import numpy as np
import pytest

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.geometry.motion import ObstacleMotion, Truth, check_over_time
from factorgraph_planner.scene import BoxObstacle, EventSpec, MotionSpec, Scene, SphereObstacle
from tests.conftest import SCENES


def _swing(amplitude=0.5, period=3.0, arm=0.3):
    pivot, axis = np.array([-0.3, -0.2, 0.6]), np.array([1.0, 0.0, 0.0])
    side = np.cross(axis, (0, 0, 1))
    start = pivot + arm * (math.sin(amplitude) * side - math.cos(amplitude) * np.array([0, 0, 1.0]))
    spec = MotionSpec(obstacle="bob", pivot=tuple(pivot), axis=tuple(axis), amplitude=amplitude,
                      period=period, duration=period / 2)
    return ObstacleMotion(spec, 1.0, start), pivot


def test_a_motion_slides_or_swings_and_says_what_is_missing():
    with pytest.raises(ValueError, match="either slides"):
        MotionSpec(obstacle="b", duration=1.0)
    with pytest.raises(ValueError, match="either slides"):
        MotionSpec(obstacle="b", duration=1.0, velocity=(0.1, 0, 0), pivot=(0, 0, 1))
    with pytest.raises(ValueError, match="needs `pivot`, `axis`, `amplitude` and `period`"):
        MotionSpec(obstacle="b", duration=1.0, pivot=(0, 0, 1), axis=(1, 0, 0))
    with pytest.raises(ValueError, match="faster than 0.5 m/s"):
        MotionSpec(obstacle="b", duration=1.0, velocity=(0.6, 0, 0))
    with pytest.raises(ValueError, match="either adds an obstacle"):
        EventSpec(t=1.0, remove="b", move=MotionSpec(obstacle="b", duration=1.0, velocity=(0.1, 0, 0)))


def test_a_slide_moves_at_its_velocity_and_stops():
    spec = MotionSpec(obstacle="box", velocity=(0.0, 0.08, 0.0), duration=1.5)
    m = ObstacleMotion(spec, 2.0, np.array([-0.3, -0.4, 0.1]))
    assert m.position(1.0) == pytest.approx([-0.3, -0.4, 0.1])  # not yet moving
    assert m.position(2.5) == pytest.approx([-0.3, -0.36, 0.1])
    assert m.position(9.0) == pytest.approx([-0.3, -0.28, 0.1])  # stopped 12 cm on
    assert m.max_speed == pytest.approx(0.08)


def test_a_swing_passes_its_lowest_point_at_a_quarter_period_within_its_speed_bound():
    m, pivot = _swing()
    times = np.linspace(0.9, 3.0, 2101)
    P = np.array([m.position(t) for t in times])
    assert np.linalg.norm(P - pivot, axis=1) == pytest.approx(0.3)  # on the pendulum's circle
    lowest = times[np.argmin(P[:, 2])]
    assert lowest == pytest.approx(1.0 + 0.75, abs=2e-3) and P[:, 2].min() == pytest.approx(0.3, abs=1e-6)
    assert P[-1] == pytest.approx(m.position(2.5))  # at rest on the other side after half a period
    assert P[-1, 1] == pytest.approx(pivot[1] + 0.3 * math.sin(0.5))  # the start was at -y
    speed = np.linalg.norm(np.diff(P, axis=0), axis=1) / np.diff(times)
    assert speed.max() <= m.max_speed + 1e-9 and speed.max() > 0.99 * m.max_speed


def _scene(events) -> Scene:
    base = Scene.load(SCENES / "icub_table_reach.yaml")
    return base.model_copy(update={"events": events})


def test_the_world_replays_additions_removals_and_motions():
    box = BoxObstacle(type="box", name="pushed", size=(0.05, 0.05, 0.1), position=(-0.3, -0.4, 0.14))
    events = [EventSpec(t=0.5, add=box),
              EventSpec(t=1.0, move=MotionSpec(obstacle="pushed", velocity=(0, 0.1, 0), duration=1.0)),
              EventSpec(t=3.0, remove="pushed")]
    truth = Truth(_scene(events), events)
    names = lambda t: sorted(o.name for o in truth.obstacles_at(t))  # noqa: E731
    assert names(0.2) == ["table"] and names(0.6) == ["pushed", "table"] and names(3.5) == ["table"]
    where = {o.name: o for o in truth.obstacles_at(1.5)}["pushed"].position
    assert where == pytest.approx((-0.3, -0.35, 0.14))
    spans = truth.spans(0.0, 4.0, max_growth=0.002)
    moving = [(a, b, s) for a, b, s in spans if 1.0 <= a and b <= 2.0]
    assert len(moving) == 25  # 10 cm at 0.1 m/s in windows that grow the box by 2 mm
    for a, b, s in moving:  # each window's grown box holds the moving one all the time
        grown = {o.name: o for o in s.obstacles}["pushed"]
        for t in np.linspace(a, b, 7):
            c = truth.scene_at(t)
            real = {o.name: o for o in c.obstacles}["pushed"]
            lo = np.asarray(real.position) - np.asarray(real.size) / 2
            hi = np.asarray(real.position) + np.asarray(real.size) / 2
            glo = np.asarray(grown.position) - np.asarray(grown.size) / 2
            ghi = np.asarray(grown.position) + np.asarray(grown.size) / 2
            assert (glo <= lo + 1e-9).all() and (hi <= ghi + 1e-9).all()
    with pytest.raises(PlannerInputError, match="no obstacle 'ghost' to move") as err:
        Truth(_scene([]), [EventSpec(t=1.0, move=MotionSpec(obstacle="ghost", velocity=(0, 0.1, 0),
                                                            duration=1.0))])
    assert err.value.field == "events.0.move.obstacle"


def test_a_swing_faster_than_the_limit_is_refused():
    bob = SphereObstacle(type="sphere", name="bob", radius=0.03, position=(-0.3, -0.5, 0.3))
    events = [EventSpec(t=1.0, move=MotionSpec(obstacle="bob", pivot=(-0.3, -0.2, 0.6), axis=(1, 0, 0),
                                               amplitude=1.0, period=1.0, duration=0.5)),
              EventSpec(t=0.5, add=bob)]  # listed before the event that adds its obstacle
    with pytest.raises(PlannerInputError, match="reaches .* m/s, more than 0.5 m/s") as err:
        Truth(_scene(events), events)
    assert err.value.field == "events.0.move"  # its place in the list given


def test_the_check_over_time_finds_a_box_that_slides_into_the_arm(world, seed_scene):
    # the robot holds its start; a box slides from well clear into the hand and on
    scene = seed_scene
    q0 = np.asarray(scene.robot.start, float)
    hand = world.robot.frame_position(q0)
    box = BoxObstacle(type="box", name="pushed", size=(0.04, 0.04, 0.04),
                      position=tuple(hand + (0.0, -0.25, 0.0)))
    events = [EventSpec(t=0.0, add=box),
              EventSpec(t=1.0, move=MotionSpec(obstacle="pushed", velocity=(0, 0.1, 0), duration=2.0))]
    t = np.linspace(0.0, 4.0, 81)
    q = np.tile(q0, (len(t), 1))
    found = check_over_time(world, Truth(scene, events), t, q)
    assert not found.success and found.min_clearance_m < 0
    # it reaches the hand's clearance band about 2 s after it set off (0.25 m less the
    # hand's reach and the box's half size, at 0.1 m/s), not before
    assert 2.0 < found.first_failure_t < 3.0
    stopped = [events[0], EventSpec(t=1.0, move=MotionSpec(obstacle="pushed", velocity=(0, 0.1, 0),
                                                           duration=0.5))]
    clear = check_over_time(world, Truth(scene, stopped), t, q)
    assert clear.success and clear.min_clearance_m > scene.planning.clearance
