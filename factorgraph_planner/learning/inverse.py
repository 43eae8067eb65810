"""Inverse planning: learn the weights theta of the behaviour features from demonstrations.

A demonstration is a trajectory of support states X* (K, 2n) in a problem (its scene). The
learnable features are the GP prior (smoothness) and the behaviour families (torso use,
hand path, preferred clearance, elbow height, and the demo prior when a problem has one);
the hard families (start, goal velocity, reach, obstacle hinge, limits, self-collision) are
constraints, never fitted: their weights stay fixed (theta_coll >> theta_i).

- Inverse KKT (Englert, Vien and Toussaint, IJRR 2017): X* optimal means the weighted sum of
  the features' gradients plus multipliers times the active constraints' gradients vanishes.
  The multipliers are free, so the constraint directions are projected out; what remains is
  a non-negative least-squares problem in theta with theta_gp = 1 as the normalization.
- Maximum entropy with a Laplace approximation (Levine and Koltun, ICML 2012): p(X | theta)
  proportional to exp(-C_theta(X)), approximated at X* by the Gaussian of the Gauss-Newton
  Hessian: log p(X*) ~ -1/2 g^T H^-1 g + 1/2 log det H (g the gradient of C_theta at X*;
  H = sum theta_i J_i^T J_i + hard part, the matrix GTSAM's linearization eliminates; its
  log-determinant from a Cholesky factor). Maximized over log theta with L-BFGS.

Both work on the free coordinates: every support state but the pinned start.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import cho_factor, cho_solve
from scipy.optimize import minimize, nnls

from factorgraph_planner.geometry.world import Failure
from factorgraph_planner.planning.problem import BEHAVIOUR_FEATURES, HARD_FAMILIES, TrajectoryProblem

LEARNABLE = ("gp_prior", *BEHAVIOUR_FEATURES, "demo_prior")
METHODS = ("kkt", "maxent")


@dataclass
class DemonstratedPlan:
    """Support states X (K, 2n) demonstrated in `problem` (whose families give the features):
    a joint-space plan, where `learning.demos.Demonstration` is a demonstrated hand path."""

    problem: TrajectoryProblem
    X: np.ndarray
    label: str = ""


@dataclass
class LearnedWeights:
    """Learned weights (theta_gp = 1 scale), how well they explain the demonstrations, what
    was left out and which features the data cannot determine."""

    weights: dict[str, float]
    method: str
    seconds: float
    used: list[str]
    excluded: dict[str, str] = field(default_factory=dict)
    undetermined: dict[str, str] = field(default_factory=dict)
    residual: float = float("nan")

    def normalized(self) -> np.ndarray:
        """The weights as a unit vector in `features` order."""
        v = np.array(list(self.weights.values()))
        return v / max(np.linalg.norm(v), 1e-300)

    @property
    def features(self) -> list[str]:
        """Feature names, in the order of `normalized()`."""
        return list(self.weights)


def dense_jacobian(family, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A family's unweighted residuals (M,) and their Jacobian (M, K * 2n) at X, without the
    rows that are zero in both (inactive hinge entries)."""
    r, J = family.evaluate(X, jacobian=True)
    g = family.groups()
    K, d = X.shape
    gi, mi = np.nonzero((r != 0) | np.any(J != 0, axis=2))
    Jd = np.zeros((len(gi), K, d))
    rows = np.arange(len(gi))
    for j in range(g.shape[1]):
        np.add.at(Jd, (rows, g[gi, j]), J[gi, mi, j * d : (j + 1) * d])
    return r[gi, mi], Jd.reshape(len(gi), K * d)


def stationary_point(
    problem: TrajectoryProblem, X: np.ndarray, iterations: int = 60, gradient_tol: float = 1e-6
) -> tuple[np.ndarray, float]:
    """Refine X to a stationary point of the problem's total cost (start state held):
    dense Levenberg-Marquardt on all families' stacked residuals. GTSAM's LM stops on the
    relative cost decrease, which leaves gradients far from zero when the weights span ten
    orders of magnitude; inverse KKT needs the gradient itself to vanish. Returns (X, the
    final gradient norm relative to the GP prior's)."""
    X = np.asarray(X, float).copy()
    d = X.shape[1]

    def stacked(Xc, jac):
        rs, Js = [], []
        for f in problem.families:
            if f.weight <= 0:
                continue
            w = np.sqrt(f.weight)
            if jac:
                r, J = dense_jacobian(f, Xc)
                Js.append(w * J[:, d:])
            else:
                r = f.evaluate(Xc, jacobian=False)[0].reshape(-1)
            rs.append(w * r)
        return np.concatenate(rs), (np.vstack(Js) if jac else None)

    lam = 1e-4
    r, J = stacked(X, True)
    cost = 0.5 * r @ r
    gp = next(f for f in problem.families if f.name == "gp_prior")
    ref = max(np.linalg.norm(gp.weight * gp.gradient(X)[1:]), 1e-12)
    for _ in range(iterations):
        g = J.T @ r
        if np.linalg.norm(g) <= gradient_tol * ref:
            break
        H = J.T @ J
        diag = np.maximum(np.diag(H), 1e-12)
        while lam < 1e12:
            step = np.linalg.solve(H + lam * np.diag(diag), -g)
            Xn = X.copy()
            Xn[1:] += step.reshape(-1, d)
            rn, _ = stacked(Xn, False)
            if 0.5 * rn @ rn < cost:
                X, lam = Xn, max(lam / 5, 1e-12)
                r, J = stacked(X, True)
                cost = 0.5 * r @ r
                break
            lam *= 5
        else:
            break
    return X, float(np.linalg.norm(J.T @ r) / ref)


