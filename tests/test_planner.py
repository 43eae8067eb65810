"""The planner on the seed and board scenes, the ablation, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.geometry.world import Failure
from factorgraph_planner.planning.problem import TrajectoryProblem
from factorgraph_planner.planning.replan import Replanner
from factorgraph_planner.planning.report import PlanStatus
from factorgraph_planner.robot.ik import solve_position_ik
from factorgraph_planner.scene import Scene

from .conftest import SCENES


@pytest.mark.parametrize("prior", ["constant_velocity", "constant_acceleration"])
def test_the_toy_arm_plans_around_its_box(toy_scene, prior):
    """The planner is not the iCub's alone: on the four-joint toy arm the straight path hits
    the box, and the plan of either prior goes around it and verifies."""
    p = TrajectoryProblem.from_scene(toy_scene, prior=prior)
    straight = p.dense(p.straight_line(p.goal_configuration()[0]))
    assert "box" in p.world.check(straight.t, straight.q).colliding_obstacles
    plan = p.solve()
    assert plan.success, plan.report["reason"]
    assert plan.report["min_clearance_m"] >= toy_scene.planning.clearance
    assert plan.report["final_position_error_m"] <= toy_scene.target.tolerance


def test_seed_scene_plans_successfully(seed_plan, seed_scene, robot):
    rep = seed_plan.report
    assert seed_plan.success, rep["reason"]
    assert rep.status is PlanStatus.VERIFIED and rep.reason is None and rep.as_dict()["status"] == "verified"
    assert rep["min_clearance_m"] >= seed_scene.planning.clearance
    assert rep["final_position_error_m"] <= 0.01
    assert rep["joint_limit_violation_rad"] == 0.0 and rep["velocity_limit_ratio"] <= 1.0
    assert rep["self_collision_steps"] == 0
    traj = seed_plan.trajectory
    assert traj.q.shape == (600, 10) and traj.t[-1] == pytest.approx(6.0)
    assert np.allclose(traj.q[0], seed_scene.robot.start, atol=1e-4)
    # the torso moves, and has to: with the torso locked the arm cannot reach the target
    assert rep["torso_excursion_rad"] > 0.05
    lower, upper = robot.lower.copy(), robot.upper.copy()
    lower[:3] = upper[:3] = 0.0
    _, arm_only_error = solve_position_ik(
        robot,
        np.array(seed_scene.target.position),
        np.asarray(seed_scene.robot.start),
        lower,
        upper,
        iterations=500,
    )
    assert arm_only_error > seed_scene.target.tolerance
    assert set(rep["cost_by_family"]) >= {"gp_prior", "reach", "obstacle", "joint_limits", "velocity_limits"}


def test_without_obstacles_the_plan_hits_the_table(seed_scene, robot, world):
    problem = TrajectoryProblem.from_scene(seed_scene, robot=robot, world=world, obstacles=False)
    assert "obstacle" not in [f.name for f in problem.families]
    result = problem.solve(max_attempts=1)
    assert not result.success
    assert "table" in result.report["reason"] and result.report["colliding_steps"] > 0
    assert result.report["final_position_error_m"] <= 0.01  # it reaches, through the table
    # the same failure as a code, one per reason, and the report's status
    assert result.report["failures"][0] == "clearance" and result.report.failures[0] is Failure.CLEARANCE
    assert result.report.status is PlanStatus.COLLISION and not result.report.success
    assert result.report.as_dict()["status"] == "collision"
    assert len(result.check.failures) == len(result.check.reasons)


def test_an_approach_direction_is_met_or_the_check_names_it(toy_scene):
    # the toy arm's hand (its x axis along the last link) reaching the target with the hand
    # pointing as at the goal configuration it was made from, and pitched 30 deg in the
    # arm's plane: both verified within the tolerance; yawed 60 deg out of that plane (the
    # three pitch joints cannot turn it there at that position): goal_not_reached, the
    # reason naming the approach and its angle. With the constant-velocity prior: the jerk
    # prior's plan of the pitched approach ends with the forearm 0.7 mm inside the box (its
    # own approach verifies at 0.46 deg), the hinge's known local optimum at a face
    from tests.toy_robot import GOAL

    toy_scene = toy_scene.model_copy(update={"planning": toy_scene.planning.model_copy(
        update={"prior": "constant_velocity"})})

    robot = TrajectoryProblem.from_scene(toy_scene).robot
    own = robot.frame_placement(np.asarray(GOAL)).rotation[:, 0]
    horizontal = np.array([own[0], own[1], 0.0]) / np.hypot(own[0], own[1])
    side = np.cross(horizontal, [0.0, 0.0, 1.0])
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    pitched = c * own + s * np.cross(side, own)
    c, s = np.cos(np.radians(60)), np.sin(np.radians(60))
    yawed = np.array([c * own[0] - s * own[1], s * own[0] + c * own[1], own[2]])
    for direction, verified in ((own, True), (pitched, True), (yawed, False)):
        scene = toy_scene.model_copy(update={
            "target": toy_scene.target.model_copy(update={"approach": tuple(direction)}),
            "robot": toy_scene.robot.model_copy(update={"approach_axis": (1.0, 0.0, 0.0)}),
        })
        result = TrajectoryProblem.from_scene(scene, robot=robot).solve()
        angle = result.check.final_approach_error_deg
        assert result.success == verified, result.report["reason"]
        if verified:
            assert angle <= 1.0 and result.report["final_approach_error_deg"] == angle
        else:
            assert angle > scene.target.approach_tolerance_deg
            assert result.report.status == PlanStatus.GOAL_NOT_REACHED
            assert "approach" in result.report["reason"]


def test_a_top_reach_brings_the_palm_down_on_the_target():
    # the seed scene with the palm's normal (-y of l_hand) pointing down at the end
    scene = Scene.load(SCENES / "icub_table_top_reach.yaml")
    result = TrajectoryProblem.from_scene(scene).solve()
    assert result.success, result.report["reason"]
    assert result.check.final_approach_error_deg <= scene.target.approach_tolerance_deg
    R = result.problem.robot.frame_placement(result.trajectory.q[-1]).rotation
    assert (R @ np.array([0.0, -1.0, 0.0]))[2] < -np.cos(np.radians(10))
    # without the approach the same reach ends with the palm facing sideways
    plain = TrajectoryProblem.from_scene(Scene.load(SCENES / "icub_table_reach.yaml")).solve()
    assert plain.check.final_approach_error_deg is None and plain.report["final_approach_error_deg"] is None


def test_board_scene_plans_successfully():
    scene = Scene.load(SCENES / "icub_board_reach.yaml")
    result = TrajectoryProblem.from_scene(scene).solve()
    assert result.success, result.report["reason"]
    assert result.report["min_clearance_m"] >= 0.01


def test_unreachable_target_reports_the_reason(seed_scene, robot, world):
    far = seed_scene.model_copy(
        update={"target": seed_scene.target.model_copy(update={"position": (-0.9, -0.1, 0.15)})}
    )
    from factorgraph_planner.geometry.world import World

    result = TrajectoryProblem.from_scene(far, robot=robot, world=World(far, robot)).solve(max_attempts=1)
    assert not result.success
    assert "unreachable" in result.report["reason"]
    assert result.report.status is PlanStatus.UNREACHABLE
    assert result.report.as_dict()["status"] == "unreachable"
    tried = result.report["goal_ik_seeds"]
    assert tried > 1 and f"of {tried} seeds tried" in result.report["reason"]


@pytest.mark.long(seconds=11)
def test_goal_ik_restarts_find_the_goal_the_start_seed_misses():
    """hard_05: IK from the start stops 1.2 cm from the target (tolerance 1 cm); the
    restarts (via points, random seeds) find a collision-free goal within the tolerance."""
    from factorgraph_planner.evaluation.generated_scenes import hard_scenes

    scene = next(s for s in hard_scenes() if s.name == "hard_05")
    problem = TrajectoryProblem(scene)
    _, err_start = solve_position_ik(problem.robot, problem.target, problem.q_start)
    assert err_start > scene.target.tolerance
    q, err = problem.goal_configuration()
    assert err <= scene.target.tolerance and problem.goal_ik_tried > 1
    assert problem.world.distance(q)[0] >= scene.planning.clearance and not problem.world.self_collisions(q)


def test_initialization_from_a_given_trajectory(seed_problem, seed_plan):
    again = seed_problem.solve(initial=seed_plan.trajectory)
    assert again.success and again.report["initialization"] == "given"
    assert again.report["iterations"] <= seed_plan.report["iterations"]
    with pytest.raises(ValueError, match="initial states must be"):
        seed_problem.solve(initial=np.zeros((3, 20)))


def test_all_attempts_keeps_the_cheapest_verified_plan(seed_problem, seed_plan):
    best = seed_problem.solve(all_attempts=True)
    assert best.success
    # the first plan that verifies is among those tried, so the best cannot cost more
    assert best.report["final_cost"] <= seed_plan.report["final_cost"] * (1 + 1e-9)
    if seed_plan.report["attempts"] < 4:  # it went on searching after the first verified plan
        assert best.report["iterations"] > seed_plan.report["iterations"]


def test_dogleg_keeps_a_converged_plan(seed_problem, seed_plan):
    result = seed_problem.solve(optimizer="dogleg", initial=seed_plan.support_states)
    assert result.report["optimizer"] == "dogleg"
    assert result.report["final_cost"] <= seed_plan.report["final_cost"] * 1.05


def test_gauss_newton_is_selectable(seed_problem, seed_plan):
    # undamped Gauss-Newton overshoots on hinge costs (documented in the README); it is
    # selectable, and its result is verified like any other
    result = seed_problem.solve(optimizer="gn", initial=seed_plan.support_states)
    assert result.report["optimizer"] == "gn" and result.report["iterations"] >= 1
    # its verdict is the exact check's, whichever way it goes: a check of its own agrees
    recheck = seed_problem.world.check(result.trajectory.t, result.trajectory.q)
    assert result.success == recheck.success and result.report["reason"] == recheck.as_dict()["reason"]
    with pytest.raises(ValueError, match="unknown optimizer"):
        seed_problem.optimize(seed_plan.support_states, "adam")


def test_kernel_warm_up_compiles_what_a_solve_uses(seed_scene, robot, world):
    """`warm_up_kernels` (called when a problem is made) compiles each numba kernel for the
    argument types the families (and the exact check) pass, so a timed solve or replanner
    update, or a check, compiles nothing more."""
    from factorgraph_planner.geometry import check_kernels, sdf_kernels
    from factorgraph_planner.geometry.kernel_warm_up import warm_up_kernels
    from factorgraph_planner.robot import kinematics_kernels as kk
    from factors import context, gp, graph, interval, limits, sphere_pairs

    warm_up_kernels()
    kernels = [kk.joint_frames, kk.points, kk.points_at, kk.point_jacobians_at, kk.directional_jacobians_at,
               sdf_kernels.union_sdf, sdf_kernels.tree_hinges, sphere_pairs._sweep, interval.aggregate_terms,
               interval.interval_information, graph.scatter_rows, graph.accumulate_information,
               context.interpolate_points, gp._interpolation_blocks, gp._interpolation_operator,
               limits.box_hinge_terms, check_kernels.overlapping_pairs, check_kernels.relative_motion]
    before = [list(k.signatures) for k in kernels]
    assert all(before)
    problem = TrajectoryProblem.from_scene(seed_scene, robot=robot, world=world, support_states=4)
    Replanner(problem, initial=problem.solve()).update(1.0)
    assert [list(k.signatures) for k in kernels] == before


@pytest.mark.parametrize("value", [float("nan"), -1.0, float("inf"), "heavy"])
def test_a_weight_that_is_no_finite_non_negative_number_is_refused(toy_scene, value):
    from factorgraph_planner.errors import PlannerInputError

    with pytest.raises(PlannerInputError, match="finite number >= 0") as err:
        TrajectoryProblem.from_scene(toy_scene, weights={"hand_path": value})
    assert err.value.field == "weights.hand_path"


def test_each_stage_logs_its_time_at_info(toy_scene, caplog):
    import logging

    with caplog.at_level(logging.INFO, logger="factorgraph_planner"):
        plan = TrajectoryProblem.from_scene(toy_scene).solve()
    lines = [r.getMessage() for r in caplog.records if r.name.startswith("factorgraph_planner")]
    assert any(m.startswith("problem of toy_arm: kernels") and " world " in m for m in lines)
    assert any(m.startswith("initializations: ") and "goal IK from" in m for m in lines)
    attempts = [m for m in lines if m.startswith("attempt ")]
    assert len(attempts) == plan.report["attempts"] and attempts[-1].endswith("verified") == plan.success


@pytest.mark.parametrize("failure", list(Failure))
def test_the_status_is_the_first_failures_category(seed_plan, failure):
    """A failed check's status names its first failure (collision, self-collision, the
    limits, the goal not reached; `failed` for the others); a goal IK that missed the
    tolerance makes it `unreachable` whatever failed."""
    from dataclasses import replace

    from factorgraph_planner.geometry.world import Finding
    from factorgraph_planner.planning.report import STATUS_OF_FAILURE

    check = replace(seed_plan.check, success=False, findings=[Finding(failure, "a reason"),
                                                               Finding(Failure.CLEARANCE, "another")])
    report = replace(seed_plan.report, check=check)
    assert report.status is STATUS_OF_FAILURE.get(failure, PlanStatus.FAILED)
    assert report.as_dict()["status"] == report.status.value and not report.success
    assert replace(report, goal_ik_error_m=1.0).status is PlanStatus.UNREACHABLE


def test_a_grasp_approach_ends_the_reach_down_its_line(robot, world):
    # the reach plans to the pre-grasp point 6 cm above the seed target, at rest with the palm
    # down; the approach follows it in 1.5 s, down the straight line to the target
    scene = Scene.load(SCENES / "icub_table_top_approach.yaml")
    problem = TrajectoryProblem.from_scene(scene, robot=robot)
    assert problem.scene.target.position[2] == pytest.approx(scene.target.position[2] + 0.06)
    result = problem.solve()
    rep = result.report
    assert result.success, rep["reason"]
    tgt = scene.target
    assert rep["approach_line_error_m"] <= tgt.approach_line_tolerance
    assert rep["pregrasp_error_m"] <= tgt.approach_line_tolerance
    assert rep["final_position_error_m"] <= tgt.tolerance
    assert rep["final_approach_error_deg"] <= tgt.approach_tolerance_deg
    traj = result.trajectory
    assert traj.t[-1] == pytest.approx(scene.planning.duration + tgt.approach_duration)
    assert rep["steps"] == len(traj.t) == scene.planning.steps + 150
    # the approach: the hand moves toward the target along -z only, never back, palm down
    last = traj.t >= scene.planning.duration
    hand = np.array([robot.frame_position(q) for q in traj.q[last]])
    assert np.all(np.diff(hand[:, 2]) <= 1e-9) and hand[0, 2] - hand[-1, 2] == pytest.approx(0.06, abs=0.01)
    assert np.abs(hand[:, :2] - np.asarray(tgt.position[:2])).max() <= tgt.approach_line_tolerance
    # smooth: within the kinodynamic limits the check enforces for the jerk prior
    assert rep["acceleration_limit_ratio"] <= 1.0 and rep["velocity_limit_ratio"] <= 1.0
    # the same trajectory against a scene whose approach comes in 30 deg off vertical: the
    # check names the line and the pre-grasp point
    tilted = (np.sin(np.radians(30)), 0.0, -np.cos(np.radians(30)))
    other = scene.model_copy(update={"target": tgt.model_copy(update={"approach": tilted,
                                                                     "approach_tolerance_deg": 45})})
    check = world.with_scene(other).check(traj.t, traj.q)
    assert not check.success and check.approach_line_error_m > tgt.approach_line_tolerance
    assert any("approach leaves its line" in r for r in check.reasons)
    assert any("pre-grasp point" in r for r in check.reasons)
    # a reach without a segment reports none
    plain = TrajectoryProblem.from_scene(Scene.load(SCENES / "icub_table_top_reach.yaml"), robot=robot)
    assert plain.approach is None and plain.scene is plain.full_scene
    # replanning does not keep the appended approach: refused, the field named
    with pytest.raises(PlannerInputError) as info:
        Replanner(problem, initial=result)
    assert info.value.field == "target.approach_distance"
