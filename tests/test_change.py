"""What is new in a depth frame (`perception.change`): new points told from the static scene
and the robot, clustered into boxes, tracked from frame to frame; and the reactive run that
sees for itself (`fgplan react --perceive`)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from factorgraph_planner.cli import app
from factorgraph_planner.geometry.distance_field import Primitive, PrimitiveField
from factorgraph_planner.perception.change import ChangeDetector, ChangeParams, ObstacleTracker
from tests.conftest import SCENES

runner = CliRunner()
TABLE = Primitive.from_pose("table", "box", (-0.4, 0.0, 0.075), (0, 0, 0), (0.25, 0.45, 0.015))
PLANE = np.array([0.0, 0.0, 1.0, -0.09])  # the table's top, normal up
WORKSPACE = ((-0.8, -0.6, -0.15), (0.15, 0.6, 0.6))


def _box_surface(centre, size, rng, n=2000):
    """Points on the top face and the +x face (the camera's side) of a box."""
    c, h = np.asarray(centre, float), np.asarray(size, float) / 2
    top = c + np.column_stack([rng.uniform(-h[0], h[0], n), rng.uniform(-h[1], h[1], n), np.full(n, h[2])])
    front = c + np.column_stack([np.full(n, h[0]), rng.uniform(-h[1], h[1], n), rng.uniform(-h[2], h[2], n)])
    return np.vstack([top, front])


def _detector(body_centres=None, body_radii=None):
    field = PrimitiveField([TABLE])
    centres = np.zeros((0, 3)) if body_centres is None else body_centres
    radii = np.zeros(0) if body_radii is None else body_radii
    return ChangeDetector(field.distance, PLANE, WORKSPACE, lambda q: (centres, radii))


def test_a_new_box_is_found_and_the_table_and_the_robot_are_not():
    rng = np.random.default_rng(3)
    table = np.column_stack([rng.uniform(-0.64, -0.16, 20_000), rng.uniform(-0.44, 0.44, 20_000),
                             0.09 + 0.003 * rng.standard_normal(20_000)])
    box = _box_surface((-0.3, 0.1, 0.115), (0.05, 0.05, 0.05), rng)
    arm = np.array([-0.2, -0.2, 0.25]) + 0.03 * rng.standard_normal((3000, 3))  # the robot's own
    outliers = rng.uniform([-0.6, -0.4, 0.1], [-0.2, 0.4, 0.4], (8, 3))  # a few stray returns
    det = _detector(np.array([[-0.2, -0.2, 0.25]]), np.array([0.12]))
    change = det.frame(np.vstack([table, box, arm, outliers]), np.zeros(3))
    assert len(change.boxes) == 1
    centre, size = change.boxes[0]
    # it rests on the table: it reaches down to it; the seen faces give its extent
    assert centre == pytest.approx((-0.3, 0.1, 0.115), abs=0.01)
    assert size == pytest.approx((0.06, 0.06, 0.05), abs=0.012)
    assert not _detector().frame(table, np.zeros(3)).boxes  # the static scene alone: nothing


def test_the_tracker_confirms_moves_and_forgets():
    tr = ObstacleTracker(ChangeParams(confirm=2, forget=3, moved=0.01))
    box = (np.array([-0.3, 0.1, 0.115]), np.full(3, 0.05))
    assert not tr.step([box])  # seen once: not yet an obstacle
    first = tr.step([box])
    assert [o.name for o in first.add] == ["seen1"] and not first.remove
    assert not tr.step([(box[0] + [0.005, 0, 0], box[1])])  # 5 mm: the same place
    moved = tr.step([(box[0] + [0.03, 0, 0], box[1])])
    assert moved.remove == ["seen1"] and moved.add[0].position[0] == pytest.approx(-0.27, abs=1e-4)
    assert not tr.step([]) and not tr.step([])
    gone = tr.step([])
    assert gone.remove == ["seen1"] and not gone.add
    assert not tr.step([])  # forgotten for good


def test_a_moving_box_is_handed_on_as_the_box_it_sweeps_ahead_and_at_rest_once_it_stops():
    prm = ChangeParams(confirm=2, moved=0.01, lead=0.4)
    tr = ObstacleTracker(prm)
    size = np.full(3, 0.05)
    centre = lambda t: np.array([-0.3, -0.4 + 0.1 * min(t, 1.0), 0.115])  # noqa: E731  0.1 m/s in y, then still
    specs = []
    for k in range(40):
        t = k / 15  # a 15 Hz camera
        upd = tr.step([(centre(t), size)], t)
        specs += [(t, o) for o in upd.add]
    first = specs[0][1]
    assert first.size == pytest.approx((0.05, 0.05, 0.05))  # not yet seen moving
    moving = [(t, o) for t, o in specs if 0.2 < t < 1.0]
    assert moving
    for t, o in moving:  # it reaches ahead by the lead at about the speed
        assert o.size[1] == pytest.approx(0.05 + 0.1 * 0.4, abs=0.015)
        assert o.position[1] - o.size[1] / 2 == pytest.approx(centre(t)[1] - 0.025, abs=1e-3)
    last_t, last = specs[-1]
    assert last_t > 1.0 + 2 * 0.4 and last.size == pytest.approx((0.05, 0.05, 0.05))  # at rest again
    assert last.position == pytest.approx(tuple(centre(2.0)), abs=1e-3)


def test_a_thing_hanging_above_the_table_reaches_away_from_the_camera():
    # the camera sees a sphere's near cap only (its depth noisy, 4 mm): the box reaches
    # behind it by its width
    rng = np.random.default_rng(5)
    camera, c, r = np.array([-1.0, 0.0, 0.55]), np.array([-0.3, -0.2, 0.3]), 0.03
    d = rng.standard_normal((4000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    cap = c + r * d[(d @ (camera - c)) > 0]  # the half facing the camera, with the sensor's noise
    ray = (cap - camera) / np.linalg.norm(cap - camera, axis=1, keepdims=True)
    cap += ray * 0.004 * rng.standard_normal((len(cap), 1))
    field = PrimitiveField([TABLE])
    det = ChangeDetector(field.distance, PLANE, WORKSPACE, lambda q: (np.zeros((0, 3)), np.zeros(0)),
                         camera=camera)
    (centre, size), = det.frame(cap, np.zeros(3)).boxes
    lo, hi = centre - size / 2, centre + size / 2
    # the whole sphere inside, its far side within two sigmas of the noise (the nearest
    # points, from which the far side is reckoned, are that much too near)
    assert (lo <= c - r + 1e-9).all() and (hi >= c + r - 0.008).all()
    (blind_c, blind_s), = _detector().frame(cap, np.zeros(3)).boxes
    assert blind_c[0] + blind_s[0] / 2 < c[0] + r - 0.005  # without the camera the far side is missed


def _flat_intrinsics():
    from factorgraph_planner.perception.pointcloud import Intrinsics

    return Intrinsics.from_fov(40, 30, 60.0)


def test_the_background_hands_on_only_what_came_nearer_and_sees_through_what_went():
    from factorgraph_planner.perception.change import DepthBackground, StaticWatch

    # a camera looking down (optical z = root -z) from 1 m over a floor, a block under part
    # of the image; its pixels are owned by the block
    root_T_camera = np.diag([1.0, -1.0, -1.0, 1.0])
    root_T_camera[2, 3] = 1.0
    rng = np.random.default_rng(2)
    floor = np.ones((30, 40))
    scene = floor.copy()
    scene[10:20, 10:20] = 0.8  # the block's top, 20 cm up
    noisy = lambda d: d + 0.002 * rng.standard_normal(d.shape)  # noqa: E731
    bg = DepthBackground(np.stack([noisy(scene) for _ in range(3)]), _flat_intrinsics(), root_T_camera,
                         threshold=0.02, noise=(0.002, 0.0))
    assert len(bg.changed_points(noisy(scene))) == 0  # the static scene: nothing changed
    assert bg.own("block", lambda x: x[:, 2] - 0.2) == 100  # its top face, z = 0.2 m
    arrived = noisy(scene)
    arrived[2:6, 30:36] = 0.7  # something 30 cm up appears over the floor
    pts = bg.changed_points(arrived)
    assert len(pts) == 24 and pts[:, 2] == pytest.approx(0.3, abs=0.01)
    watch = StaticWatch(bg, ChangeParams(forget=2))
    gone = noisy(floor)  # the block taken away: its pixels see the floor 20 cm farther
    hidden = noisy(scene)
    hidden[8:22, 8:22] = 0.5  # an arm over the block: nearer, never farther
    assert watch.step(hidden) == [] and watch.step(hidden) == [] and watch.step(hidden) == []
    assert bg.seen_through(gone)["block"] == pytest.approx(1.0)
    assert watch.step(gone) == [] and watch.step(gone) == ["block"] and watch.step(gone) == []


def _perceiving_run(tmp_path, events: list[dict]) -> tuple[dict, object]:
    """`fgplan react --perceive --camera-hz 10` of the react scene with `events` instead of its
    own: the run's report and its output folder."""
    scene = yaml.safe_load((SCENES / "icub_table_react.yaml").read_text())
    scene["events"] = events
    path = tmp_path / "scene.yaml"
    path.write_text(json.dumps(scene))
    out = tmp_path / "react"
    res = runner.invoke(app, ["react", str(path), "--perceive", "--camera-hz", "10", "--out", str(out)])
    assert res.exit_code == 0, res.output
    return json.loads((out / "react_report.json").read_text()), out


@pytest.mark.long(seconds=40)
def test_the_reach_sees_a_box_appear_and_go(tmp_path):
    # the react scene's box appears at 0.5 s and is taken away at 2.5 s; the planner is told
    # neither: the camera (10 Hz) sees both, and the plan is updated for each. The target
    # moves at 3.5 s: that, the user's command, the planner is told
    own = yaml.safe_load((SCENES / "icub_table_react.yaml").read_text())["events"]
    report, out = _perceiving_run(tmp_path, own + [{"t": 2.5, "remove": "falling_box"},
                                                   {"t": 3.5, "target": [-0.36, -0.10, 0.17]}])
    changed = [f for f in report["perception"]["frames"] if f["change"]]
    assert len(changed) == 2 and "box seen1" in changed[0]["change"] and changed[1]["change"] == "seen1 gone"
    assert 0.5 < changed[0]["t"] < 0.9 and 2.5 < changed[1]["t"] < 3.0
    assert all(f["verified"] and f["true_verified"] for f in changed)
    assert [r["change"].split(" ")[0] for r in report["reactions"]] == ["seen:", "seen:", "target"]
    assert report["target"] == [-0.36, -0.10, 0.17]
    assert report["contact_steps"] == 0 and report["final_hand_error_m"] <= 0.02
    assert (out / "latency.png").stat().st_size > 10_000


@pytest.mark.long(seconds=25)
def test_a_static_scene_changes_nothing(tmp_path):
    report, _ = _perceiving_run(tmp_path, [])
    assert report["perception"]["summary"]["updates"] == 0 and report["perception"]["summary"]["frames"] >= 59


@pytest.mark.long(seconds=40)
def test_the_reach_keeps_clear_of_a_box_pushed_across_its_way(tmp_path):
    # a 12 cm tall box appears on the table at 0.5 s and is pushed at 0.1 m/s for 1.2 s into
    # where the hand is planned to be at 4.8 s (the benchmark's slid_4.8); the camera (10 Hz)
    # sees it move and every move of more than 1 cm is answered, the box handed on as what it
    # sweeps over the next 0.4 s; the executed motion is checked against the moving box
    events = [{"t": 0.5, "add": {"name": "pushed", "type": "box", "size": [0.05, 0.05, 0.1213],
                                 "position": [-0.3416, -0.3628, 0.1507]}},
              {"t": 2.1, "move": {"obstacle": "pushed", "velocity": [0.0675, 0.0738, 0.0], "duration": 1.2}}]
    report, out = _perceiving_run(tmp_path, events)
    changed = [f for f in report["perception"]["frames"] if f["change"]]
    moves = [f for f in changed if "seen1 gone" in f["change"] and "box seen1" in f["change"]]
    moving = [f for f in moves if f["t"] < 2.1 + 1.2 + 0.2]
    assert len(moving) >= 3 and all(f["t"] > 2.1 for f in moves)
    swept = [f["handed"][0][2] for f in moving[1:]]  # once its speed is known: longer along its way
    assert max(max(size[:2]) for size in swept) > 0.08
    # stopped: handed on again at rest 0.8 s (twice the lead) after its last move's report
    assert moves[-1]["t"] > moving[-1]["t"] + 0.8 - 1e-6 and max(moves[-1]["handed"][0][2][:2]) < 0.08
    assert report["executed_check"]["success"] and report["executed_check"]["windows"] > 20
    assert report["contact_steps"] == 0 and report["final_hand_error_m"] <= 0.02
    assert (out / "obstacles.png").stat().st_size > 10_000


def test_a_motion_is_seen_not_told():
    from factorgraph_planner.errors import PlannerInputError
    from factorgraph_planner.scene import EventSpec, MotionSpec, Scene
    from factorgraph_planner.sim.react import run_reactive

    scene = Scene.load(SCENES / "icub_table_react.yaml")
    slide = MotionSpec(obstacle="falling_box", velocity=(0, 0.1, 0), duration=1.0)
    events = [EventSpec(t=1.0, move=slide)] + list(scene.events)  # listed before the box it moves
    with pytest.raises(PlannerInputError, match="seen, not told") as err:
        run_reactive(scene, events=events)
    assert err.value.field == "events.0.move"  # its place in the list given
    ghost = [EventSpec(t=1.0, move=MotionSpec(obstacle="ghost", velocity=(0, 0.1, 0), duration=1.0))]
    with pytest.raises(PlannerInputError, match="no obstacle 'ghost' to move"):
        run_reactive(scene, events=ghost, perceive=True)


def test_an_answer_that_does_not_verify_is_never_executed():
    # no answer verified: what the robot follows is kept where it passes the check in the
    # changed world, else the robot holds still where it is at the switch
    from factorgraph_planner.planning.problem import TrajectoryProblem
    from factorgraph_planner.planning.replan import Replanner
    from factorgraph_planner.scene import BoxObstacle, Scene
    from factorgraph_planner.sim.react import _Active, _keep_or_hold

    scene = Scene.load(SCENES / "icub_table_react.yaml")
    problem = TrajectoryProblem.from_scene(scene)
    plan = problem.solve()
    active = _Active(Replanner(problem, initial=plan), 0.0, plan.trajectory, clearance=0.01)
    rp, X = active.replanner, active.replanner.X.copy()
    far = BoxObstacle(type="box", name="far", size=(0.05, 0.05, 0.05), position=(-0.6, 0.35, 0.115))
    rp.problem.change_obstacles(add=[far])
    traj, ok, method, _ = _keep_or_hold(active, rp, 0.0, X, 1.0, "not verified", lambda m: None)
    assert ok and method == "kept" and traj is plan.trajectory and active.replanner is not rp
    assert not active.holding
    on_the_way = scene.events[0].add  # where the hand is planned to be at 5 s
    rp = active.replanner
    rp.problem.change_obstacles(add=[on_the_way])
    traj, ok, method, reason = _keep_or_hold(active, rp, 0.0, X, 1.0, "not verified", lambda m: None)
    assert not ok and method == "hold" and active.holding and "holding still at t = 1.00 s (clear)" in reason
    assert traj.t[0] == pytest.approx(1.0) and traj.t[-1] == pytest.approx(plan.trajectory.t[-1])
    assert np.ptp(traj.q, axis=0).max() == 0 and not traj.qd.any()
    assert traj.q[0] == pytest.approx(plan.trajectory.sample(1.0)[0])


@pytest.mark.long(seconds=30)
def test_an_obstacle_of_the_static_scene_taken_away_is_seen_gone():
    # a crate on the table from the start (the planner knows it) is taken away at 1 s: its
    # pixels now see the table behind it, and three frames later (10 Hz) the plan drops it
    from factorgraph_planner.scene import BoxObstacle, EventSpec, Scene
    from factorgraph_planner.sim.react import run_reactive

    scene = Scene.load(SCENES / "icub_table_react.yaml")
    crate = BoxObstacle(type="box", name="crate", size=(0.06, 0.06, 0.08), position=(-0.5, 0.1, 0.13))
    scene = scene.model_copy(update={"obstacles": list(scene.obstacles) + [crate], "events": []})
    run = run_reactive(scene, events=[EventSpec(t=1.0, remove="crate")], perceive=True, camera_hz=10.0)
    changed = [f for f in run.report["perception"]["frames"] if f["change"]]
    assert [f["change"] for f in changed] == ["crate gone"] and 1.0 < changed[0]["t"] < 1.45
    assert changed[0]["verified"] and changed[0]["true_verified"]
    assert run.report["success"] and run.report["executed_check"]["success"]
