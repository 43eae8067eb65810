"""The iSAM2 replanner: a moved target mid-reach is handled by an update; the reactive
PyBullet run goes around a box that appears on the path; updates' steps, damping and
fallbacks against the plans they must equal."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from factorgraph_planner.planning.problem import TrajectoryProblem
from factorgraph_planner.planning.replan import ANCHOR_SIGMA, Replanner, ReplanSettings, escape_clearance
from factorgraph_planner.scene import BoxObstacle
from factors.gp import interpolate

# The updates' mechanisms are pinned on the constant-velocity prior's seed plan and its
# scenarios (`cv_scene`, `cv_problem`, `cv_plan` in conftest.py: the drops the replanning
# benchmark names); the jerk prior's updates are tested in test_kinodynamic.py and
# test_detours.py and measured in the benchmark.


def test_moved_target_is_reached_after_an_update(cv_scene):
    # the seed scene with the idle right arm held away from the hip: hanging at zero it sits
    # 6.5 mm from the hip, and the updates' torso motion pushes it through
    scene = cv_scene.model_copy(update={"robot": cv_scene.robot.model_copy(
        update={"fixed": {"r_shoulder_roll": 0.35, "r_elbow": 0.6}})})
    problem = TrajectoryProblem.from_scene(scene)
    cv_plan = problem.solve()
    assert cv_plan.success
    robot = problem.robot
    replanner = Replanner(problem, initial=cv_plan)
    new_target = np.asarray(cv_scene.target.position) + np.array([0.0, 0.05, 0.0])  # pushed 5 cm
    update = replanner.update(1.5, target=new_target)
    assert update.trajectory.t[0] == 1.5
    # the dense trajectory is the GP mean of the updated support states at its times
    ctx = problem.context
    S = interpolate(ctx.times, update.support_states, update.trajectory.t, ctx.qc)
    assert np.allclose(update.trajectory.q, S[:, :robot.nq], atol=1e-12)
    assert np.allclose(update.trajectory.qd, S[:, robot.nq:], atol=1e-12)
    # the executed part is kept: the remaining trajectory starts where the plan was at 1.5 s
    k = int(np.searchsorted(cv_plan.trajectory.t, 1.5))
    assert np.allclose(update.trajectory.q[0], cv_plan.trajectory.q[k - 1:k + 1].mean(axis=0), atol=0.02)
    assert update.success, update.check.reasons
    assert np.linalg.norm(robot.frame_position(update.trajectory.q[-1]) - new_target) <= 0.01
    assert replanner.scene.target.position == tuple(new_target)


@pytest.mark.long(seconds=9)
def test_intervals_without_nonlinear_groups_carry_the_proximal_terms(cv_scene):
    # with the reach as the only nonlinear family its group sits in the last interval: the
    # proximal steps still give every free interval a model (a zero one with the damping),
    # so every free state is damped, and the update reaches the moved target
    off = {"obstacle": 0.0, "self_collision": 0.0, "joint_limits": 0.0, "velocity_limits": 0.0}
    problem = TrajectoryProblem.from_scene(cv_scene, weights=off)
    replanner = Replanner(problem, initial=problem.solve(), detours=0, dogleg_fallback=False, wide_steps=0)
    K = problem.context.n_states
    assert replanner.builder.buckets == {K - 2}
    target = np.asarray(cv_scene.target.position) + np.array([0.0, 0.03, 0.0])
    update = replanner.update(1.5, target=target)
    k = replanner._k
    assert sorted(replanner.interval_index) == list(range(K - 1))  # the first update swaps in all of them
    assert np.linalg.norm(problem.robot.frame_position(update.trajectory.q[-1]) - target) <= 1e-3
    assert np.allclose(update.support_states[:k], replanner.initial.support_states[:k], atol=1e-6)


def test_a_dropped_box_is_avoided_by_proximal_steps_one_pass_each(cv_scene, robot, world, cv_problem,
                                                                   cv_plan):
    from factorgraph_planner.evaluation.scenarios import drop_scenarios

    scn = drop_scenarios(cv_problem, cv_plan, n=1)[0]
    problem = TrajectoryProblem.from_scene(cv_scene, robot=robot, world=world.with_scene(cv_scene),
                                           spheres=cv_problem.spheres)
    replanner = Replanner(problem, initial=cv_plan)
    ev = replanner.builder.evaluator
    passes = ev.passes
    update = replanner.update(scn.t_event, add_obstacles=[scn.box])
    assert not problem.world.check(cv_plan.trajectory.t, cv_plan.trajectory.q).success  # box in the way
    assert update.success, update.check.reasons
    assert update.check.min_clearance_m >= cv_scene.planning.clearance
    # each damped Gauss-Newton step linearizes once and evaluates no trial points
    assert ev.passes - passes <= update.iterations


def test_the_plan_can_change_before_the_next_support_state(cv_scene, robot, world, cv_problem, cv_plan):
    # an event at 1.5 s lies inside the interval (1.33 s, 2.0 s) and the box is 1 s ahead: with
    # the support state before the event fixed as well as the measured state, the state at
    # 2.0 s would be fixed too (the GP interpolation is invertible) and no update verified
    from factorgraph_planner.evaluation.scenarios import drop_scenarios

    scn = next(s for s in drop_scenarios(cv_problem, cv_plan, n=20) if s.box.name == "drop_1.5_1.0")
    problem = TrajectoryProblem.from_scene(cv_scene, robot=robot, world=world.with_scene(cv_scene),
                                           spheres=cv_problem.spheres)
    replanner = Replanner(problem, initial=cv_plan, detours=0, dogleg_fallback=False)
    k = int(np.searchsorted(problem.context.times, scn.t_event)) - 1
    update = replanner.update(scn.t_event, add_obstacles=[scn.box])
    assert update.success, update.check.reasons
    assert np.abs(update.support_states[k + 1] - cv_plan.support_states[k + 1]).max() > 0.01
    assert np.allclose(update.support_states[:k], cv_plan.support_states[:k], atol=1e-6)  # executed


def test_the_graph_keeps_its_size_over_a_run_of_updates(cv_scene, robot, world, cv_problem, cv_plan):
    # every damped step replaces the free intervals' linear models (the proximal terms are in
    # them); the removed factors' slots are reused, so a long run's graph holds its initial
    # factors, at most one pin per state, the measurement and one step's replacements (iSAM2
    # adds a step's factors before it removes the ones they replace: at most K - 1 interval
    # models and the measurement), however many steps were made
    problem = TrajectoryProblem.from_scene(cv_scene, robot=robot, world=world.with_scene(cv_scene),
                                           spheres=cv_problem.spheres)
    replanner = Replanner(problem, initial=cv_plan)
    factors = replanner.isam.getFactorsUnsafe
    initial = factors().size()
    K = problem.context.n_states
    steps, sizes = 0, []
    for t_now in (0.5, 1.0, 1.5, 2.0, 2.5):
        update = replanner.update(t_now)
        assert update.success, update.check.reasons
        steps += update.iterations
        size = factors().size()
        live = sum(factors().at(i) is not None for i in range(size))
        assert live <= initial + K + 1  # pins and the measurement on top of the initial factors
        assert size - live <= K  # the free slots: one step's interval models and a measurement
        sizes.append(size)
    assert steps >= 5
    assert max(sizes) <= initial + 2 * K


def test_an_update_that_isam2_cannot_eliminate_is_reported_not_raised(cv_scene, robot, world, cv_problem,
                                                                    cv_plan, monkeypatch):
    # with the measurement and the pins held to 1e-9 (precision 1e18 beside the start
    # prior's 1e10 and the 0.1 rad damping) GTSAM's Cholesky declares an update at 0.5 s
    # indeterminate, in the damped steps and in the Dogleg twin alike: the update answers
    # with the plan before it and the reason, and the replanner refuses further updates
    # with a clear message instead of running a broken iSAM2
    from factorgraph_planner.planning import replan

    monkeypatch.setattr(replan, "PIN_SIGMA", 1e-9)
    scn = _bench_scenario(cv_problem, cv_plan, "drop_0.5_1.0")
    replanner, update = _drop_update((cv_scene, robot, world, cv_problem, cv_plan), scn)
    assert not update.success
    assert update.check.reasons[0].startswith("iSAM2 could not eliminate the update for t = 0.500 s")
    assert len(update.check.reasons) > 1  # and what the plan before it does wrong
    assert np.array_equal(update.support_states, cv_plan.support_states)
    with pytest.raises(RuntimeError, match="cannot take more updates"):
        replanner.update(1.5)


def _bench_scenario(cv_problem, cv_plan, name, held_out: str | None = None):
    """Drop scenario `name` of the benchmark's 20, or of the held-out set `held_out`."""
    from factorgraph_planner.evaluation.scenarios import drop_scenarios, held_out_scenarios

    pool = (held_out_scenarios(cv_problem, cv_plan)[held_out] if held_out
            else drop_scenarios(cv_problem, cv_plan, n=20))
    return next(s for s in pool if s.box.name == name)


