"""The jerk (constant-acceleration) prior, acceleration and torque limits, the kinodynamic
verification: definitions, Jacobians against numerical differentiation, plans."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import quad_vec

from factors import AccelerationLimits, TorqueLimits, TrajectoryContext, numerical_jacobian
from factors.gp import interpolate, interpolation, prior_mean_through, process_covariance, transition
from tests.conftest import four_state_problem
from tests.jacobians import assert_family_jacobian, assert_jacobian

CA = "constant_acceleration"


def _past_the_limits(p):
    """A straight line through the obstacles with velocities and accelerations past their
    limits."""
    q_goal, _ = p.goal_configuration()
    X = p.straight_line(q_goal)
    n = p.robot.nq
    rng = np.random.default_rng(0)
    X[1:, n:2 * n] += rng.normal(scale=0.6, size=(len(X) - 1, n))
    X[1:, 2 * n:] += rng.normal(scale=6.0, size=(len(X) - 1, n))
    return X


@pytest.fixture(scope="module")
def ca_problem(seed_scene, robot, world):
    """The seed scene on the iCub with the jerk prior, four support states."""
    return four_state_problem(seed_scene, robot=robot, world=world, prior=CA)


@pytest.fixture(scope="module")
def ca_states(ca_problem):
    """A straight line through the table with velocities and accelerations past their limits."""
    return _past_the_limits(ca_problem)


@pytest.fixture(scope="module")
def ca_toy(toy_scene):
    """The toy arm's scene with the jerk prior and states past the limits."""
    p = four_state_problem(toy_scene, prior=CA)
    return p, _past_the_limits(p)


def _arm(request, arm):
    if arm == "toy":
        return request.getfixturevalue("ca_toy")
    return request.getfixturevalue("ca_problem"), request.getfixturevalue("ca_states")


def test_constant_acceleration_covariance_and_blocks_are_the_definition():
    n, dt, tau = 2, 0.6, 0.25
    qc = np.array([0.5, 2.0])
    # Q(dt) = int_0^dt Phi(s) L Qc L^T Phi(s)^T ds, white noise on the third derivative
    L = np.zeros((3 * n, n))
    L[2 * n:] = np.eye(n)
    Q_num, _ = quad_vec(lambda s: transition(s, n, 3) @ L @ np.diag(qc) @ L.T @ transition(s, n, 3).T, 0, dt)
    assert np.allclose(process_covariance(dt, qc, 3), Q_num, atol=1e-14)
    Psi = process_covariance(tau, qc, 3) @ transition(dt - tau, n, 3).T @ np.linalg.inv(
        process_covariance(dt, qc, 3))
    lam, psi = interpolation(tau, dt, qc, 3)
    assert np.allclose(psi, Psi, atol=1e-10)
    assert np.allclose(lam, transition(tau, n, 3) - Psi @ transition(dt, n, 3), atol=1e-10)
    lam0, psi0 = interpolation(0.0, dt, qc, 3)
    assert np.allclose(lam0, np.eye(3 * n)) and np.allclose(psi0, 0)


def test_jerk_prior_interpolates_constant_acceleration_exactly_and_is_c2(rng):
    n, qc = 3, np.ones(3)
    x0 = rng.standard_normal(3 * n)
    dt = 0.7
    x1 = transition(dt, n, 3) @ x0
    t = np.linspace(0, dt, 9)
    S = interpolate(np.array([0.0, dt]), np.stack([x0, x1]), t, qc)
    q0, v0, a0 = x0[:n], x0[n:2 * n], x0[2 * n:]
    assert np.allclose(S[:, :n], q0 + t[:, None] * v0 + 0.5 * t[:, None] ** 2 * a0)
    assert np.allclose(S[:, 2 * n:], a0)
    # any states: the mean's acceleration is continuous at a support state (C2) and is the
    # derivative of its velocity
    times = np.array([0.0, 0.5, 1.2])
    X = rng.standard_normal((3, 3 * n))
    for h in (1e-3, 1e-5):  # the gap closes in proportion to h (a bounded jerk)
        left, right = interpolate(times, X, np.array([0.5 - h, 0.5 + h]), qc)[:, 2 * n:]
        assert np.abs(left - X[1, 2 * n:]).max() < 1e3 * h and np.abs(right - X[1, 2 * n:]).max() < 1e3 * h
    h = 1e-6
    tt = np.array([0.8 - h, 0.8 + h])
    a, b = interpolate(times, X, tt, qc)
    mid = interpolate(times, X, np.array([0.8]), qc)[0]
    assert np.allclose((b[n:2 * n] - a[n:2 * n]) / (2 * h), mid[2 * n:], atol=1e-5)
    assert np.allclose((b[:n] - a[:n]) / (2 * h), mid[n:2 * n], atol=1e-5)


