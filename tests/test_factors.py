"""Every family's Jacobian against numerical differentiation; costs against GTSAM."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from factors import StateResidual, build_graph
from factors.gp import interpolate, interpolation, prior_whitener, process_covariance, transition
from tests.conftest import four_state_problem
from tests.jacobians import assert_family_jacobian


def _noisy_line(p):
    """A straight line through the obstacles (hinges active) with some velocity noise."""
    q_goal, _ = p.goal_configuration()
    X = p.straight_line(q_goal)
    X[1:, p.robot.nq :] += np.random.default_rng(0).normal(scale=0.3, size=X[1:, p.robot.nq :].shape)
    return X


@pytest.fixture(scope="module")
def small_problem(seed_scene, robot, world):
    """The seed scene on the iCub, four support states."""
    return four_state_problem(seed_scene, robot=robot, world=world)


@pytest.fixture(scope="module")
def states(small_problem):
    """A straight line through the table (hinges active) with some velocity noise."""
    return _noisy_line(small_problem)


@pytest.fixture(scope="module")
def toy_problem(toy_scene):
    """The toy arm's scene (a box on its straight path), four support states."""
    return four_state_problem(toy_scene)


@pytest.fixture(scope="module")
def toy_states(toy_problem):
    """A straight line through the toy's box with some velocity noise."""
    return _noisy_line(toy_problem)


FAMILIES = ["gp_prior", "start_state", "goal_velocity", "reach", "obstacle", "self_collision", "joint_limits",
            "velocity_limits", "torso_velocity", "hand_path", "preferred_clearance", "elbow_height"]


# every family on the toy arm, and on the iCub, whose kinematics and geometry are the real ones
@pytest.mark.parametrize("arm", ["toy", "icub"])
@pytest.mark.parametrize("name", FAMILIES)
def test_jacobian_matches_numerical(request, arm, name):
    p, X = (request.getfixturevalue(f) for f in
            (("toy_problem", "toy_states") if arm == "toy" else ("small_problem", "states")))
    fam = p.family(name)
    if name == "joint_limits":
        X = X.copy()
        j = min(6, p.robot.nq - 1)
        X[2, j] = p.robot.upper[j] + 0.05
    r, _ = assert_family_jacobian(fam, X, atol=1e-5, relative=True)
    if name in ("obstacle", "reach", "joint_limits"):
        assert np.abs(r).max() > 0  # the test point exercises the residual


def test_obstacle_hinge_is_active_for_a_line_through_the_table(small_problem, states):
    assert small_problem.family("obstacle").cost(states) > 0


def test_reach_with_approach_axis(small_problem, states):
    from factors import Reach, TrajectoryContext

    kin = small_problem.kinematics
    jid, pt = kin.frame_point("l_hand")
    fam = Reach(
        kin,
        jid,
        pt,
        small_problem.target,
        approach_axis=[0, 0, 1],
        approach_direction=[0, 0, -1],
        frame_rotation=lambda Q: kin.frame_rotation_jacobian(Q, "l_hand"),
    )
    ctx = small_problem.context
    fam.bind(TrajectoryContext(ctx.times, ctx.n_joints, ctx.qc, ctx.interp_per_interval, order=ctx.order))
    r, _ = assert_family_jacobian(fam, states)
    assert r.shape == (1, 6)


def test_reach_with_a_closing_axis_takes_either_sense(small_problem, states):
    from factors import Reach, TrajectoryContext

    kin = small_problem.kinematics
    jid, pt = kin.frame_point("l_hand")
    ctx = small_problem.context
    q = states[-1:, : ctx.n_joints]
    R = kin.frame_rotation_jacobian(q, "l_hand")[0][0]
    rows = {}
    for sense in (1.0, -1.0, None):
        closing = R @ [1.0, 0, 0] * sense if sense else np.array([0.0, 0.0, 1.0])
        fam = Reach(kin, jid, pt, small_problem.target, approach_axis=[0, -1, 0],
                    approach_direction=R @ [0, -1.0, 0], closing_axis=[1, 0, 0], closing_direction=closing,
                    frame_rotation=lambda Q: kin.frame_rotation_jacobian(Q, "l_hand"))
        fam.bind(TrajectoryContext(ctx.times, ctx.n_joints, ctx.qc, ctx.interp_per_interval, order=ctx.order))
        r, _ = assert_family_jacobian(fam, states)
        assert r.shape == (1, 9)
        rows[sense] = r[0, 6:]
    # the final hand's own x axis, in either sense, leaves no closing residual; another does
    assert np.abs(rows[1.0]).max() < 1e-12 and np.abs(rows[-1.0]).max() < 1e-12
    assert np.abs(rows[None]).max() > 1e-3