def _fresh_replanner(cv_scene, robot, world, cv_problem, cv_plan, **options) -> Replanner:
    problem = TrajectoryProblem.from_scene(cv_scene, robot=robot, world=world.with_scene(cv_scene),
                                           spheres=cv_problem.spheres)
    return Replanner(problem, initial=cv_plan, detours=0, **options)


def _drop_update(args, scn, **options):
    """A fresh replanner (no detours) and its update for the drop scenario `scn`."""
    replanner = _fresh_replanner(*args, **options)
    return replanner, replanner.update(scn.t_event, add_obstacles=[scn.box])


@pytest.mark.parametrize("name, held_out, reason, stage, optimizer", [
    # event at 0.5 s, box 0.6 s ahead: the damped steps leave the hand within the clearance
    # (the Dogleg twin does no better); longer steps from the plan get clear
    ("drop_0.5_0.6", None, "clearance", {"dogleg_fallback": False}, "proximal"),
    # held-out lead times, event at 4.0 s, box 1.2 s ahead: the damped steps stay within the
    # clearance; a Dogleg replanner of the same changed problem verifies (the wide steps,
    # which come first by default, are switched off here)
    ("drop_4.0_1.2", "other_leads", "clearance", {"wide_steps": 0}, "dogleg"),
])
def test_a_fallback_stage_makes_the_update_the_damped_steps_cannot(cv_scene, robot, world, cv_problem,
                                                                   cv_plan, name, held_out, reason, stage,
                                                                   optimizer):
    scn = _bench_scenario(cv_problem, cv_plan, name, held_out)
    args = (cv_scene, robot, world, cv_problem, cv_plan)
    _, alone = _drop_update(args, scn, wide_steps=0, dogleg_fallback=False)
    assert not alone.success and reason in alone.check.reasons[0]
    helped, update = _drop_update(args, scn, **stage)
    assert update.success, update.check.reasons
    assert helped.settings.optimizer == optimizer and update.iterations > helped.settings.max_iterations
    # the replanner carries on from there: a later update is an ordinary one of its kind
    later = helped.update(scn.t_event + 0.5)
    assert later.success and later.trajectory.t[0] == scn.t_event + 0.5