def test_prior_mean_through_waypoints_is_minimum_jerk_and_the_priors_minimum(rng):
    """Rest to rest, the jerk prior's mean is the quintic minimum-jerk profile (positions,
    velocities and accelerations at the support times); through an interior waypoint it
    passes there, and every other path through the same waypoints costs the prior more."""
    times = np.linspace(0.0, 6.0, 10)
    q0, q1 = np.array([0.2, -1.0]), np.array([1.0, 0.5])
    X = prior_mean_through(times, np.array([0.0, 6.0]), np.stack([q0, q1]), 3)
    s = times / 6.0
    pos, vel, acc = 10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / 6, \
        (60 * s - 180 * s**2 + 120 * s**3) / 36
    for k, profile in enumerate((pos, vel, acc)):
        expected = (q0 if k == 0 else 0) + profile[:, None] * (q1 - q0)
        assert np.allclose(X[:, 2 * k:2 * k + 2], expected, atol=1e-9)
    for order in (2, 3):
        t_way = np.array([0.0, 2.5, 6.0])
        q_way = np.array([[0.0, 0.0], [1.0, -0.4], [0.3, 0.2]])
        X = prior_mean_through(times, t_way, q_way, order)
        S = interpolate(times, X, t_way, np.ones(2))
        assert np.allclose(S[:, :2], q_way, atol=1e-9)
        assert np.allclose(X[[0, -1], 2:], 0.0, atol=1e-12)  # at rest at both ends

        for _ in range(5):  # any other path, at rest at the ends, costs more than the mean
            other = X.copy()  # through the waypoints that path passes
            other[1:-1] += rng.standard_normal(other[1:-1].shape) * 0.05
            passed = interpolate(times, other, t_way, np.ones(2))[:, :2]
            mean = prior_mean_through(times, t_way, passed, order)
            assert _prior_cost(times, other, order) > _prior_cost(times, mean, order)


def _prior_cost(times: np.ndarray, X: np.ndarray, order: int) -> float:
    """The GP prior's cost of support states X (unit Qc): sum of the Mahalanobis terms."""
    out, n = 0.0, X.shape[1] // order
    for i in range(len(times) - 1):
        dt = times[i + 1] - times[i]
        e = transition(dt, n, order) @ X[i] - X[i + 1]
        out += e @ np.linalg.solve(process_covariance(dt, np.ones(n), order), e)
    return out


@pytest.mark.parametrize("arm", ["toy", "icub"])
@pytest.mark.parametrize("name", ["gp_prior", "start_state", "goal_velocity", "reach", "obstacle",
                                  "self_collision", "joint_limits", "velocity_limits", "acceleration_limits",
                                  "torso_velocity", "hand_path", "elbow_height"])
def test_family_jacobians_with_the_jerk_prior(request, arm, name):
    problem, X = _arm(request, arm)
    fam = problem.family(name)
    r, J = assert_family_jacobian(fam, X, atol=1e-5)
    assert J.shape[-1] == fam.groups().shape[1] * 3 * problem.robot.nq
    if name in ("acceleration_limits", "velocity_limits"):
        assert np.abs(r).sum() > 0  # the states exceed these limits, so the test means something


