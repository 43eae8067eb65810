"""The plan's posterior (issue 34): the Laplace approximation from GTSAM's marginals is the
closed-form Gaussian posterior on a linear-Gaussian graph, and its samples have its
covariance."""

from __future__ import annotations

import json

import numpy as np
import pytest

from factorgraph_planner.planning.problem import TrajectoryProblem
from factors import GoalConfiguration, GPPrior, StartState
from factors.gp import interpolated_parts, interpolation_operator
from tests.toy_robot import GOAL


def _information(problem: TrajectoryProblem) -> tuple[np.ndarray, np.ndarray]:
    """H = sum_f w_f A_f^T A_f and g = sum_f w_f A_f^T b_f over the problem's linear families,
    assembled here in numpy (the closed form GTSAM's elimination must match)."""
    K, d = problem.context.n_states, problem.context.state_dim
    H, g = np.zeros((K * d, K * d)), np.zeros(K * d)
    for fam in problem.families:
        A, b = fam.blocks()
        for gi, grp in enumerate(fam.groups()):
            idx = np.concatenate([np.arange(s * d, (s + 1) * d) for s in grp])
            H[np.ix_(idx, idx)] += fam.weight * A[gi].T @ A[gi]
            g[idx] += fam.weight * A[gi].T @ b[gi]
    return H, g


@pytest.mark.parametrize("prior", ["constant_velocity", "constant_acceleration"])
def test_the_posterior_of_a_linear_gaussian_graph_is_the_closed_form(toy_scene, prior):
    # the toy arm in free space: the GP prior, the start and a soft goal configuration, all
    # linear, so the Laplace approximation is the exact posterior N(H^-1 g, H^-1)
    problem = TrajectoryProblem(toy_scene, support_states=5, prior=prior)
    problem.add(GPPrior(weight=1.0))
    problem.add(StartState(problem.q_start, weight=1e4))
    problem.add(GoalConfiguration(np.asarray(GOAL), weight=1e3))
    assert all(f.linear for f in problem.families)
    plan = problem.solve(max_attempts=1)
    post = plan.posterior()
    H, g = _information(problem)
    S = np.linalg.inv(H)
    assert np.abs(post.covariance - S).max() <= 1e-9 * np.abs(S).max()
    assert np.allclose(post.mean.ravel(), np.linalg.solve(H, g), atol=1e-5)
    d = problem.context.state_dim
    assert np.allclose(post.state_covariance(2), S[2 * d : 3 * d, 2 * d : 3 * d], rtol=0, atol=1e-12)
    # samples: the covariance of an exact sampler's draws differs from S by Monte Carlo
    # noise alone, sqrt((tr S)^2 + |S|^2) / |S| / sqrt(N) relative (Frobenius): 2.6-3.2 %
    # for this 40-dimensional S at the 10,000 draws, so 40,000 are drawn and held
    # to its 3 %
    n = 40_000
    draws = post.sample(n, seed=1).reshape(n, -1)
    C = np.cov(draws.T)
    predicted = np.sqrt(np.trace(S) ** 2 + np.linalg.norm(S) ** 2) / np.linalg.norm(S) / np.sqrt(n)
    error = np.linalg.norm(C - S) / np.linalg.norm(S)
    assert predicted < 0.02 and error <= 0.03
    assert np.abs(draws.mean(axis=0) - post.mean.ravel()).max() <= 4 * np.sqrt(np.diag(S).max() / n)
    # the same seed, the same draws; dense trajectories through the GP interpolation
    assert np.array_equal(post.sample(3, seed=7), post.sample(3, seed=7))
    trajectories = plan.sample(3, seed=7)
    assert len(trajectories) == 3 and trajectories[0].q.shape == plan.trajectory.q.shape
    assert np.allclose(trajectories[0].t, plan.trajectory.t)
    with pytest.raises(ValueError):
        post.sample(0)