def test_an_update_that_changes_nothing_keeps_the_plan(cv_scene, robot, world, cv_problem, cv_plan):
    # iSAM2 leaves its construction with the undamped Gauss-Newton step from the plan as its
    # delta (0.3-0.9 rad here); the first update linearizes at the plan, not there, so an
    # update with nothing new stays on the plan (0.6 rad away when it relinearized there,
    # 0.1 rad with iSAM2's plain Gauss-Newton)
    args = (cv_scene, robot, world, cv_problem, cv_plan)
    for optimizer, tol in (("proximal", 0.05), ("gn", 0.01)):
        replanner = _fresh_replanner(*args, optimizer=optimizer)
        update = replanner.update(0.5)
        assert update.success, update.check.reasons
        assert np.abs(update.support_states - cv_plan.support_states).max() < tol, optimizer


def test_replanner_options_are_checked(cv_problem, cv_plan):
    with pytest.raises(ValueError, match="optimizer"):
        Replanner(cv_problem, initial=cv_plan, optimizer="lbfgs")
    with pytest.raises(ValueError, match="anchor_sigma"):
        Replanner(cv_problem, initial=cv_plan, anchor_sigma=0.0)
    with pytest.raises(ValueError, match="anchor_sigma"):
        Replanner(cv_problem, initial=cv_plan, optimizer="gn", anchor_sigma=float("nan"))
    # each optimizer's own default: the damping of the proximal steps, the others' fixed prior
    for optimizer, sigma in ANCHOR_SIGMA.items():
        assert Replanner(cv_problem, initial=cv_plan, optimizer=optimizer).settings.sigma == sigma
    with pytest.raises(ValueError, match="wide_steps"):
        Replanner(cv_problem, initial=cv_plan, wide_steps=-1)
    with pytest.raises(ValueError, match="wide_sigma"):
        Replanner(cv_problem, initial=cv_plan, wide_sigma=0.0)
    with pytest.raises(ValueError, match="prior_damping"):
        Replanner(cv_problem, initial=cv_plan, prior_damping=-1.0)
    with pytest.raises(ValueError, match="early_check"):
        Replanner(cv_problem, initial=cv_plan, early_check=0)
    # settings as one object, keyword options on top of them
    r = Replanner(cv_problem, initial=cv_plan, settings=ReplanSettings(detours=0), wide_steps=0)
    assert (r.settings.detours, r.settings.wide_steps, r.settings.dogleg_fallback) == (0, 0, True)
    # the anchor follows the optimizer unless it is given, also on settings made from others
    assert replace(ReplanSettings(), optimizer="gn").sigma == ANCHOR_SIGMA["gn"]
    assert ReplanSettings(optimizer="gn", anchor_sigma=0.5).sigma == 0.5