@pytest.mark.parametrize("arm", ["toy", "icub"])
def test_torque_family_is_the_inverse_dynamics_over_the_limits(request, arm):
    problem, X = _arm(request, arm)
    dyn = problem.dynamics
    fam = TorqueLimits(dyn, margin=0.9, weight=1.0)  # 10 % of the limits: many terms active
    fam.bind(problem.context)
    r, _ = assert_family_jacobian(fam, X, atol=1e-5)
    assert (r != 0).sum() >= 5
    # the hinge terms are the torques' excess over the bound, from pinocchio directly
    ctx = problem.context
    S = ctx.interval_states(X, fam.points_per_interval)
    n = ctx.n_joints
    tau = dyn.torques(S[:, :n], S[:, n:2 * n], S[:, 2 * n:])
    ratio = tau / dyn.torque_limit
    expect = np.maximum(0, ratio - 0.1) - np.maximum(0, -0.1 - ratio)
    p_idx, j_idx, hv, _, _ = fam.hinge_terms(S, jacobian=False)
    assert np.allclose(hv, expect[p_idx, j_idx]) and len(hv) == np.count_nonzero(expect)


def test_torque_derivatives_are_pinocchios_analytic_ones(ca_problem, rng):
    dyn = ca_problem.dynamics
    n = dyn.n_joints
    Q, V, A = (rng.normal(0, s, (3, n)) for s in (0.4, 0.5, 1.0))
    tau, dq, dv, da = dyn.torque_derivatives(Q, V, A)
    for b in range(len(Q)):
        for which, D in enumerate((dq, dv, da)):
            def torques(x, b=b, which=which):
                args = [Q[b:b + 1].copy(), V[b:b + 1].copy(), A[b:b + 1].copy()]
                args[which] = x[None]
                return dyn.torques(*args)[0]

            assert_jacobian(D[b], numerical_jacobian(torques, (Q, V, A)[which][b]), what=f"d tau / d {which}")
    assert np.allclose(da, np.swapaxes(da, 1, 2))  # the mass matrix, made symmetric


def test_kinodynamic_families_need_the_jerk_prior(ca_problem):
    ctx = ca_problem.context
    cv = TrajectoryContext(ctx.times, ctx.n_joints, ctx.qc, ctx.interp_per_interval, order=2)
    with pytest.raises(ValueError, match="constant_acceleration"):
        AccelerationLimits(np.full(ctx.n_joints, 4.0)).bind(cv)
    with pytest.raises(ValueError, match="constant_acceleration"):
        TorqueLimits(ca_problem.dynamics).bind(cv)


@pytest.fixture(scope="module")
def seed_plans(seed_scene, robot, world):
    from factorgraph_planner.planning.problem import TrajectoryProblem

    return {prior: TrajectoryProblem.from_scene(seed_scene, robot=robot, world=world, prior=prior).solve()
            for prior in (CA, "constant_velocity")}


def test_jerk_prior_plan_is_smooth_and_within_its_limits(seed_plans, robot):
    plan, cv = seed_plans[CA], seed_plans["constant_velocity"]
    rep = plan.report
    assert plan.success and rep["prior"] == CA
    assert rep["mean_sq_jerk"] < 1.0 < 100 < cv.report["mean_sq_jerk"]
    assert rep["max_torque_ratio"] <= 1.0 and rep["acceleration_limit_ratio"] <= 1.0
    assert rep["max_joint_acceleration"] <= robot.acceleration_limit.max()
    # the dense output carries the prior's accelerations, C2: no jump between samples
    qdd = plan.trajectory.qdd
    assert qdd is not None and np.abs(np.diff(qdd, axis=0)).max() < 0.05
    # the constant-velocity plan's accelerations jump at its support states
    assert np.abs(np.diff(cv.trajectory.accelerations(), axis=0)).max() > 0.5
    # it starts and ends at rest (the goal_velocity weight was once too weak: 0.23 rad/s)
    end = plan.support_states[-1]
    assert np.abs(end[robot.nq:]).max() < 1e-3