@dataclass
class _Terms:
    """Per demonstration: feature gradients (D, m), GN Hessians (m, D, D), the hard part's
    gradient and Hessian at its fixed weights, the active constraint rows (c, D) and a basis
    (D, r) of the directions they leave free (the tangent space of the constraints)."""

    grads: np.ndarray
    hessians: np.ndarray
    hard_grad: np.ndarray
    hard_hessian: np.ndarray
    constraints: np.ndarray
    free: np.ndarray


def _terms(demo: DemonstratedPlan, features: list[str]) -> _Terms:
    p, X = demo.problem, np.asarray(demo.X, float)
    d = X.shape[1]
    free = slice(d, None)  # the start state is pinned
    fams = {f.name: f for f in p.families}
    grads, hessians = [], []
    for name in features:
        r, J = dense_jacobian(fams[name], X)
        J = J[:, free]
        grads.append(J.T @ r)
        hessians.append(J.T @ J)
    D = X.size - d
    hard_grad, hard_hess, rows = np.zeros(D), np.zeros((D, D)), []
    for name in HARD_FAMILIES:
        if name not in fams or name == "start_state":
            continue
        fam = fams[name]
        r, J = dense_jacobian(fam, X)
        J = J[:, free]
        hard_grad += fam.weight * J.T @ r
        hard_hess += fam.weight * J.T @ J
        active = np.ones(len(r), bool) if fam.linear or name == "reach" else np.abs(r) > 0
        rows.append(J[active])
    C = np.vstack(rows) if rows else np.zeros((0, D))
    return _Terms(np.stack(grads, axis=1), np.stack(hessians), hard_grad, hard_hess, C, _null_space(C, D))


def _null_space(C: np.ndarray, D: int) -> np.ndarray:
    """Orthonormal basis (D, r) of the directions the active constraints leave free."""
    if len(C) == 0:
        return np.eye(D)
    _, s, Vt = np.linalg.svd(C, full_matrices=True)
    rank = int(np.sum(s > s.max() * 1e-9))
    return Vt[rank:].T


def _project_out(C: np.ndarray, M: np.ndarray) -> np.ndarray:
    """M (D, k) minus its part in the row space of C (c, D)."""
    if len(C) == 0:
        return M
    U, s, _ = np.linalg.svd(C.T, full_matrices=False)
    U = U[:, s > s.max() * 1e-9]
    return M - U @ (U.T @ M)


def check_demonstration(demo: DemonstratedPlan) -> str | None:
    """Why a demonstration violates a hard constraint (exact check of its dense trajectory,
    clearance, limits, self-collision; the reach is not required), or None."""
    p = demo.problem
    traj = p.dense(np.asarray(demo.X, float))
    check = p.world.check(traj.t, traj.q, start=traj.q[0])
    hard = [f.reason for f in check.findings if f.failure is not Failure.TARGET]
    return "; ".join(hard) or None


def _features_of(demos: list[DemonstratedPlan]) -> list[str]:
    names = [{f.name for f in d.problem.families} for d in demos]
    common = set.intersection(*names)
    return [f for f in LEARNABLE if f in common]