@pytest.mark.parametrize("name", ["drop_0.5_2.6", "drop_1.5_2.2"])
def test_damping_in_the_priors_metric_verifies_in_three_steps(cv_scene, robot, world, cv_problem,
                                                               cv_plan, name):
    # three damped steps, no fallback: with the GP prior's metric in the damping the plan
    # around the box verifies; with the isotropic damping alone (either sigma) it does not
    scn = _bench_scenario(cv_problem, cv_plan, name)
    args = (cv_scene, robot, world, cv_problem, cv_plan)
    alone = {"max_iterations": 3, "early_check": None, "wide_steps": 0, "dogleg_fallback": False}
    _, smooth = _drop_update(args, scn, **alone)
    assert smooth.success and smooth.iterations == 3, smooth.check.reasons
    for sigma in (0.1, 0.03):
        _, isotropic = _drop_update(args, scn, prior_damping=0.0, anchor_sigma=sigma, **alone)
        assert not isotropic.success


def test_an_update_that_verifies_at_its_early_check_stops_there(cv_scene, robot, world, cv_problem,
                                                                cv_plan):
    scn = _bench_scenario(cv_problem, cv_plan, "drop_1.5_1.4")
    args = (cv_scene, robot, world, cv_problem, cv_plan)
    replanner, early = _drop_update(args, scn)
    assert early.success and early.iterations == replanner.settings.early_check == 3
    _, late = _drop_update(args, scn, early_check=None)
    assert late.success and late.iterations == replanner.settings.max_iterations


def test_the_damped_steps_stop_at_the_first_iterate_that_verifies_after_the_early_check(
        cv_scene, robot, world, cv_problem, cv_plan):
    # box 1.0 s ahead of the event at 1.0 s: the iterate after 3 steps does not verify, the
    # one after 4 does; checked after each step from the early check on, the update stops
    # there (it made all 6 steps when only the 3rd and the last were checked)
    scn = _bench_scenario(cv_problem, cv_plan, "drop_1.0_1.0")
    args = (cv_scene, robot, world, cv_problem, cv_plan)
    alone = {"max_iterations": 3, "early_check": None, "wide_steps": 0, "dogleg_fallback": False}
    _, three = _drop_update(args, scn, **alone)
    assert not three.success
    replanner, update = _drop_update(args, scn)
    assert update.success and update.iterations == 4 < replanner.settings.max_iterations


def test_reactive_run_goes_around_a_box_that_appears_mid_reach():
    from factorgraph_planner.geometry.world import World
    from factorgraph_planner.scene import Scene
    from factorgraph_planner.sim.react import DEFAULT_LATENCY_S, run_reactive
    from tests.conftest import SCENES

    scene = Scene.load(SCENES / "icub_table_react.yaml")
    run = run_reactive(scene, n_frames=0)
    # the box is on the path: the plan made without it would run into it
    box = scene.events[0].add
    world = World(scene.model_copy(update={"obstacles": [*scene.obstacles, box]}), run.record_robot)
    first = TrajectoryProblem.from_scene(scene, robot=run.record_robot).solve().trajectory
    assert not world.check(first.t, first.q).success
    (reaction,) = run.reactions
    assert reaction.verified and reaction.in_time and abs(reaction.t_switch - 0.5 - DEFAULT_LATENCY_S) < 0.01
    # the update's own time leaves out its exact checks; the wall time (the budget's) has them
    assert 0 < reaction.update_time_s < reaction.wall_time_s <= DEFAULT_LATENCY_S
    assert run.report["contact_steps"] == 0  # neither the box nor the table
    assert run.report["final_hand_error_m"] <= 0.02
    assert run.success