def test_gradient_is_the_derivative_of_cost(small_problem, states):
    fam = small_problem.family("obstacle")
    g = fam.gradient(states)
    eps = 1e-6
    for k, s in [(1, 3), (2, 0), (2, 7)]:
        Xp, Xm = states.copy(), states.copy()
        Xp[k, s] += eps
        Xm[k, s] -= eps
        assert g[k, s] == pytest.approx((fam.cost(Xp) - fam.cost(Xm)) / (2 * eps), rel=1e-4, abs=1e-6)


def test_gtsam_graph_error_equals_family_costs(small_problem, states):
    graph, ev = build_graph(small_problem.families, small_problem.keys, states)
    values = gtsam.Values()
    for k, x in zip(small_problem.keys, states):
        values.insert(k, x)
    assert graph.error(values) == pytest.approx(small_problem.total_cost(states), rel=1e-9)
    # one vectorized pass served every Python factor of that evaluation
    passes = ev.passes
    graph.error(values)
    assert ev.passes == passes
    graph.linearize(values)
    assert ev.passes == passes + 1


def test_row_jacobians_hold_every_nonzero_row(small_problem, states):
    # the fused factors read only these rows, so a row left out would be a silent error
    for fam in small_problem.families:
        if fam.linear or fam.weight == 0:
            continue
        r, J = fam.evaluate(states, jacobian=True)
        r_rows, rows = fam.evaluate_rows(states, jacobian=True)
        assert np.array_equal(r, r_rows), fam.name
        assert np.array_equal(rows.dense(J.shape), J), fam.name
        kept = set(zip(rows.g_idx.tolist(), rows.m_idx.tolist()))
        for g in range(len(r)):
            nonzero = np.flatnonzero((r[g] != 0) | np.any(J[g] != 0, axis=1))
            assert {(g, int(m)) for m in nonzero} <= kept, fam.name


@pytest.fixture(scope="module")
def plain_problem(seed_scene, robot, world):
    from factorgraph_planner.planning.problem import TrajectoryProblem

    return TrajectoryProblem.from_scene(
        seed_scene, robot=robot, world=world, support_states=4, interp_per_interval=4
    )


def _rows_per_interval(evaluator) -> np.ndarray:
    lay = evaluator.layout
    pairs = zip(evaluator.results, lay.bucket)
    return sum(np.bincount(b[rows.g_idx], minlength=lay.n_intervals) for (_, rows), b in pairs)


# the fused factor hands over an interval's rows as they are when they fit in 2 * 2n + 1,
# else the triangular factor of their QR: through the table every interval needs the QR;
# the plain problem's straight line halfway to the goal has intervals of both kinds (the
# whole way, with the right arm held at its elbow stop, every interval has too many rows);
# held still, none needs it
@pytest.mark.parametrize("case", ["through_table", "plain_line", "plain_still"])
def test_fused_factors_linearize_to_the_families_gauss_newton_system(
    small_problem, plain_problem, states, case
):
    if case == "through_table":
        p, X = small_problem, states
    else:
        p = plain_problem
        q_start = np.asarray(p.scene.robot.start, float)
        q_end = 0.5 * (q_start + p.goal_configuration()[0]) if case == "plain_line" else q_start
        X = p.straight_line(q_end)
    graph, ev = build_graph(p.families, p.keys, X)
    values = gtsam.Values()
    for k, x in zip(p.keys, X):
        values.insert(k, x)
    linear = graph.linearize(values)
    H, eta = linear.hessian(gtsam.Ordering(p.keys))
    fits = _rows_per_interval(ev) <= 4 * p.robot.nq + 1
    assert {"through_table": not fits.any(), "plain_line": 0 < fits.sum() < len(fits),
            "plain_still": fits.all()}[case]
    d = X.shape[1]
    H_ref = np.zeros((len(p.keys) * d,) * 2)
    g_ref = np.zeros(len(p.keys) * d)
    for fam in p.families:
        r, J = fam.evaluate(X, jacobian=True)
        for grp, rg, Jg in zip(fam.groups(), r, J):
            cols = np.concatenate([np.arange(s * d, (s + 1) * d) for s in grp])
            H_ref[np.ix_(cols, cols)] += fam.weight * Jg.T @ Jg
            g_ref[cols] += fam.weight * Jg.T @ rg
    scale = np.abs(H_ref).max()
    assert np.allclose(H, H_ref, atol=1e-9 * scale, rtol=1e-6)
    assert np.allclose(-np.ravel(eta), g_ref, atol=1e-9 * np.abs(g_ref).max(), rtol=1e-6)
    # and the residual: the linearized rows at zero step cost what the families do
    zero = gtsam.VectorValues()
    for k in p.keys:
        zero.insert(k, np.zeros(d))
    assert linear.error(zero) == pytest.approx(p.total_cost(X), rel=1e-9)