def test_the_default_acceleration_limit_binds_the_jerk_prior_a_set_one_both(seed_plans, world, seed_scene):
    # the constant-velocity seed plan exceeds the default 4 rad/s^2: reported, not enforced,
    # also after the scene's round trip through its dict (the limit stays unset)
    cv = seed_plans["constant_velocity"]
    assert cv.success and cv.report["acceleration_limit_ratio"] > 1.0
    seed_scene = seed_scene.with_updates(prior="constant_velocity")
    again = type(seed_scene).model_validate(seed_scene.model_dump(exclude={"source"}, exclude_none=True))
    assert world.with_scene(again).check(cv.trajectory.t, cv.trajectory.q).success
    assert not world.with_scene(again).acceleration_enforced  # the limits figure says so
    # the same limit set in the scene is enforced, whatever the prior
    limited = seed_scene.model_copy(update={"robot": seed_scene.robot.model_copy(
        update={"acceleration_limit": 4.0})})
    check = world.with_scene(limited).check(cv.trajectory.t, cv.trajectory.q)
    assert not check.success and any(r.startswith("acceleration limit exceeded") for r in check.reasons)
    assert world.with_scene(limited).acceleration_enforced


def test_trajectory_keeps_its_accelerations(seed_plans, tmp_path):
    from factorgraph_planner.trajectory import Trajectory

    traj = seed_plans[CA].trajectory
    traj.save(tmp_path / "t.npz")
    back = Trajectory.load(tmp_path / "t.npz")
    assert np.array_equal(back.qdd, traj.qdd) and back.mean_sq_jerk() == traj.mean_sq_jerk()


def test_jerk_is_the_third_derivative_on_even_and_uneven_samples():
    from factorgraph_planner.trajectory import Trajectory

    # q = a t^3 / 6 + t^2 has jerk a everywhere; the uneven grid is a replanned
    # trajectory's (its first sample the update's time, just before the grid's next)
    a = np.array([1.5, -4.0])
    for t in (np.linspace(0.0, 2.0, 201), np.concatenate([[0.5037], np.linspace(0.51, 2.0, 150)])):
        q = a * t[:, None] ** 3 / 6 + t[:, None] ** 2
        traj = Trajectory(t, q, np.gradient(q, t, axis=0), ("a", "b"))
        assert np.allclose(traj.jerk(), a, rtol=1e-5)
        assert traj.mean_sq_jerk() == pytest.approx(float(a @ a), rel=1e-5)
    # on even samples it is the third difference over dt^3, the figure users compare
    t = np.linspace(0.0, 1.0, 50)
    q = np.sin(3 * t)[:, None]
    traj = Trajectory(t, q, q, ("a",))
    assert np.allclose(traj.jerk(), np.diff(q, n=3, axis=0) / (t[1] - t[0]) ** 3, rtol=1e-9)


def test_from_scratch_keeps_the_jerk_prior_given_apart_from_the_scene(seed_scene, robot, world):
    # the scene says constant velocity; the problem was given the jerk prior: its scene and
    # world say so (the check enforces the jerk prior's acceleration limit), and so does a
    # plan from scratch
    from factorgraph_planner.planning.replan import scratch_problem

    cv_scene = seed_scene.with_updates(prior="constant_velocity")
    ca_problem = four_state_problem(cv_scene, robot=robot, world=world.with_scene(cv_scene), prior=CA)
    assert ca_problem.scene.planning.prior == CA and ca_problem.world.acceleration_enforced
    assert not world.with_scene(cv_scene).acceleration_enforced
    n = ca_problem.robot.nq
    x_now = np.concatenate([ca_problem.q_start, np.full(n, 0.1), np.full(n, -0.2)])
    fresh = scratch_problem(ca_problem, x_now, 1.0)
    assert fresh.prior == CA
    start = fresh.family("start_state")
    assert np.allclose(start.qd_start, 0.1) and np.allclose(start.qdd_start, -0.2)
    # its initializations leave the start in its own motion (the prior's mean from that
    # state), not from rest, and still arrive at rest
    n3 = slice(n, 2 * n), slice(2 * n, 3 * n)
    for _, X in fresh.initial_candidates():
        assert np.allclose(X[0, :n], ca_problem.q_start, atol=1e-9)
        assert np.allclose(X[0, n3[0]], 0.1, atol=1e-9) and np.allclose(X[0, n3[1]], -0.2, atol=1e-9)
        assert np.allclose(X[-1, n:], 0.0, atol=1e-9)