@pytest.mark.long(seconds=10)
def test_a_told_run_that_holds_still_plans_again_from_where_it_holds():
    # a box dropped at 1 s where the hand is planned at 2 s: the arm is already within the
    # clearance at the switch, neither the update nor the plan from the moving state
    # verifies, and the robot holds still, clear of it; the next plan from the held state
    # (at rest) verifies and the reach goes on to the target, touching nothing. The run
    # itself is not a success: its first answer neither verified nor came in time
    from factorgraph_planner.scene import Scene
    from factorgraph_planner.sim.react import parse_event, run_reactive
    from tests.conftest import SCENES

    scene = Scene.load(SCENES / "icub_table_react.yaml").model_copy(update={"events": []})
    event = parse_event("t=1.0: box [-0.087, -0.382, 0.183] size [0.05, 0.05, 0.05]")
    run = run_reactive(scene, events=[event], n_frames=0)
    held, retry = run.reactions
    assert held.method == "hold" and not held.verified and "(clear)" in held.reason
    assert retry.method == "from scratch (held)" and retry.verified
    assert retry.change == "retry from the held state"
    assert held.t_switch <= retry.t_event < held.t_switch + 0.1
    assert run.report["contact_steps"] == 0 and run.report["final_hand_error_m"] <= 0.01
    assert not run.success


def test_events_from_the_command_line_are_parsed_or_rejected_with_the_reason():
    import pytest

    from factorgraph_planner.errors import PlannerInputError
    from factorgraph_planner.sim.react import parse_event

    ev = parse_event("t=1.5: box [-0.3, -0.2, 0.15] size [0.05,0.05,0.05]")
    assert ev.t == 1.5 and ev.add.size == (0.05, 0.05, 0.05) and ev.add.position == (-0.3, -0.2, 0.15)
    assert parse_event("t=2: target [-0.38,-0.09,0.15]").target == (-0.38, -0.09, 0.15)
    assert parse_event("t=1: sphere [0,0,0.2] radius 0.03").add.radius == 0.03
    with pytest.raises(PlannerInputError, match="--event 1.*expected"):
        parse_event("box at 1.5 s")
    with pytest.raises(PlannerInputError, match="--event 2"):
        parse_event("t=1: box [0,0,0] size [0.05,-1,0.05]", 1)


def test_an_update_from_within_the_clearance_keeps_most_of_its_start_distance(cv_scene, robot, world,
                                                                               cv_problem, cv_plan):
    # a box seen late (the camera's model of drop_1.5_1.4): at the switch the forearm is
    # 3.9 mm from it, within the 1 cm clearance, so every answer fails the check at its first
    # steps; escaping, the update is checked against 80 % of that distance and verifies
    box = BoxObstacle(type="box", name="seen1", position=(-0.1281, -0.3359, 0.2003),
                      size=(0.0725, 0.0591, 0.0611))
    args = (cv_scene, robot, world, cv_problem, cv_plan)
    t = 1.8
    held = _fresh_replanner(*args, wide_steps=0, dogleg_fallback=False)
    stuck = held.update(t, add_obstacles=[box])
    assert not stuck.success and "clearance below 0.010 m" in stuck.check.reasons[0]
    assert stuck.clearance_m is None
    replanner = _fresh_replanner(*args, wide_steps=0, dogleg_fallback=False)
    update = replanner.update(t, add_obstacles=[box], escape=True)
    assert update.success, update.check.reasons
    d0 = replanner.problem.world.distance(update.trajectory.q[0])[0]
    assert 0.001 < d0 < 0.01
    lowered = escape_clearance(replanner.problem.world, update.trajectory.q[0], 0.01)
    assert update.clearance_m == pytest.approx(lowered) == pytest.approx(0.8 * d0, abs=1e-6)
    # the answer keeps that clearance throughout and moves away from the box
    world_then = replanner.problem.world
    assert world_then.check(update.trajectory.t, update.trajectory.q, clearance=update.clearance_m,
                            start=update.trajectory.q[0]).success
    assert world_then.distance(update.trajectory.q[20])[0] > d0
    # a start that keeps the clearance is checked against it
    assert escape_clearance(world_then, cv_plan.trajectory.q[0], 0.01) == 0.01
