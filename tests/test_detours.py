"""Detours past an obstacle that appeared on the plan (`planning.detours`), and the
replanner stage that tries them."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from factorgraph_planner.evaluation.scenarios import drop_scenarios
from factorgraph_planner.geometry.world import obstacle_model
from factorgraph_planner.planning.detours import DIRECTIONS, STANDOFF_M, obstacle_detours, support_extent
from factorgraph_planner.planning.problem import TrajectoryProblem
from factorgraph_planner.planning.replan import Replanner
from factorgraph_planner.scene import BoxObstacle, CylinderObstacle
from factors.gp import interpolate

JERK = "constant_acceleration"


@pytest.fixture(scope="module")
def jerk_seed(seed_scene, robot, world):
    """The jerk prior's plan of the seed scene, a maker of fresh problems for it, and its 20
    drop scenarios (the replanning benchmark's)."""
    def fresh(spheres=None):
        return TrajectoryProblem.from_scene(seed_scene, robot=robot, world=world.with_scene(seed_scene),
                                            spheres=spheres, prior=JERK)

    problem = fresh()
    plan = problem.solve()
    assert plan.success
    return problem, plan, fresh, {s.box.name: s for s in drop_scenarios(problem, plan, n=20)}


def test_a_boxs_extent_along_a_direction_is_its_farthest_corner():
    box = BoxObstacle(type="box", name="b", size=(0.1, 0.04, 0.06), position=(0.2, -0.1, 0.3),
                      rpy=(0.3, -0.5, 1.1))
    model = obstacle_model(box)
    corners = np.array(list(itertools.product((-1, 1), repeat=3))) * 0.5 * np.array(box.size)
    R = model.primitive.R
    for u in DIRECTIONS:
        farthest = max(float(u @ (R @ c)) for c in corners)
        assert support_extent(model, u) == pytest.approx(farthest, abs=1e-12)
    # an upright cylinder reaches its radius sideways and half its length up
    can = obstacle_model(CylinderObstacle(type="cylinder", name="c", radius=0.03, length=0.1,
                                          position=(0, 0, 0)))
    assert support_extent(can, np.array([1.0, 0, 0])) == pytest.approx(0.03)
    assert support_extent(can, np.array([0, 0, -1.0])) == pytest.approx(0.05)


def test_detours_past_a_dropped_box_keep_the_past_and_the_goal(jerk_seed):
    problem, plan, fresh, scenarios = jerk_seed
    scn = scenarios["drop_0.5_1.4"]
    replanner = Replanner(fresh(problem.spheres), initial=plan)
    p = replanner.problem
    p.change_obstacles(add=[scn.box])
    X, n = plan.support_states, p.context.n_joints
    k = int(np.searchsorted(p.context.times, scn.t_event, side="right") - 1)
    x_now = replanner.state_at(scn.t_event)
    detours = obstacle_detours(p, X, k, scn.t_event, x_now, [scn.box.name])
    assert 5 <= len(detours) <= len(DIRECTIONS)
    model = next(m for m in p.world.obstacles if m.name == scn.box.name)
    vias = np.array([model.centre + u * (support_extent(model, u) + STANDOFF_M) for u in DIRECTIONS])
    t = np.linspace(scn.t_event, p.context.times[-1], 200)
    changes = []
    for label, Xd in detours:
        assert label.startswith(f"past {scn.box.name} via ")
        np.testing.assert_array_equal(Xd[: k + 1], X[: k + 1])  # the fixed and the held state kept
        np.testing.assert_allclose(Xd[-1, :n], X[-1, :n])  # the plan's goal, at rest
        np.testing.assert_allclose(Xd[-1, n:], 0.0, atol=1e-9)
        # the motion leaves from where the robot is (the support state before the update's
        # time is the plan's, so the interpolation there is near it, not on it: the
        # replanner's measurement factor holds the state exactly)
        np.testing.assert_allclose(_states_at(p, Xd, scn.t_event)[0, :n], x_now[:n], atol=0.01)
        hand = p.kinematics.frame_positions(_states_at(p, Xd, t)[:, :n], p.robot.end_effector)
        gaps = np.linalg.norm(hand[:, None] - vias[None], axis=2).min(axis=0)
        assert gaps.min() < 0.025, label  # passes through one of the via points
        changes.append(np.abs(Xd[k + 1 :, :n] - X[k + 1 :, :n]).max())
    assert changes == sorted(changes)  # the least changed first
    # an obstacle the world does not have gives none
    assert obstacle_detours(p, X, k, scn.t_event, x_now, ["no_such_box"]) == []


def _states_at(problem, X, t):
    """The states (M, o n) of support states X at times t (s)."""
    return interpolate(problem.context.times, X, np.atleast_1d(t), problem.context.qc)


def test_a_box_the_local_stages_cannot_pass_is_passed_by_a_detour_past_it(jerk_seed):
    # the jerk prior's plan, a box dropped 1.4 s ahead of the event at 0.5 s, where the hand
    # rises between the table's front edge and the body: the damped and the wide steps, the
    # Dogleg twin and the via-point detours all end with the forearm in the box; a detour
    # past the box (the hand between it and the body) verifies
    problem, plan, fresh, scenarios = jerk_seed
    scn = scenarios["drop_0.5_1.4"]
    without = Replanner(fresh(problem.spheres), initial=plan, obstacle_detours=0).update(
        scn.t_event, add_obstacles=[scn.box])
    assert not without.success and "drop_0.5_1.4" in without.check.reasons[0]
    replanner = Replanner(fresh(problem.spheres), initial=plan)
    update = replanner.update(scn.t_event, add_obstacles=[scn.box])
    assert update.success, update.check.reasons
    assert update.trajectory.t[0] == scn.t_event
    # the replanner carries on from the detour: a later update is an ordinary one
    later = replanner.update(scn.t_event + 0.5)
    assert later.success and later.iterations <= replanner.settings.max_iterations


def test_obstacle_detour_options_are_checked(jerk_seed):
    problem, plan, _, _ = jerk_seed
    with pytest.raises(ValueError, match="obstacle_detours"):
        Replanner(problem, initial=plan, obstacle_detours=-1)
    with pytest.raises(ValueError, match="obstacle_detour_steps"):
        Replanner(problem, initial=plan, obstacle_detour_steps=0)


def test_a_box_dropped_on_the_target_makes_no_scenario(jerk_seed):
    # 1.6 s after an event at 4.0 s the jerk plan's hand is 1.7 cm from the target: a cube
    # there holds the target, and no goal IK restart finds a collision-free configuration
    # within its tolerance; 0.8 s ahead the box leaves the plan's own goal free
    problem, plan, _, _ = jerk_seed
    ahead = {lead: drop_scenarios(problem, plan, times=(4.0,), leads=(lead,)) for lead in (0.8, 1.6)}
    assert [s.box.name for s in ahead[0.8]] == ["drop_4.0_0.8"]
    assert ahead[1.6] == []
    # that cube is clear of the robot at the event: the goal test is what leaves it out
    traj = plan.trajectory
    centre = problem.robot.frame_position(traj.q[int(np.searchsorted(traj.t, 5.6))])
    assert np.linalg.norm(centre - problem.target) < 0.025
    box = BoxObstacle(type="box", name="near_target", size=(0.05,) * 3, position=tuple(centre.tolist()))
    scene = problem.scene.model_copy(update={"obstacles": list(problem.scene.obstacles) + [box]})
    q_now = traj.q[int(np.searchsorted(traj.t, 4.0))]
    assert problem.world.with_scene(scene).distance(q_now)[0] > problem.scene.planning.clearance + 0.01
