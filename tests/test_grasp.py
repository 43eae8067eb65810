"""Grasping: the scene's grasp target, the mk3 hand in the planner and in PyBullet, the
grasp candidates, the hand allowed to touch only its object in the approach, and a grasp
executed end to end."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pybullet as pb
import pytest
import yaml
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from factorgraph_planner.cli import app
from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.geometry.world import World
from factorgraph_planner.planning.grasp import (
    AZIMUTHS,
    GRASP_DEPTH,
    MAX_WIDTH,
    ROUND_ROLLS_DEG,
    TILTS_DEG,
    WIDE_ROLL,
    analytic_score,
    box_width_along,
    grasp_candidates,
    grasp_scene,
    plan_grasp,
    realized_roll,
    shape_of,
)
from factorgraph_planner.planning.problem import TrajectoryProblem
from factorgraph_planner.robot.hand import GRASP_FRAME_NAME, MOUNT_PARENT, mount_placement
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.scene import Scene
from factorgraph_planner.sim.simulation import Simulation

from .conftest import SCENES

runner = CliRunner()
CAN_SCENE = SCENES / "icub_grasp_can.yaml"


def _raw() -> dict:
    return yaml.safe_load(CAN_SCENE.read_text())


@pytest.mark.parametrize("change, words", [
    (lambda r: r["target"].update(object="cup"), "no obstacle named 'cup'"),
    (lambda r: r["obstacles"][1].pop("mass"), "has no mass"),
    (lambda r: r["target"].update(object="table"), "has no mass"),
    (lambda r: r.update(target={"tolerance": 0.01}), "a position or an object"),
    (lambda r: r["target"].update(closing=[1, 0, 0]), "closing needs target.approach"),
    (lambda r: r["target"].update(approach=[0, 0, -1], closing=[0, 0.5, 1]), "perpendicular"),
])
def test_a_bad_grasp_target_is_refused_naming_the_field(change, words):
    raw = _raw()
    change(raw)
    with pytest.raises(PlannerInputError, match=words) as err:
        Scene.from_dict(raw, source=CAN_SCENE)
    assert "target" in str(err.value)


def test_commands_that_need_a_point_refuse_an_unresolved_grasp(tmp_path):
    res = runner.invoke(app, ["plan", str(CAN_SCENE), "--out", str(tmp_path / "p")])
    assert res.exit_code == 2 and "target.object" in res.output and "fgplan grasp" in res.output
    with pytest.raises(PlannerInputError, match="fgplan grasp"):
        TrajectoryProblem.from_scene(Scene.load(CAN_SCENE))


def test_an_operational_frame_sits_where_its_parent_puts_it():
    offset = np.array([0.11, -0.04, 0.015])
    robot = Robot(["l_shoulder_pitch", "l_elbow", "l_wrist_pitch"], end_effector="grasp",
                  frames={"grasp": ("l_hand", offset, np.zeros(3))})
    for q in np.random.default_rng(0).uniform(-0.5, 0.5, (5, 3)):
        q = np.clip(q, robot.lower, robot.upper)
        expected = robot.frame_placement(q, "l_hand").act(offset)
        assert np.allclose(robot.frame_position(q), expected, atol=1e-12)
    with pytest.raises(PlannerInputError, match="unknown parent frame"):
        Robot(["l_elbow"], frames={"g": ("no_such_frame", offset, np.zeros(3))})


def test_the_planner_models_the_hand_where_pybullet_mounts_it():
    """The mk3 hand's links replace the arm's finger-less hand in the planner's geometry, on
    the same joint, and its palm is where PyBullet's merged URDF puts it."""
    scene = grasp_scene(Scene.load(CAN_SCENE), grasp_candidates(Scene.load(CAN_SCENE))[0])
    robot = Robot.from_spec(scene.robot, scene.source)
    names = [lk.name for lk in robot.links]
    assert MOUNT_PARENT not in names and "l_hand_thumb_fingertip_link" in names and len(names) >= 12
    q = np.array(scene.robot.start) + 0.1
    palm = robot.frame_placement(q, MOUNT_PARENT) * mount_placement()
    with Simulation(scene, robot) as sim:
        assert len(sim.fingers) == 11
        sim.set_configuration(q)
        c = sim.client
        link = next(j for j in range(pb.getNumJoints(sim.body, physicsClientId=c))
                    if pb.getJointInfo(sim.body, j, physicsClientId=c)[12].decode() == "l_hand_palm_link")
        state = pb.getLinkState(sim.body, link, computeForwardKinematics=True, physicsClientId=sim.client)
        R = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
    assert np.allclose(np.asarray(state[4]) - sim.offset, palm.translation, atol=1e-5)
    assert np.allclose(R, palm.rotation, atol=1e-5)
    assert robot.end_effector == GRASP_FRAME_NAME