@pytest.mark.long(seconds=3)
@pytest.mark.parametrize("optimizer", ["proximal", "dogleg", "gn"])
def test_every_replan_optimizer_moves_the_jerk_plans_target(seed_plans, seed_scene, robot, world, optimizer):
    # Gauss-Newton's iSAM2 eliminates the jerk prior's plan graph by QR: by Cholesky it
    # found the system indeterminate at the replanner's first update
    from factorgraph_planner.planning.problem import TrajectoryProblem
    from factorgraph_planner.planning.replan import Replanner

    problem = TrajectoryProblem.from_scene(seed_scene, robot=robot, world=world.with_scene(seed_scene),
                                           prior=CA)
    replanner = Replanner(problem, initial=seed_plans[CA], optimizer=optimizer)
    target = np.asarray(seed_scene.target.position) + np.array([0.0, 0.03, 0.0])
    update = replanner.update(1.5, target=target)
    assert update.success, update.check.reasons
    assert np.linalg.norm(robot.frame_position(update.trajectory.q[-1]) - target) <= 0.01


@pytest.mark.long(seconds=4)
def test_jerk_prior_replanner_dodges_at_its_reaction_weight(seed_plans, seed_scene, robot, world):
    # a box dropped 1.4 s ahead of the moving hand: at the jerk prior's planning weight
    # (1000) the update cannot dodge it, at the reaction weight (REPLAN_SETTINGS) it does,
    # still far smoother than the constant-velocity prior's plans (thousands)
    from factorgraph_planner.evaluation.scenarios import drop_scenarios
    from factorgraph_planner.planning.problem import TrajectoryProblem
    from factorgraph_planner.planning.replan import REPLAN_SETTINGS, Replanner

    plan = seed_plans[CA]

    def fresh():
        return TrajectoryProblem.from_scene(seed_scene, robot=robot, world=world.with_scene(seed_scene),
                                            prior=CA)

    problem = fresh()
    scenarios = {s.box.name: s for s in drop_scenarios(problem, plan)}
    planning_weight = problem.family("gp_prior").weight
    reaction_weight = planning_weight * REPLAN_SETTINGS[CA].gp_scale
    box = scenarios["drop_1.5_1.4"]
    smooth = Replanner(fresh(), initial=plan, gp_scale=1.0).update(box.t_event, add_obstacles=[box.box])
    replanner = Replanner(problem, initial=plan)
    assert problem.family("gp_prior").weight == reaction_weight < planning_weight
    update = replanner.update(box.t_event, add_obstacles=[box.box])
    assert update.success and not smooth.success
    assert update.trajectory.mean_sq_jerk() < 100.0
    # a box 0.5 s ahead is too close even so: the fallbacks (the Dogleg twin on the same
    # problem, the detours) run, and none scales the weight again
    close = scenarios["drop_0.5_1.0"]
    other = fresh()
    failed = Replanner(other, initial=plan).update(close.t_event, add_obstacles=[close.box])
    assert not failed.success and other.family("gp_prior").weight == reaction_weight


def test_a_torque_limit_that_cannot_be_met_fails_naming_joint_and_torque(seed_scene):
    # 20 kg in the hand: the torso needs more than its 60 N m (5 kg needs 0.36 of a limit)
    from factorgraph_planner.planning.problem import TrajectoryProblem

    heavy = seed_scene.model_copy(update={
        "robot": seed_scene.robot.model_copy(update={"payload_kg": 20.0}),
        "planning": seed_scene.planning.model_copy(update={"prior": CA}),
    })
    plan = TrajectoryProblem.from_scene(heavy).solve(max_attempts=1)
    assert not plan.success
    reason = plan.report["reason"]
    assert "torque limit exceeded:" in reason and " N m" in reason
    assert any(j in reason for j in heavy.robot.joints)
    assert plan.report["max_torque_ratio"] > 1.0
    assert "torque_limit" in plan.report["failures"]