def test_the_seed_plans_posterior_is_a_covariance_pinned_at_the_start(seed_plan):
    # hinges active: the local approximation; the start state is held by its prior (weight
    # 1e10: a standard deviation of 1e-5) and the states after it are freer
    post = seed_plan.posterior()
    C = post.covariance
    assert np.allclose(C, C.T, atol=1e-12 * np.abs(C).max())
    assert np.linalg.eigvalsh(C).min() >= -1e-12 * np.abs(C).max()
    n = seed_plan.problem.robot.nq
    start_sd = np.sqrt(np.diag(post.state_covariance(0))[:n])
    middle_sd = np.sqrt(np.diag(post.state_covariance(len(post.times) // 2))[:n])
    assert start_sd.max() <= 2e-5 and middle_sd.min() > 10 * start_sd.max()


def test_the_dense_covariance_is_that_of_the_interpolated_samples(seed_plan):
    # q(t) is linear in the support states: the covariance through the GP interpolation is
    # exact, and 20,000 draws pushed through the same operator have it up to Monte Carlo noise
    problem = seed_plan.problem
    post = seed_plan.posterior()
    W = interpolation_operator(problem.context.times, seed_plan.trajectory.t[::60], problem.context.order)
    C = post.dense_covariance(W, problem.robot.nq)
    Q = np.array([interpolated_parts(W, X)[0] for X in post.sample(20_000, seed=2)])
    E = np.einsum("smi,smj->mij", Q - Q.mean(axis=0), Q - Q.mean(axis=0)) / len(Q)
    assert np.abs(E - C).max() <= 0.03 * np.abs(C).max()
    assert np.allclose(C[0], 0.0, atol=1e-9)  # the start is held


def test_the_hand_is_as_certain_at_the_end_as_the_reach_holds_it(seed_plan):
    # the reach prices the hand's position error at weight w = 1 / sigma^2: at the end the
    # hand's standard deviation is that sigma (0.32 mm at the default 1e7), along the way the
    # GP prior alone holds it, looser
    std = seed_plan.hand_std()
    reach = next(f for f in seed_plan.problem.families if f.name == "reach")
    assert std.shape == seed_plan.trajectory.t.shape and std[0] < 1e-4
    assert std[-1] == pytest.approx(1 / np.sqrt(reach.weight), rel=0.05)
    assert std.max() > 10 * std[-1]


def test_the_plan_command_reports_and_draws_the_posterior(tmp_path):
    from typer.testing import CliRunner

    from factorgraph_planner.cli import app
    from tests.conftest import SCENES

    res = CliRunner().invoke(app, ["plan", str(SCENES / "icub_table_uncertain.yaml"), "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    report = json.loads((tmp_path / "report.json").read_text())
    assert 0 < report["hand_std_end_m"] < report["hand_std_max_m"]
    assert report["posterior_time_s"] < report["solve_time_s"]
    assert (tmp_path / "posterior.png").stat().st_size > 20_000 and report["files"]["posterior"]


def test_a_posterior_gtsams_cholesky_calls_indeterminate_comes_from_the_svd(toy_scene):
    # the jerk prior over 29 support states of a 3 s reach (dt 0.11 s, Q(dt)^-1 ~ dt^-5):
    # GTSAM's Cholesky elimination stops on a pivot it calls indeterminate, though the graph
    # holds every direction; the SVD of the whitened Jacobian inverts it
    import gtsam

    from factorgraph_planner.planning.posterior import key_ordering, linearization_point

    problem = TrajectoryProblem.from_scene(toy_scene, support_states=29, prior="constant_acceleration")
    plan = problem.solve(optimizer="dogleg", max_attempts=1)
    graph, values = linearization_point(problem.families, problem.keys, plan.support_states)
    with pytest.raises(RuntimeError, match="Indeterminate"):
        gtsam.Marginals(graph, values)
    post = plan.posterior()
    S = post.covariance
    assert np.isfinite(S).all() and np.allclose(S, S.T, rtol=0, atol=1e-12 * np.abs(S).max())
    assert np.linalg.eigvalsh(S).min() > 0
    # S is the inverse of the Gauss-Newton information at X
    A, _ = graph.linearize(values).jacobian(key_ordering(problem.keys))
    H = A.T @ A
    assert np.abs(S @ H - np.eye(len(H))).max() < 1e-5
    d = problem.context.state_dim
    assert np.sqrt(np.diag(S)[:d]).max() < 1e-3  # the start state is held by its prior


def test_the_svd_covariance_is_gtsams_where_gtsam_eliminates(toy_scene):
    from factorgraph_planner.planning.posterior import _covariance_by_svd, linearization_point

    problem = TrajectoryProblem(toy_scene, support_states=5, prior="constant_acceleration")
    problem.add(GPPrior(weight=1.0))
    problem.add(StartState(problem.q_start, weight=1e4))
    problem.add(GoalConfiguration(np.asarray(GOAL), weight=1e3))
    X = problem.solve(max_attempts=1).support_states
    graph, values = linearization_point(problem.families, problem.keys, X)
    S = np.linalg.inv(_information(problem)[0])
    C = _covariance_by_svd(graph, values, problem.keys, X.shape[1])
    assert np.abs(C - S).max() <= 1e-9 * np.abs(S).max()
    # a graph that leaves a state free has no covariance: refused, not made finite
    free = TrajectoryProblem(toy_scene, support_states=5, prior="constant_acceleration")
    free.add(GPPrior(weight=1.0))
    graph, _ = linearization_point(free.families, free.keys, X)
    with pytest.raises(RuntimeError, match="free"):
        _covariance_by_svd(graph, values, free.keys, X.shape[1])