def test_candidates_come_best_first_and_wide_objects_score_zero():
    scene = Scene.load(CAN_SCENE)
    cands = grasp_candidates(scene)
    assert [c.score for c in cands] == sorted((c.score for c in cands), reverse=True)
    approaches = 1 + AZIMUTHS * (len(TILTS_DEG) - 1)  # straight down, and each tilt at each azimuth
    top = [c for c in cands if c.approach[2] < -0.5]
    assert len(top) == approaches * (1 + len(ROUND_ROLLS_DEG)) and cands[0].approach[2] == pytest.approx(-1.0)
    for c in cands:
        assert c.position[2] == pytest.approx(0.14 + 0.05 - GRASP_DEPTH)
    # a cylinder's roll is free from above, and each approach names the rolls too, after the free one
    assert sum(c.closing is None for c in top) == approaches and cands[0].closing is None
    named = [c for c in top if c.closing is not None]
    assert all(abs(c.closing @ c.approach) < 1e-12 for c in named)
    down = [c for c in named if c.approach[2] == pytest.approx(-1.0)]
    angles = sorted(np.degrees(np.arctan2(c.closing[1], c.closing[0])) for c in down)
    assert angles == pytest.approx(sorted(ROUND_ROLLS_DEG))
    for shape, limit in MAX_WIDTH.items():
        assert analytic_score(shape, limit + 0.001, 0.0) == 0.0
        assert analytic_score(shape, 0.045, 0.0) > analytic_score(shape, 0.045, 0.3) > 0.0


def test_a_box_is_closed_on_across_its_narrow_side():
    raw = _raw()
    raw["obstacles"][1] = {"name": "can", "type": "box", "size": [0.10, 0.04, 0.10],
                           "position": [-0.35, -0.12, 0.14], "rpy": [0, 0, 0.5], "mass": 0.1}
    cands = grasp_candidates(Scene.from_dict(raw, source=CAN_SCENE))
    narrow = np.array([-np.sin(0.5), np.cos(0.5), 0.0])  # the box's y axis, turned 0.5 rad
    fitting = [c for c in cands if c.score > 0 and c.closing is not None]
    assert len(fitting) == 9 and all(c.width == pytest.approx(0.04) for c in fitting)  # 0.10: too wide
    free = [c for c in cands if c.closing is None]  # from above, the roll free, scored lower
    assert len(free) == 1 + AZIMUTHS * (len(TILTS_DEG) - 1)
    assert max(c.score for c in free) < min(c.score for c in fitting)
    for c in fitting:
        assert abs(c.closing @ narrow) == pytest.approx(1.0)  # along the narrow side
        assert abs(c.closing @ c.approach) < 1e-12  # across the approach
        # the grasp centre is inside the box, at most GRASP_DEPTH below its top
        local = Rotation.from_euler("z", 0.5).inv().apply(c.position - [-0.35, -0.12, 0.14])
        assert np.all(np.abs(local) <= np.array([0.05, 0.02, 0.05]) + 1e-9)
        assert local[2] >= 0.05 - GRASP_DEPTH - 1e-9
    assert any(abs(c.approach[2]) < 1e-12 for c in fitting)  # one from the side


def test_a_free_roll_on_a_box_is_judged_by_the_side_the_arm_closes_across():
    # a 3 x 7 cm box turned 63 degrees: the width it presents along a closing direction,
    # and a free-roll grasp rescored as the roll the arm takes
    raw = _raw()
    raw["obstacles"][1] = {"name": "can", "type": "box", "size": [0.03, 0.07, 0.08],
                           "position": [-0.35, -0.12, 0.13], "rpy": [0, 0, -1.1], "mass": 0.1}
    scene = Scene.from_dict(raw, source=CAN_SCENE)
    widths = shape_of(scene.obstacles[1])[2]
    narrow, long_side = widths[0][1], widths[1][1]
    assert box_width_along(widths, narrow) == pytest.approx((0.03, 1.0))
    assert box_width_along(widths, -long_side) == pytest.approx((0.07, 1.0))
    diagonal = (narrow + long_side) / np.sqrt(2)
    assert box_width_along(widths, diagonal) == pytest.approx((0.1 / np.sqrt(2), 1 / np.sqrt(2)))
    free = next(c for c in grasp_candidates(scene) if c.closing is None)
    across = realized_roll(free, widths, narrow)
    assert across.width == pytest.approx(0.03) and across.closing @ narrow == pytest.approx(1.0)
    assert across.score == pytest.approx(analytic_score("box", 0.03, 0.0))
    assert realized_roll(free, widths, long_side).score == 0.0  # 7 cm: beyond the hand's MAX_WIDTH
    assert realized_roll(free, widths, diagonal).score < across.score