def test_linearized_factors_are_the_fused_factors_gauss_newton_models(small_problem, states):
    # the replanner's steps hand iSAM2 these linear factors instead of the Python ones: at
    # their point they hold exactly the fused factors' Gauss-Newton system (in information
    # form), and elsewhere they keep the model of that point (g moves by -G dx), one pass
    # for all intervals
    from factors.graph import GraphBuilder

    p, X = small_problem, states
    d = X.shape[1]
    builder = GraphBuilder(p.families, p.keys, X)
    intervals = sorted(builder.buckets)
    passes = builder.evaluator.passes
    models = builder.linearized_factors(X, intervals)
    assert builder.evaluator.passes == passes + 1
    builder.linearized_factors(X, intervals[:2])  # the same point: the cached pass
    assert builder.evaluator.passes == passes + 1
    X_ulp = X.copy()  # one state one ulp away is another point: a new pass
    X_ulp[len(X) // 2, 0] = np.nextafter(X_ulp[len(X) // 2, 0], np.inf)
    builder.linearized_factors(X_ulp, intervals[:2])
    assert builder.evaluator.passes == passes + 2
    values, moved = gtsam.Values(), gtsam.Values()
    dX = 1e-3 * np.random.default_rng(3).standard_normal(X.shape)
    for k, x, dx in zip(p.keys, X, dX):
        values.insert(k, x)
        moved.insert(k, x + dx)

    def system(factor):  # the augmented information [G g; g^T f] of [J r]
        return factor.augmentedInformation()

    for i, model in zip(intervals, models):
        ref = builder.interval_factor(i).linearize(values)
        H_ref = system(ref)
        H = system(model.linearize(values))
        scale = np.abs(H_ref).max()
        assert np.allclose(H, H_ref, atol=1e-12 * scale, rtol=1e-10)
        # its error at the point is the fused factor's: 0.5 ||r||^2 = 0.5 f
        assert 0.5 * H[-1, -1] == pytest.approx(builder.interval_factor(i).error(values), rel=1e-10)
        step = np.concatenate([dX[i], dX[i + 1]])
        H2 = system(model.linearize(moved))
        G, g = H_ref[:-1, :-1], H_ref[:-1, -1]
        assert np.allclose(H2[:-1, :-1], G, atol=1e-12 * scale, rtol=1e-10)
        assert np.allclose(H2[:-1, -1], g - G @ step, atol=1e-10 * scale)
    # damping M_i adds 0.5 dx^T M_i dx centred at X (a proximal term): G grows by M_i, g and
    # f stay
    M = np.random.default_rng(4).standard_normal((len(p.keys) - 1, 3, 2 * d))
    M = np.einsum("imk,iml->ikl", M, M)
    for i, model in zip(intervals, builder.linearized_factors(X, intervals, M)):
        H_ref = system(builder.interval_factor(i).linearize(values))
        H = system(model.linearize(values))
        scale = np.abs(H_ref).max()
        assert np.allclose(H[:-1, :-1], H_ref[:-1, :-1] + M[i], atol=1e-12 * scale, rtol=1e-10)
        assert np.allclose(H[:, -1], H_ref[:, -1], atol=1e-12 * scale, rtol=1e-10)
    # intervals that are not a run of consecutive ones get their own models too, and an
    # interval without nonlinear groups a zero model (which carries the damping alone)
    some = intervals[::2]
    for i, model in zip(some, builder.linearized_factors(X, some)):
        H, H_ref = (system(f.linearize(values)) for f in (model, builder.interval_factor(i)))
        assert np.allclose(H, H_ref, atol=1e-12 * np.abs(H_ref).max(), rtol=1e-10)
    reach_only = GraphBuilder([p.family("reach")], p.keys, X)  # a unary group in the last interval
    assert reach_only.buckets == {len(p.keys) - 2}
    (model,) = reach_only.linearized_factors(X, [0], M)
    H = system(model.linearize(values))
    assert np.array_equal(H[:-1, :-1], M[0]) and not H[:, -1].any()


def test_custom_family_numeric_and_analytic_jacobians(small_problem, states):
    from factors import TrajectoryContext

    ctx = small_problem.context
    n = ctx.n_joints

    def fn(X):
        return np.stack([np.sin(X[:, 0]) * X[:, n], X[:, 1] ** 2], axis=1)

    def jac(X):
        J = np.zeros((len(X), 2, ctx.state_dim))
        J[:, 0, 0] = np.cos(X[:, 0]) * X[:, n]
        J[:, 0, n] = np.sin(X[:, 0])
        J[:, 1, 1] = 2 * X[:, 1]
        return J

    numeric = StateResidual("mine", fn, weight=2.0)
    analytic = StateResidual("mine2", fn, weight=2.0, jac=jac, states=[-1])
    for fam in (numeric, analytic):
        fam.bind(TrajectoryContext(ctx.times, n, ctx.qc, order=ctx.order))
        assert_family_jacobian(fam, states)
    assert analytic.groups().tolist() == [[ctx.n_states - 1]]


def test_gp_interpolation_properties():
    n, dt = 3, 0.5
    qc = np.ones(n)
    W = prior_whitener(dt, qc)
    assert np.allclose(W.T @ W, np.linalg.inv(process_covariance(dt, qc)))
    lam, psi = interpolation(0.0, dt, qc)
    assert np.allclose(lam, np.eye(2 * n)) and np.allclose(psi, 0)
    # a constant-velocity motion is interpolated exactly
    x0 = np.array([0.1, -0.2, 0.3, 1.0, 0.5, -0.4])
    x1 = transition(dt, n) @ x0
    times = np.array([0.0, dt])
    t = np.linspace(0, dt, 7)
    S = interpolate(times, np.stack([x0, x1]), t, qc)
    assert np.allclose(S[:, :n], x0[:n] + t[:, None] * x0[n:])
    assert np.allclose(S[:, n:], x0[n:])
    # inside an interval the blocks are the definition's Psi = Q(tau) Phi(dt - tau)^T Q(dt)^-1,
    # Lambda = Phi(tau) - Psi Phi(dt) (written out element by element in gp.py)
    tau, qc2 = 0.2, np.array([0.5, 2.0, 3.0])
    Q_dt_inv = np.linalg.inv(process_covariance(dt, qc2))
    Psi = process_covariance(tau, qc2) @ transition(dt - tau, n).T @ Q_dt_inv
    lam, psi = interpolation(tau, dt, qc2)
    assert np.allclose(psi, Psi) and np.allclose(lam, transition(tau, n) - Psi @ transition(dt, n))


def test_interpolation_operator_is_the_gp_mean(rng):
    # one matrix per time grid (the replanner's dense output): at any time, also outside the
    # support times (clipped), the definition's Lambda x_i + Psi x_{i+1} of the interval
    from factors.gp import apply_interpolation, interpolation_operator

    n, qc = 3, np.array([0.5, 2.0, 3.0])
    times = np.array([0.0, 0.4, 1.0, 1.5])
    X = rng.standard_normal((len(times), 2 * n))
    t = np.concatenate([[-0.2, 0.0, 0.4, 1.5, 2.0], rng.uniform(0.0, 1.5, 20)])
    S = apply_interpolation(interpolation_operator(times, t), X)
    for tk, sk in zip(t, S):
        tc = min(max(tk, times[0]), times[-1])
        i = min(int(np.searchsorted(times, tc, side="right")) - 1, len(times) - 2)
        lam, psi = interpolation(tc - times[i], times[i + 1] - times[i], qc)
        assert np.allclose(sk, lam @ X[i] + psi @ X[i + 1], atol=1e-12)


def test_invalidated_families_alone_are_evaluated_again(small_problem, states):
    # a new obstacle changes one family's data: the cached pass at the same states keeps the
    # others' rows and evaluates only that family again, to the rows of a fresh pass
    from factors.graph import GraphBuilder

    p, X = small_problem, states
    builder = GraphBuilder(p.families, p.keys, X)
    ev = builder.evaluator
    ev.evaluate(X, jacobian=True)  # a pass with rows, as the fused factors' at the plan
    G_before = ev.information_at(X)[0].copy()
    passes = ev.passes
    fam = p.family("obstacle")
    kept = [r for f, r in zip(ev.families, ev.results) if f is not fam]
    eps = fam.epsilon
    try:
        fam.epsilon = eps + 0.05  # the data change: a wider margin, more active spheres
        ev.invalidate([fam])
        model = ev.information_at(X)
        assert ev.passes == passes  # no full pass
        assert all(a is b for a, b in zip(kept, [r for f, r in zip(ev.families, ev.results) if f is not fam]))
        fresh = GraphBuilder(p.families, p.keys, X).evaluator.information_at(X)
        assert all(np.array_equal(a, b) for a, b in zip(model, fresh))
        assert not np.allclose(model[0], G_before)  # the stale rows would have been wrong
    finally:
        fam.epsilon = eps


def test_interval_families_add_the_information_of_their_rows(small_problem, states):
    # an information pass lets the interval families add their models in one compiled call
    # (no (G, E) residuals, no RowJacobian): exactly what their rows give, from any interval
    from factors.graph import GraphBuilder
    from factors.interval import IntervalFamily

    p, X = small_problem, states
    ev = GraphBuilder(p.families, p.keys, X).evaluator
    lay, d = ev.layout, X.shape[1]
    fams = [(i, f) for i, f in enumerate(ev.families) if isinstance(f, IntervalFamily)]
    assert {f.name for _, f in fams} >= {"obstacle", "self_collision", "joint_limits"}
    had_rows = False
    for first in (0, 1):
        for i, fam in fams:
            H = np.zeros((lay.n_intervals, 2 * d + 1, 2 * d + 1))
            fam.add_information(H, X, first, lay.scale[i])
            results = [None] * len(ev.families)
            results[i] = fam.evaluate_rows(X, True, first)
            G, g, f = lay.information(results, lambda *_: None)
            assert H.any() or not len(results[i][1].g_idx)
            had_rows |= bool(len(results[i][1].g_idx))
            assert np.array_equal(H[:, :-1, :-1], G) and np.array_equal(-H[:, :-1, -1], g)
            assert np.array_equal(H[:, -1, -1], f)
            assert not H[:first].any()  # the earlier intervals' rows are left out
    assert had_rows


def test_a_pass_from_a_later_interval_is_read_only_for_those_intervals(small_problem, states):
    # an update's steps need the intervals it leaves free: a pass from interval `first` on
    # gives their rows exactly; the fused factors, which may need any interval, do not read
    # such a pass but make a full one
    from factors.graph import GraphBuilder

    p, X = small_problem, states
    full_builder = GraphBuilder(p.families, p.keys, X)
    full = full_builder.evaluator.information_at(X)
    builder = GraphBuilder(p.families, p.keys, X)
    ev = builder.evaluator
    first = 1
    model = ev.information_at(X, first)
    for a, a_full in zip(model, full):
        assert len(a) == len(a_full) - first and np.array_equal(a, a_full[first:])
    values = gtsam.Values()
    for k, x in zip(p.keys, X):
        values.insert(k, x)
    passes = ev.passes
    A, b = builder.interval_factor(0).linearize(values).jacobian()
    assert ev.passes == passes + 1
    A_full, b_full = full_builder.interval_factor(0).linearize(values).jacobian()
    assert np.array_equal(A, A_full) and np.array_equal(b, b_full)


def test_sphere_pair_prefilter_keeps_every_penetrating_pair(small_problem, rng):
    """The group and run tests of `sphere_pairs` only skip pairs whose hinge is zero: the
    terms equal a brute-force pass over all pairs (margins raised so that many are active)."""
    from factors.self_collision import SelfCollision
    from factors.sphere_pairs import PlacedSpheres, penetrating_pairs

    fam = small_problem.family("self_collision")
    eps = np.full(len(fam.pairs), 0.04)
    wide = SelfCollision(fam.kin, fam.sphere_joints, fam.sphere_centres, fam.sphere_radii, fam.pairs, eps)
    robot = small_problem.robot
    Q = rng.uniform(robot.lower, robot.upper, size=(12, robot.nq))
    c = wide.kin.point_positions(Q, wide.sphere_joints, wide.sphere_centres)
    spheres = PlacedSpheres.moving(wide.sphere_joints, wide.sphere_centres)
    groups = PlacedSpheres.moving(wide.group_joint, wide.group_centre)
    p_idx, k_idx, h, u = penetrating_pairs(wide.kin.joint_frames(Q), spheres, groups, wide.runs,
                                           capacity=8)  # also exercises the regrowth
    a, b = fam.pairs[:, 0], fam.pairs[:, 1]
    dist = np.linalg.norm(c[:, a] - c[:, b], axis=2)
    brute = eps + fam.sphere_radii[a] + fam.sphere_radii[b] - dist
    bp, bk = np.nonzero(brute > 0)
    assert len(bp) > 100
    assert sorted(zip(p_idx.tolist(), k_idx.tolist())) == sorted(zip(bp.tolist(), bk.tolist()))
    order = np.lexsort((k_idx, p_idx))
    assert np.allclose(h[order], brute[bp, bk])
    diff = c[p_idx, a[k_idx]] - c[p_idx, b[k_idx]]
    assert np.allclose(u, diff / np.linalg.norm(diff, axis=1, keepdims=True))


def test_self_collision_places_the_fixed_spheres_once(small_problem, rng):
    """Spheres no planned joint moves keep their root-frame centres (`fixed_to_root`), so the
    family places them once; its residuals and Jacobian rows are those of the same family
    placing every sphere at every pass, at any states and any number of points."""
    from factors.self_collision import SelfCollision

    fam = small_problem.family("self_collision")
    kin, robot = fam.kin, small_problem.robot
    fixed = kin.fixed_to_root(fam.sphere_joints)
    assert 0 < fam.n_moving < len(fixed) and not fixed[: fam.n_moving].any() and fixed[fam.n_moving :].all()
    Q = rng.uniform(robot.lower, robot.upper, size=(2, robot.nq))
    c = kin.point_positions(Q, fam.sphere_joints, fam.sphere_centres)
    assert np.allclose(c[0, fixed], c[1, fixed]) and not np.allclose(c[0, ~fixed], c[1, ~fixed])
    eps = np.full(len(fam.pairs), 0.04)  # many active pairs
    args = (kin, fam.sphere_joints, fam.sphere_centres, fam.sphere_radii, fam.pairs, eps)
    once, every = SelfCollision(*args, fixed=fixed), SelfCollision(*args)
    assert once.n_moving == fam.n_moving and every.n_moving == len(fixed)
    for f in (once, every):
        f.bind(small_problem.context)
    K, d = small_problem.context.n_states, small_problem.context.state_dim
    for n_points in (2, 3, 4):
        q = rng.uniform(robot.lower, robot.upper, size=(K, robot.nq))
        X = np.hstack([q, rng.normal(0, 0.3, (K, d // 2))])
        (r1, rows1), (r2, rows2) = once.evaluate_rows(X, True), every.evaluate_rows(X, True)
        assert np.count_nonzero(r1) > 10
        assert np.array_equal(r1, r2) and np.array_equal(rows1.g_idx, rows2.g_idx)
        assert np.allclose(rows1.rows, rows2.rows, atol=1e-12)
        S = X[:n_points]  # another number of points
        for a, b in zip(once.hinge_terms(S, True), every.hinge_terms(S, True)):
            assert np.allclose(a, b, atol=1e-12)


def test_obstacle_prefilter_keeps_every_active_sphere(small_problem, rng):
    """The link and sub-group bounding tests only skip spheres whose hinge is zero: the
    active terms equal those of every sphere at every point (a wide margin, many active)."""
    from factors.obstacle import ObstacleClearance, split_groups

    fam = small_problem.family("obstacle")
    assert len(fam.sub_joint) > len(fam.group_joint)  # sub-groups of at most 4 spheres
    assert np.bincount(split_groups(fam.sphere_centres, fam.group_of)).max() <= 4
    wide = ObstacleClearance(fam.kin, fam.field, fam.sphere_joints, fam.sphere_centres, fam.sphere_radii,
                             epsilon=0.15, sphere_groups=fam.group_of)
    wide.bind(small_problem.context)
    robot = small_problem.robot
    Q = rng.uniform(robot.lower, robot.upper, size=(12, robot.nq))
    S = np.hstack([Q, np.zeros_like(Q)])
    p_idx, s_idx, h, _, _ = wide.hinge_terms(S, False)
    c = wide.kin.point_positions(Q, wide.sphere_joints, wide.sphere_centres)
    brute = 0.15 + wide.sphere_radii[None] - wide._distance(c.reshape(-1, 3)).reshape(c.shape[:2])
    bp, bs = np.nonzero(brute > 0)
    assert 100 < len(bp) < brute.size
    assert sorted(zip(p_idx.tolist(), s_idx.tolist())) == sorted(zip(bp.tolist(), bs.tolist()))
    order = np.lexsort((s_idx, p_idx))
    assert np.allclose(h[order], brute[bp, bs])


def test_a_remembered_function_computes_once_per_value():
    from factors.arrays import remembered

    calls = []

    @remembered(maxsize=2)
    def total(a, scale):
        calls.append(1)
        return a.sum() * scale

    a = np.arange(5.0)
    assert total(a, 2) == total(a.copy(), 2) == 20.0 and len(calls) == 1  # the same values: once
    assert total(a.astype(np.float32), 2) == 20.0 and len(calls) == 2  # another dtype is another value
    assert total(a, 3) == 30.0 and len(calls) == 3
    total(a, 2)  # evicted by the last two (at most two kept)
    assert len(calls) == 4
    assert total(a, scale=2) == 20.0 and len(calls) == 5  # by name: another call, then kept too
    assert total(a, scale=2) == 20.0 and len(calls) == 5


def test_problems_of_one_robot_share_their_sphere_trees_and_pair_runs(small_problem):
    from factors.obstacle import ObstacleClearance
    from factors.self_collision import SelfCollision

    fam = small_problem.family("obstacle")

    def obstacle(centres):
        return ObstacleClearance(fam.kin, fam.field, fam.sphere_joints.copy(), centres.copy(),
                                 fam.sphere_radii.copy(), sphere_groups=fam.group_of.copy())

    first, again = obstacle(fam.sphere_centres), obstacle(fam.sphere_centres)
    assert again.tree is first.tree  # built once for these spheres
    assert np.array_equal(first.tree.group_radius, fam.tree.group_radius)
    moved = fam.sphere_centres.copy()
    moved[0, 0] += 0.01
    other = obstacle(moved)
    assert other.tree is not first.tree and other.tree.sphere_centre[0, 0] == moved[0, 0]
    sc = small_problem.family("self_collision")
    pair_runs = [SelfCollision(sc.kin, sc.sphere_joints, sc.sphere_centres, sc.sphere_radii, sc.pairs,
                               sc.epsilon).runs for _ in range(2)]
    assert pair_runs[0] is pair_runs[1]


def test_compiled_limit_terms_are_those_of_the_dense_hinge(small_problem, rng):
    """The limit families' compiled `hinge_terms` give the nonzero entries of their dense
    `hinge` (the same terms, values and dh/dS, in the same order), inside and past the
    limits of positions and speeds alike."""
    from factors.interval import IntervalFamily

    p = small_problem
    n = p.context.n_joints
    lo, hi = p.robot.lower, p.robot.upper
    for name in ("joint_limits", "velocity_limits"):
        fam = p.family(name)
        q = rng.uniform(lo - 0.2, hi + 0.2, size=(40, n))
        S = np.concatenate([q, rng.normal(scale=2.0, size=(40, p.context.state_dim - n))], axis=1)
        for jacobian in (True, False):
            dense = IntervalFamily.hinge_terms(fam, S, jacobian)
            compiled = fam.hinge_terms(S, jacobian)
            assert len(dense[0]) > 20
            for a, b in zip(dense, compiled):
                assert (a is None and b is None) if a is None or b is None else np.array_equal(a, b)


def test_compiled_tree_search_gives_the_level_by_level_terms(small_problem, rng):
    """The field's compiled search of the sphere tree (`tree_hinges`, one pass from the
    joint frames) finds the same terms, in the same order, with the same values and
    Jacobian rows as testing the tree level by level; a union of two fields has no compiled
    search and takes the level-by-level path (the same primitives split in two: the same
    terms)."""
    from factorgraph_planner.geometry.distance_field import FieldUnion, Primitive, PrimitiveField
    from factors.obstacle import ObstacleClearance

    fam = small_problem.family("obstacle")
    primitives = list(fam.field.fields[0].primitives) + [  # the table, a box, a ball, a can
        Primitive.from_pose("box", "box", (-0.25, -0.2, 0.15), (0.3, 0.0, 0.5), (0.04, 0.05, 0.06)),
        Primitive.from_pose("ball", "sphere", (-0.3, -0.1, 0.3), (0, 0, 0), (0.05,) * 3),
        Primitive.from_pose("can", "cylinder", (-0.2, -0.3, 0.25), (0.2, 0.1, 0.0), (0.04, 0.04, 0.08)),
    ]
    one = PrimitiveField(primitives)
    split = FieldUnion([PrimitiveField(primitives[:1]), PrimitiveField(primitives[1:])])
    assert split.tree_hinges(*fam.kin.joint_frames(np.zeros((1, fam.kin.n_joints))), fam.tree, 0.1) is None
    made = []
    for field in (one, split):
        wide = ObstacleClearance(fam.kin, field, fam.sphere_joints, fam.sphere_centres, fam.sphere_radii,
                                 epsilon=0.12, sphere_groups=fam.group_of)
        wide.bind(small_problem.context)
        made.append(wide)
    robot = small_problem.robot
    Q = rng.uniform(robot.lower, robot.upper, size=(40, robot.nq))
    S = np.hstack([Q, rng.normal(0, 0.3, Q.shape)])
    compiled = made[0].hinge_terms(S, True)
    assert 200 < len(compiled[0])
    assert made[0]._active_spheres(Q)[0].size == len(compiled[0])
    for a, b in zip(compiled[:4], made[1].hinge_terms(S, True)[:4]):
        assert np.array_equal(a, b)


def test_a_custom_residual_says_what_is_wrong_with_its_states_or_shapes(toy_problem, toy_states):
    from factors import TrajectoryContext

    ctx = toy_problem.context
    n, K = ctx.n_joints, ctx.n_states
    bound = TrajectoryContext(ctx.times, n, ctx.qc, order=ctx.order)
    far = StateResidual("far", lambda X: X[:, :1], states=[K + 5])
    far.bind(bound)
    with pytest.raises(ValueError, match=rf"states \[{K + 5}\] outside the {K} support states"):
        far.groups()
    flipped = StateResidual("flipped", lambda X: X[:, :2].T)  # (2, K): transposed
    flipped.bind(bound)
    with pytest.raises(ValueError, match=r"fn returned shape \(2, 4\) for 4 states"):
        flipped.evaluate(toy_states)


def test_a_residual_returning_nan_is_named_not_taken_for_a_collision(toy_scene):
    # the optimizer cannot follow NaN residuals: the plan stays where it started, and the
    # report says why first (the family, non-finite) before what the check found there
    from factorgraph_planner.geometry.world import Failure
    from factorgraph_planner.planning.problem import TrajectoryProblem
    from factorgraph_planner.planning.report import PlanStatus

    problem = TrajectoryProblem.from_scene(toy_scene)
    problem.add(StateResidual("broken", lambda X: np.full((len(X), 1), np.nan)))
    result = problem.solve()
    assert not result.success and result.check.failures[0] is Failure.NON_FINITE
    assert result.report.status == PlanStatus.FAILED
    assert result.report["reason"].startswith("the family broken gave NaN or infinite residuals")