def test_acceleration_limit_comes_from_the_scene(seed_scene):
    from factorgraph_planner.robot.model import Robot

    spec = seed_scene.robot.model_copy(update={"acceleration_limit": 2.5})
    assert np.all(Robot.from_spec(spec).acceleration_limit == 2.5)


@pytest.mark.long(seconds=14)
def test_the_continuation_makes_a_jerk_prior_plan_verify_and_a_near_miss_escalates(monkeypatch):
    """hard_14, one attempt: from the continuation the plan verifies; at the full prior
    weight from the start the hand ends 0.9 cm from the table (a near miss: 1 cm asked, no
    contact), and then the hinges are solved once more `penalty_escalation` times heavier
    (here that does not take it out), never without a near miss or with the escalation off."""
    from factorgraph_planner.evaluation.generated_scenes import hard_scenes
    from factorgraph_planner.planning.problem import HINGE_FAMILIES, TrajectoryProblem

    scene = next(s for s in hard_scenes() if s.name == "hard_14")
    scene = scene.model_copy(update={"planning": scene.planning.model_copy(update={"prior": CA})})
    problem = TrajectoryProblem.from_scene(scene)
    scaled, real = [], problem._weights_scaled

    def recorded(names, factor):
        scaled.append((names, factor))
        return real(names, factor)

    monkeypatch.setattr(problem, "_weights_scaled", recorded)
    assert problem.solve(max_attempts=1).success
    loose = [(("gp_prior",), problem.settings.continuation), (problem.settings.continuation_without, 0.0)]
    assert scaled == loose  # the loose solve, without the kinodynamic limits; verified: no escalation

    scaled.clear()
    near = problem.solve(max_attempts=1, settings=replace(problem.settings, continuation=None))
    assert not near.success and near.report["reason"].startswith("clearance below")
    assert 0 < near.report["min_clearance_m"] < scene.planning.clearance
    assert scaled == [(HINGE_FAMILIES, problem.settings.penalty_escalation)]
    scaled.clear()
    never = replace(problem.settings, continuation=None, penalty_escalation=None)
    problem.solve(max_attempts=1, settings=never)
    assert scaled == []


def test_jerk_replanner_steps_without_the_inactive_limits_make_the_same_update(seed_plans, seed_scene, robot,
                                                                               world):
    # REPLAN_SETTINGS leave the acceleration and torque limits out of the jerk prior's
    # damped steps: where they are inactive, the update is the one with them (the same
    # steps, the same support states to rounding), and the exact check still prices both
    from factorgraph_planner.evaluation.scenarios import drop_scenarios
    from factorgraph_planner.planning.problem import TrajectoryProblem
    from factorgraph_planner.planning.replan import REPLAN_SETTINGS, Replanner

    plan = seed_plans[CA]

    def fresh():
        return TrajectoryProblem.from_scene(seed_scene, robot=robot, world=world.with_scene(seed_scene),
                                            prior=CA)

    assert set(REPLAN_SETTINGS[CA].without) == {"acceleration_limits", "torque_limits"}
    box = {s.box.name: s for s in drop_scenarios(fresh(), plan)}["drop_1.5_1.4"]
    lean = Replanner(fresh(), initial=plan).update(box.t_event, add_obstacles=[box.box])
    full = Replanner(fresh(), initial=plan, without=()).update(box.t_event, add_obstacles=[box.box])
    assert lean.success and full.success and lean.iterations == full.iterations
    np.testing.assert_allclose(lean.support_states, full.support_states, atol=1e-9)
    assert lean.check.kinodynamics.max_torque_ratio <= 1.0
    with pytest.raises(ValueError, match="without names no family"):
        Replanner(fresh(), initial=plan, without=("torque_limit",))