@pytest.mark.long(seconds=8)
def test_a_box_is_not_grasped_across_a_side_wider_than_the_hand():
    # single_16 of the benchmark, a 3.2 x 7.3 cm box turned 63 degrees: the rolls that close
    # across its narrow side are out of the wrist's reach or bring the thumb to the table,
    # and the arm's own roll from above closes across 7.5-7.9 cm (that grasp slipped out of
    # the hand): none is planned, and the reason says so
    from factorgraph_planner.evaluation.grasp_scenes import single_object_scenes

    chosen = plan_grasp(single_object_scenes()[16])
    wide = [v for v in chosen.verdicts if v.get("skipped") == WIDE_ROLL]
    assert len(wide) >= 5 and all(v["closing"] is None and "closes across 7." in v["reason"] for v in wide)
    assert chosen.grasp is None and "free roll the arm takes closes across a side too wide" in chosen.reason()


def test_a_tall_cylinder_is_also_grasped_from_the_side():
    side = [c for c in grasp_candidates(Scene.load(CAN_SCENE)) if abs(c.approach[2]) < 1e-12]
    assert len(side) == 3
    for c in side:
        assert abs(c.closing[2]) < 1e-12 and abs(c.closing @ c.approach) < 1e-12  # horizontal, across
        assert c.position[:2] == pytest.approx([-0.35, -0.12])  # on the axis


def test_a_roll_the_wrist_cannot_reach_is_not_planned():
    scene = Scene.load(CAN_SCENE)
    down = grasp_candidates(scene)[0]
    for closing, reachable in (([1.0, 0.0, 0.0], True), ([0.0, 1.0, 0.0], False)):
        # closing along x: the fingers point away from the body; along y, across it
        rolled = replace(down, closing=np.array(closing))
        gs = grasp_scene(scene, rolled)
        assert gs.target.closing == tuple(closing)
        problem = TrajectoryProblem.from_scene(gs)
        assert problem.goal_pose_reachable() is reachable


@pytest.mark.parametrize("height, gap, clash", [(0.09, 0.015, False), (0.11, 0.015, True),
                                                (0.10, 0.01, True)])
def test_an_approach_beside_a_taller_neighbour_is_not_planned(height, gap, clash):
    # a 4 cm box `gap` from the can's side: the fingers come down beside it; where the
    # approach's probes come within the clearance the full plan's check fails on it too
    raw = _raw()
    raw["obstacles"].append({"name": "jar", "type": "box", "size": [0.04, 0.04, height], "mass": 0.1,
                             "position": [-0.35, -0.12 - 0.03 - gap - 0.02, 0.09 + height / 2 + 1e-4]})
    scene = Scene.from_dict(raw, source=CAN_SCENE)
    problem = TrajectoryProblem.from_scene(grasp_scene(scene, grasp_candidates(scene)[0]))
    assert problem.goal_pose_reachable()
    found = problem.approach_end_clash()
    result = problem.solve()
    assert result.success is not clash, result.report.reason
    if clash:
        assert "of the approach" in found and "from jar (clearance 1.0 cm)" in found
        assert "vs jar" in result.report.reason
    else:
        assert found is None


def test_the_hand_placed_alone_is_where_the_arm_puts_it():
    scene = grasp_scene(Scene.load(CAN_SCENE), grasp_candidates(Scene.load(CAN_SCENE))[0])
    robot = Robot.from_spec(scene.robot, scene.source)
    world = World(scene, robot)
    problem = TrajectoryProblem.from_scene(scene, robot=robot, world=world)
    q, _ = problem.goal_configuration()  # the hand above the can, the nearest link a hand's
    M = robot.frame_placement(q)
    R, p = M.rotation.copy(), M.translation.copy()
    d, link, obstacle = world.distance(q)
    assert link in world.rigid_with(robot.end_effector)
    assert world.rigid_links_clash(robot.end_effector, R, p, d + 0.05) == pytest.approx((d, link, obstacle))
    assert world.rigid_links_clash(robot.end_effector, R, p, d - 1e-6) is None
    down = world.rigid_links_clash(robot.end_effector, R, p - [0.0, 0.0, 0.1], 0.01)  # 10 cm down: in the can
    assert down is not None and down[0] < 0 and down[2] == "can"