def learn_weights(
    demos: list[DemonstratedPlan],
    method: str = "kkt",
    features: list[str] | None = None,
    progress=None,
) -> LearnedWeights:
    """Weights of the learnable features that make the demonstrations (near) optimal.

    Demonstrations that violate a hard constraint are left out (reported in `excluded`);
    features whose gradient the data cannot tell apart from the others or from the
    constraints are reported in `undetermined` (their weight is then not trustworthy)."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; one of {METHODS}")
    if not demos:
        raise ValueError("no demonstrations to learn from")
    t0 = time.perf_counter()
    excluded, used = {}, []
    for i, demo in enumerate(demos):
        label = demo.label or f"demo {i}"
        why = check_demonstration(demo)
        if why:
            excluded[label] = why
        else:
            used.append(demo)
    if not used:
        raise ValueError(f"every demonstration violates a hard constraint: {excluded}")
    features = features or _features_of(used)
    if "gp_prior" not in features:
        raise ValueError("the GP prior must be among the features: it sets the weights' scale")
    terms = []
    for k, demo in enumerate(used):
        if progress:
            progress(f"linearizing demonstration {k + 1}/{len(used)}")
        terms.append(_terms(demo, features))
    ref = features.index("gp_prior")
    # the KKT system: P (G theta) = 0 with theta_gp = 1, P removing the constraint directions
    A = np.vstack([_project_out(t.constraints, t.grads) for t in terms])
    scale = np.linalg.norm(A, axis=0)
    undetermined = _undetermined(A, features)
    if scale[ref] <= 1e-12:
        raise ValueError("the GP prior's gradient vanishes on every demonstration: nothing to learn against")
    # an inactive feature (zero projected gradient) gets weight 0 and is reported
    others = [i for i in range(len(features)) if i != ref and scale[i] > 1e-9 * scale.max()]
    if method == "kkt":
        theta_o, res = nnls(A[:, others] / scale[others], -A[:, ref])
        theta = np.zeros(len(features))
        theta[ref] = 1.0
        theta[others] = theta_o / scale[others]
        residual = res / max(np.linalg.norm(A[:, ref]), 1e-300)
    else:
        theta, residual = _maxent(terms, features, A, scale, ref, others)
    theta = theta / theta[ref]
    weights = {f: float(v) for f, v in zip(features, theta)}
    return LearnedWeights(
        weights,
        method,
        time.perf_counter() - t0,
        [d.label for d in used],
        excluded,
        undetermined,
        float(residual),
    )


def _undetermined(A: np.ndarray, features: list[str], tol: float = 0.02) -> dict[str, str]:
    """Features whose projected gradient is (nearly) zero or in the span of the others'."""
    out = {}
    norms = np.linalg.norm(A, axis=0)
    top = norms.max()
    for j, f in enumerate(features):
        if norms[j] <= 1e-9 * max(top, 1e-300):
            out[f] = "its gradient vanishes on the demonstrations (inactive feature)"
            continue
        rest = np.delete(A, j, axis=1) / np.maximum(np.delete(norms, j), 1e-300)
        a = A[:, j] / norms[j]
        if rest.shape[1]:
            coef, *_ = np.linalg.lstsq(rest, a, rcond=None)
            sin = np.linalg.norm(a - rest @ coef)
            if sin < tol:
                out[f] = f"its gradient is a combination of the others' (independence {sin:.3g})"
    return out


def _maxent(terms: list[_Terms], features, A, scale, ref, others):
    """Maximize sum_demos [-1/2 g^T H^-1 g + 1/2 log det H] over log theta (all features),
    with g and H the features' gradient and Gauss-Newton Hessian restricted to the tangent
    space of the active constraints (a Laplace approximation of p(X | theta) on the
    constraint manifold: the hard families are constraints, as in the KKT method)."""
    active = [ref, *others]  # inactive features keep weight 0
    m = len(active)
    reduced = []
    for t in terms:
        N = t.free
        # N^T H_i N for each feature as two batched matrix products (a three-operand einsum
        # without a contraction order loops over all four indices: 50 s for ten demos)
        reduced.append((N.T @ t.grads[:, active], N.T @ (t.hessians[active] @ N)))
    t0, _ = nnls(A[:, others] / scale[others], -A[:, ref])  # start from the KKT solution
    start = np.ones(m)
    start[1:] = np.maximum(t0 / scale[others], 1e-6)

    def negative_log_likelihood(log_theta):
        theta = np.exp(log_theta)
        value, grad = 0.0, np.zeros(m)
        for G, Hs in reduced:
            g = G @ theta
            H = np.einsum("i,ijk->jk", theta, Hs)
            H += 1e-10 * np.trace(H) / len(H) * np.eye(len(H))
            c = cho_factor(H)
            Hg = cho_solve(c, g)
            logdet = 2.0 * np.sum(np.log(np.diag(c[0])))  # from the Cholesky factor
            value += -0.5 * g @ Hg + 0.5 * logdet
            Hinv = cho_solve(c, np.eye(len(H)))
            for i in range(m):
                grad[i] += -G[:, i] @ Hg + 0.5 * Hg @ Hs[i] @ Hg + 0.5 * np.sum(Hinv * Hs[i])
        return -value, -grad * theta

    res = minimize(
        negative_log_likelihood,
        np.log(start),
        jac=True,
        method="L-BFGS-B",
        bounds=[(-25, 25)] * m,
        options={"maxiter": 300},
    )
    theta = np.zeros(len(features))
    theta[active] = np.exp(res.x)
    return theta, float(res.fun)