@pytest.mark.parametrize("height, gap", [(0.09, 0.015), (0.11, 0.015), (0.10, 0.01)])
def test_a_hand_that_clashes_alone_clashes_on_the_arm(height, gap):
    # every named roll straight down beside the neighbour: the hand-only test (no IK) finds
    # no clash the posed arm's approach would not find too
    raw = _raw()
    raw["obstacles"].append({"name": "jar", "type": "box", "size": [0.04, 0.04, height], "mass": 0.1,
                             "position": [-0.35, -0.12 - 0.03 - gap - 0.02, 0.09 + height / 2 + 1e-4]})
    scene = Scene.from_dict(raw, source=CAN_SCENE)
    named = [c for c in grasp_candidates(scene) if c.closing is not None and c.approach[2] < -0.99]
    assert len(named) == len(ROUND_ROLLS_DEG)
    robot = Robot.from_spec(grasp_scene(scene, named[0]).robot, scene.source)  # with the hand
    found = 0
    for c in named:
        problem = TrajectoryProblem.from_scene(grasp_scene(scene, c), robot=robot)
        alone = problem.hand_clash()
        if alone is not None:
            found += 1
            assert "jar" in alone
            assert not problem.goal_pose_reachable() or problem.approach_end_clash() is not None
    assert found > 0 if height > 0.09 else found == 0


def test_the_hand_may_touch_its_object_but_nothing_else():
    scene = grasp_scene(Scene.load(CAN_SCENE), grasp_candidates(Scene.load(CAN_SCENE))[0])
    robot = Robot.from_spec(scene.robot, scene.source)
    world = World(scene, robot)
    hand = world.rigid_with(robot.end_effector)
    assert "l_hand_palm_link" in hand and "l_forearm" not in hand
    free = world.ignoring("can", hand)
    result = TrajectoryProblem.from_scene(scene, robot=robot, world=world).solve()
    assert result.success, result.report.reason
    q = result.trajectory.q[-1]  # the grasp, at the end of the approach
    names = [o.name for o in world.obstacles]
    d_all, d_free = world.obstacle_distances(q), free.obstacle_distances(q)
    can, table = names.index("can"), names.index("table")
    clearance = scene.planning.clearance
    assert d_all[can] < clearance <= d_free[can]  # the hand is round the can, the arm's other links clear it
    assert d_free[table] == pytest.approx(d_all[table]) and d_all[table] >= clearance
    assert not world.check(result.trajectory.t, result.trajectory.q).success  # the whole world refuses it


@pytest.mark.long(seconds=40)
def test_fgplan_grasp_lifts_the_can(tmp_path):
    out = tmp_path / "grasp"
    res = runner.invoke(app, ["grasp", str(CAN_SCENE), "--out", str(out)])
    report = json.loads((out / "grasp_report.json").read_text())
    assert res.exit_code == 0, res.output + str(report.get("reason"))
    assert report["success"] is True and report["lift_m"] >= 0.05
    assert report["execution"]["touching_links"] and not report["execution"]["other_contacts"]
    assert report["reach"]["success"] is True and report["grasp_pose"]["frame"] == "root"
    for name in ("grasp.png", "overlay.png", "grasp.gif", "trajectory.npz", "report.json"):
        assert (out / name).stat().st_size > 1000
    # the folder opens in the viewer: its report names the grasp's reach scene, which loads
    grasp = Scene.load(out / "grasp_scene.yaml")
    assert grasp.robot.hand == "mk3" and grasp.target.object == "can" and grasp.target.position is not None
    res = runner.invoke(app, ["view", str(out), "--save", str(out / "grasp.viser")])
    assert res.exit_code == 0, res.output
    assert (out / "grasp.viser").stat().st_size > 1000


def test_the_grasp_benchmarks_scenes_hold_the_idle_arm_clear_of_the_hip():
    # the seed scene's idle right arm hangs with the hand 6 mm from the hip (r_hip_1): every
    # turn of the torso then slid it onto the hip, the closest IK solution of 30 % of the
    # clutter set's unreachable pre-grasp poses; the benchmark's scenes hold it as the board
    # and heights scenes do
    from factorgraph_planner.evaluation.grasp_scenes import IDLE_ARM, clutter_scenes, single_object_scenes

    hanging = Scene.load(SCENES / "icub_table_reach.yaml")
    assert hanging.robot.fixed == {}
    gaps = []
    for scene in (hanging, single_object_scenes(n=1)[0], clutter_scenes(n=1)[0]):
        robot = Robot.from_spec(scene.robot, scene.source)
        world = World(scene, robot)
        gaps.append(min(world.link_distance(np.asarray(scene.robot.start), "r_hand", hip)
                        for hip in ("r_hip_1", "r_hip_3")))
    assert gaps[0] < 0.01 and min(gaps[1:]) > 0.03, gaps
    assert all(s.robot.fixed == IDLE_ARM for s in clutter_scenes(n=3) + single_object_scenes(n=3))
    with pytest.raises(ValueError, match="no link"):
        World(hanging, Robot.from_spec(hanging.robot, hanging.source)).link_distance(
            np.asarray(hanging.robot.start), "r_hand", "tail")
