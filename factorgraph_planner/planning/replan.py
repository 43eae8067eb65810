"""Incremental replanning with iSAM2: the world changes mid-reach, the plan follows.

The plan's graph lives in a `gtsam.ISAM2`. An update takes the current time and the
measured state (the support states before its interval become fixed, the measured state is
held at that time), new obstacles or a moved target; it swaps the affected interval
factors, adds the fixing factors and lets iSAM2 re-eliminate only what they touch (the
Dogleg and Gauss-Newton variants also relinearize there), in damped Gauss-Newton steps
(proximal terms centred on each new estimate, the damping partly in the GP prior's metric,
checked after each step from the 3rd on). In those steps the replanner hands iSAM2 the
free intervals' Gauss-Newton models at the current estimate in information form, the
proximal terms added to them (one evaluation pass of the free intervals only,
`GraphBuilder.linearized_factors`): quadratic models, so iSAM2 never relinearizes them,
calls no Python and re-eliminates the part of its Bayes tree from the first free state on.
A new obstacle or target invalidates only the families it changes: the first update's pass
at the plan (cached when the replanner was built) evaluates only those again. Each update
returns the dense trajectory from the current time on, verified on the exact geometry like
a full plan. An update that does not verify tries, in turn, longer steps, a Dogleg twin and
detours: past the new obstacle (`planning.detours`), then through via points.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import gtsam
import numpy as np

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.geometry.world import CheckReport, Failure
from factorgraph_planner.planning.detours import obstacle_detours
from factorgraph_planner.planning.problem import PlanResult, TrajectoryProblem
from factorgraph_planner.scene import Scene
from factorgraph_planner.trajectory import Trajectory
from factors import FactorFamily, GPPrior, GraphBuilder
from factors.gp import apply_interpolation, interpolated_parts, interpolation_operator, per_joint

REPLAN_OPTIMIZERS = ("proximal", "dogleg", "gn")
RESTART_SIGMA = 1e-5  # rad, rad/s: anchors that move the estimate onto a detour in one step
PIN_SIGMA = 1e-5  # rad, rad/s: how tightly executed states and the measurement are held
DOGLEG_STEPS = 6  # iSAM2 Dogleg steps of the fallback twin
# a Replanner's settings and what its updates change, as opposed to what it derives from its
# problem alone (`problem`, the output grid and its interpolation): a Dogleg twin that
# verified hands these over (`Replanner._adopt`); the prior's metric follows the settings
ISAM2_STATE = ("settings", "_prior_info", "initial", "builder", "_local", "_stepping", "X", "isam",
               "interval_index",
               "measurement_index", "_hold_theta", "_broken", "_k", "_now_operator")
# rad, rad/s: the default anchor sigma per optimizer (the damping of the proximal steps; the
# fixed prior on the plan before the update of the others, the Dogleg twin's too)
ANCHOR_SIGMA = {"proximal": 0.1, "dogleg": 0.03, "gn": 0.03}
WIDE_FIRST_CHECK = 10  # the wide steps' first check, then one every WIDE_CHECK_EVERY steps
WIDE_CHECK_EVERY = 5
PRIOR_DAMPING = 300.0  # the proximal term's multiple of the GP prior's metric (`Replanner`)
STEP_TOL = 1e-4  # rad, rad/s: an update has converged when no state moves more in a step
ESCAPE_FRACTION = 0.8  # a plan from a start within the clearance keeps this much of its distance
ESCAPE_MIN_M = 0.001  # m: the least start distance a plan lowers its clearance to (`escape_clearance`)


def _elimination_failure(exc: RuntimeError, t_now: float) -> str:
    """The reason to report when iSAM2 gave up eliminating at the update for `t_now` (s)
    (GTSAM's IndeterminantLinearSystemException: a clique nearly singular, which the
    measurement's and the pins' 1e10 precision beside the 0.1 rad damping can come close
    to); any other error is raised again."""
    message = str(exc).strip()
    if "Indeterminate linear system" not in message:
        raise exc
    return f"iSAM2 could not eliminate the update for t = {t_now:.3f} s ({message.splitlines()[0]})"


def escape_clearance(world, q: np.ndarray, clearance: float) -> float:
    """The clearance (m) a plan that starts at configuration q can be held to in `world`:
    `clearance` where q keeps it; where q is nearer an obstacle (the robot kept moving while
    a change was answered, or a box was seen late), ESCAPE_FRACTION of q's distance, from
    ESCAPE_MIN_M on (every plan from there would fail the clearance at its first step);
    `clearance` again where q touches (no plan from there verifies)."""
    d0 = world.distance_within(np.asarray(q, float), clearance)
    return round(ESCAPE_FRACTION * d0, 6) if ESCAPE_MIN_M <= d0 < clearance else clearance


@dataclass(frozen=True)
class ReplanSettings:
    """How a `Replanner` updates; each default is the one the replanning benchmark chose
    (figures in BENCHMARKS.md and docs/benchmark-log.md, "Incremental replanning").

    Attributes:
        optimizer: "proximal" (default): iSAM2 Gauss-Newton steps, each damped by a prior
            of sigma `anchor_sigma` on every free state centred on the current estimate (a
            proximal-point / fixed-lambda Levenberg-Marquardt step: one evaluation pass per
            step, no trial points), plus `prior_damping` times the GP prior's own cost of
            the step; "dogleg": iSAM2's Dogleg with the isotropic prior fixed on the plan
            before the update; "gn": iSAM2's Gauss-Newton with that fixed prior.
        anchor_sigma: that prior's sigma (rad, rad/s; 0: none, not for "proximal"); None:
            the optimizer's `ANCHOR_SIGMA`.
        prior_damping: the proximal term's multiple of the GP prior's metric (as in CHOMP's
            covariant update: a step that bends the motion costs more than one that moves
            a stretch of it smoothly); 0: the isotropic damping only.
        max_iterations: iSAM2 steps per update (and per detour).
        early_check: the damped steps' iterate is also checked after this many steps and
            after each later one, the first that verifies is the answer (None: only the
            last).
        relinearize_threshold: iSAM2's (rad, rad/s), for "dogleg" and "gn" (the proximal
            steps hand it quadratic models, which it never relinearizes).
        wide_steps, wide_sigma: when the damped steps do not verify, the update starts
            again from the plan before it with up to `wide_steps` steps of the weaker
            damping `wide_sigma` (0 steps: no such stage).
        dogleg_fallback: then the same update by a Dogleg twin of the replanner.
        obstacle_detours: then up to this many detours past a new obstacle, each iterated
            `obstacle_detour_steps` steps (`planning.detours.obstacle_detours`; 0: none).
        detours: then up to this many via-point detours when a new obstacle blocks the
            plan (0: local updates only, and no detours past the obstacle either).
        guide_sigma: how hard "dogleg" and "gn" pull toward a detour (rad, rad/s; the
            proximal steps restart on it instead).
        gp_scale: the GP prior's weight in the updates is the problem's times this: a
            reaction trades some of the planned smoothness for room to dodge what appeared
            (the replanner sets it on its problem when built; 1: the planning weight).
        without: families (by name) left out of the proximal optimizer's damped steps (the
            first stage), which the exact check of every update still verifies; the later
            stages (the wide steps, the Dogleg twin, the detours) price every family. The
            jerk prior's acceleration and torque limits: never active in its damped steps
            (the same iterations and verdicts on its 95 scenarios) and a third of a step's
            time.
    """

    optimizer: str = "proximal"
    anchor_sigma: float | None = None
    prior_damping: float = PRIOR_DAMPING
    max_iterations: int = 6
    early_check: int | None = 3
    relinearize_threshold: float = 1e-3
    wide_steps: int = 40
    wide_sigma: float = 0.1
    dogleg_fallback: bool = True
    obstacle_detours: int = 10
    obstacle_detour_steps: int = 20
    detours: int = 3
    guide_sigma: float = 0.05
    gp_scale: float = 1.0
    without: tuple[str, ...] = ()

    def __post_init__(self):
        if self.optimizer not in REPLAN_OPTIMIZERS:
            raise ValueError(f"optimizer must be one of {REPLAN_OPTIMIZERS}, got {self.optimizer!r}")
        if not (np.isfinite(self.sigma) and self.sigma >= 0):
            raise ValueError(f"anchor_sigma must be finite and >= 0, got {self.anchor_sigma}")
        if self.optimizer == "proximal" and not self.sigma:
            raise ValueError("the proximal optimizer needs anchor_sigma > 0 (its damping)")
        if self.wide_steps < 0 or (self.wide_steps > 0 and not (self.wide_sigma and self.wide_sigma > 0)):
            raise ValueError(f"wide_steps must be >= 0 and wide_sigma > 0, got {self.wide_steps}, "
                             f"{self.wide_sigma}")
        if self.obstacle_detours < 0 or self.obstacle_detour_steps < 1:
            raise ValueError(f"obstacle_detours must be >= 0 and obstacle_detour_steps >= 1, got "
                             f"{self.obstacle_detours}, {self.obstacle_detour_steps}")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations must be >= 1, got {self.max_iterations}")
        if self.early_check is not None and self.early_check < 1:
            raise ValueError(f"early_check must be None or >= 1, got {self.early_check}")
        if not (np.isfinite(self.prior_damping) and self.prior_damping >= 0):
            raise ValueError(f"prior_damping must be finite and >= 0, got {self.prior_damping}")
        if not (np.isfinite(self.gp_scale) and self.gp_scale > 0):
            raise ValueError(f"gp_scale must be finite and > 0, got {self.gp_scale}")

    @property
    def sigma(self) -> float:
        """The anchor's sigma in effect: `anchor_sigma`, or the optimizer's `ANCHOR_SIGMA`."""
        return ANCHOR_SIGMA[self.optimizer] if self.anchor_sigma is None else self.anchor_sigma


# Each GP prior's update settings. The jerk prior plans at gp_prior 1000 (factors/weights.py);
# at that weight its updates on its 20 drop scenarios verified 2 (median 211-261 ms, most of
# it in the fallbacks), and planning the changed problem from scratch 5. Updates at weight 1
# verified 15 (median 7-10 ms; held out 23 of 35, 16 and 17 of 20), at 0.3 17 (12 ms; 24, 16,
# 17), the verified reactions' median mean squared jerk 3.5 and 10.9 (rad/s^3)^2 against the
# seed plan's 0.5 and the constant-velocity updates' 3640: weight 1, the smoother at about
# the same success (BENCHMARKS.md). The five drops it missed sit where the jerk plan's hand
# rises through the 6-9 cm between the table's front edge and the body (t = 1.5-2.5 s);
# planning from scratch with either prior fails three of them too. Four of them verify on a
# detour past the box (`planning.detours`); drop_0.5_1.0, under the table's front edge, on none.
REPLAN_SETTINGS: dict[str, ReplanSettings] = {
    "constant_velocity": ReplanSettings(),
    "constant_acceleration": ReplanSettings(gp_scale=1e-3, without=("acceleration_limits", "torque_limits")),
}


@dataclass
class ReplanUpdate:
    """The plan after an update: the dense trajectory from `t_now` on and its check."""

    trajectory: Trajectory
    check: CheckReport
    support_states: np.ndarray
    update_time_s: float  # optimization only; the exact check's time is verify_time_s
    iterations: int
    verify_time_s: float = 0.0
    clearance_m: float | None = None  # m, the clearance it was checked against (None: the scene's)

    @property
    def success(self) -> bool:
        """True only if the exact check of the remaining trajectory passed."""
        return self.check.success


class Replanner:
    """An iSAM2-backed plan of `problem` that takes updates while the robot moves."""

    def __init__(self, problem: TrajectoryProblem, initial: PlanResult | None = None,
                 settings: ReplanSettings | None = None, **options):
        """A replanner of `problem` from the plan `initial` (default: `problem.solve()`),
        updating as `settings` say (default: its prior's `REPLAN_SETTINGS`); keyword
        `options` change single fields of them (`Replanner(p, detours=0)`). The support
        states before the interval of an update's `t_now` are fixed; the one just before
        `t_now` stays free (the measured state holds the motion there).

        The replanner owns its problem: its updates add their obstacles to it, and it
        scales the problem's GP prior weight by `settings.gp_scale` here (so build each
        replanner on a problem of its own, as `TrajectoryProblem.from_scene` makes). A reach
        that ends in a grasp's approach (`target.approach_distance`) is refused: the approach
        is appended to the graph's plan, which an update would not keep."""
        if getattr(problem, "approach", None) is not None:
            raise PlannerInputError("replanning a reach that ends in an approach segment is not "
                                    "supported yet", file=problem.full_scene.source_file,
                                    field="target.approach_distance")
        settings = replace(settings or REPLAN_SETTINGS[problem.prior], **options)
        self.settings = settings
        optimizer = settings.optimizer
        self.problem = problem
        result = initial or problem.solve()
        gp = problem.family_of(GPPrior)
        if gp is not None:
            gp.weight *= settings.gp_scale
        self._noise: dict[float, gtsam.noiseModel.Isotropic] = {}
        self._prior_info = self._prior_metric(settings.prior_damping)
        self._damping_info: dict[tuple, np.ndarray] = {}
        # the dense output grid's interpolation operator, once (`_remaining`), and t_now's
        self._grid = problem.output_times()
        self._grid_operator = interpolation_operator(problem.context.times, self._grid, problem.context.order)
        self._now_operator: tuple[float, np.ndarray] | None = None
        K = problem.context.n_states
        self._x_keys = list(problem.keys) == [gtsam.symbol("x", i) for i in range(K)]
        self.initial = result
        self.X = result.support_states.copy()
        unknown = set(settings.without) - {f.name for f in problem.families}
        if unknown:
            raise ValueError(f"without names no family of the problem: {sorted(unknown)}")
        self.builder = GraphBuilder(problem.families, problem.keys, self.X)
        # the damped steps' families (`ReplanSettings.without`), the builder each step uses
        local = [f for f in problem.families if f.name not in settings.without]
        self._local = (GraphBuilder(local, problem.keys, self.X)
                       if optimizer == "proximal" and len(local) < len(problem.families) else self.builder)
        self._stepping = self._local
        params = self._start_isam2(optimizer, settings.relinearize_threshold)
        # a weak prior toward the current plan on every future state: it damps iSAM2's
        # Gauss-Newton steps (a proximal term) and keeps the new plan close to the old one
        # (the proximal steps add it to the intervals' models, the other optimizers keep
        # anchor factors, `anchor_index`)
        self.anchor_index: dict[int, int] = {}
        self.pinned: set[int] = {0}
        self._verify_time = 0.0
        self._clearance: float | None = None  # m: the current update's escape clearance (`update`)
        self._broken: str | None = None  # why iSAM2 gave up in an update (it then takes no more)
        self.measurement_index: int | None = None
        self._k = 0
        # iSAM2's delta is now the undamped Gauss-Newton step from the plan (0.3-0.9 rad on
        # the seed plan, whose hinges make that model poor): the first update keeps every
        # linearization point on the plan instead of relinearizing there (these keys, once;
        # the proximal steps never relinearize)
        self._hold_theta: gtsam.KeyList | None = None
        if params.enableRelinearization:
            self._hold_theta = gtsam.KeyList()
            for key in problem.keys:
                self._hold_theta.push_back(key)

    def _start_isam2(self, optimizer: str, relinearize_threshold: float) -> gtsam.ISAM2Params:
        """Make `isam` and hand it the plan's graph (the native factors and the fused
        interval factors at the support states `X`); `interval_index` says where each
        interval's factor sits. Returns the iSAM2 parameters used."""
        problem = self.problem
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(relinearize_threshold)
        params.relinearizeSkip = 1
        # the proximal steps' graph holds quadratic models only once the first update has
        # swapped the Python interval factors out (the linear families' natives, the interval
        # models, the measurement, the pins): they are exact at any point, so iSAM2 need not
        # relinearize them (the linearization point stays the plan, the estimate is the plan
        # plus iSAM2's delta)
        params.enableRelinearization = optimizer != "proximal"
        # each damped step replaces the free intervals' models (and the other optimizers'
        # anchors): reuse the removed factors' slots, so a long reactive run keeps a graph
        # of constant size
        params.findUnusedFactorSlots = True
        params.setOptimizationParams(
            gtsam.ISAM2DoglegParams() if optimizer == "dogleg" else gtsam.ISAM2GaussNewtonParams())
        if optimizer == "gn":  # the jerk prior's plan graph is indeterminate to Gauss-Newton's Cholesky
            # at its first update (the goal held at rest at 1e8 beside the reaction weight's prior)
            params.setFactorization("QR")
        self.isam = gtsam.ISAM2(params)
        graph = gtsam.NonlinearFactorGraph()
        for f in self.builder.native():
            graph.add(f)
        intervals = []
        for i in sorted(self.builder.buckets):
            f = self.builder.interval_factor(i)
            if f is not None:
                graph.add(f)
                intervals.append(i)
        values = gtsam.Values()
        for k, x in zip(problem.keys, self.X):
            values.insert(k, x)
        res = self.isam.update(graph, values)
        idx = list(res.getNewFactorsIndices())
        self.interval_index = dict(zip(intervals, idx[graph.size() - len(intervals):]))
        return params

    # --- helpers -------------------------------------------------------------------------
    @property
    def scene(self) -> Scene:
        """The scene as the replanner knows it now (with the obstacles added so far)."""
        return self.problem.scene

    def state_at(self, t: float) -> np.ndarray:
        """The planned state [q; qd (; qdd)] at time t (s, on this replanner's clock)."""
        return apply_interpolation(self._operator_at(t), self.X)[0]

    def _operator_at(self, t: float) -> np.ndarray:
        """The interpolation operator of the single time t (an update asks for its t_now
        more than once: the planned state there, each candidate's remaining trajectory)."""
        if self._now_operator is None or self._now_operator[0] != t:
            ctx = self.problem.context
            self._now_operator = (t, interpolation_operator(ctx.times, [t], ctx.order))
        return self._now_operator[1]

    # --- the update ----------------------------------------------------------------------
    def update(self, t_now: float, measured_state: np.ndarray | None = None, add_obstacles=(),
               target: np.ndarray | None = None, remove_obstacles=(), escape: bool = False) -> ReplanUpdate:
        """Fix the plan before `t_now` (s), hold the measured state [q; qd] there (default:
        the planned one), remove obstacles (by name: first, so that a moved obstacle is
        removed and added again), add obstacles (scene obstacle models), move the target (m,
        root frame); return the updated plan from t_now on. A failed update's check is the full
        report of what is wrong. With `escape`, an update whose state at t_now is nearer an
        obstacle than the scene's clearance is checked against `escape_clearance` (80 % of
        that distance; `ReplanUpdate.clearance_m` says which), as a plan from scratch from
        there is (a reactive run's answer to a box seen close to the arm). When iSAM2 gives up
        eliminating (GTSAM's indeterminate system) and the Dogleg twin cannot make the update
        either, the answer is the plan before it, with that reason first; such a replanner
        raises on further updates.

        The stages: the new factors (`_hold_the_past`, `_changed_intervals`), iSAM2's damped
        steps (`_steps_after`), then the fallbacks of an update that does not verify (the
        Dogleg twin, `_dogleg_twin`; the detours, `_guided`)."""
        if self._broken:
            raise RuntimeError(f"{self._broken}; this replanner's iSAM2 cannot take more updates: make a new "
                               "Replanner from the current plan")
        t0 = time.perf_counter()
        self._verify_time = 0.0
        times, K = self.problem.context.times, self.problem.context.n_states
        t_now = min(max(float(t_now), 0.0), float(times[-1]))
        k = int(min(np.searchsorted(times, t_now, side="right") - 1, K - 2))
        x_meas = self.state_at(t_now) if measured_state is None else np.asarray(measured_state, float)
        k_before, self._k = self._k, k
        new, remove = gtsam.NonlinearFactorGraph(), []
        measurement_at, n_anchors = self._hold_the_past(new, remove, t_now, k, x_meas)
        changed_list = self._changed_intervals(new, remove, k, k_before, add_obstacles, target,
                                               remove_obstacles)
        clearance = self.problem.scene.planning.clearance
        q_now = x_meas[: self.problem.context.n_joints]
        lowered = escape_clearance(self.problem.world, q_now, clearance) if escape else clearance
        self._clearance = lowered if lowered < clearance else None
        X_before = self.X.copy()
        traj, check, iterations = self._steps_after(new, remove, measurement_at, n_anchors, changed_list,
                                                    X_before, t_now)
        st = self.settings
        if (not check.success or self._broken) and st.optimizer == "proximal" and st.dogleg_fallback:
            answer = self._dogleg_twin(X_before, t_now, x_meas)  # a fresh iSAM2: it also repairs a broken one
            if answer is not None:
                traj, check, its = answer
                iterations += its
        if not check.success and add_obstacles and st.detours and not self._broken:
            try:
                traj, check, iterations = self._guided(t_now, k, x_meas, check, traj, iterations,
                                                       X_before, [o.name for o in add_obstacles])
            except RuntimeError as exc:
                self._broken = _elimination_failure(exc, t_now)
        if not check.success:  # the update's answer gets the full report of what is wrong
            check = self._check(traj, fail_fast=False)
            if self._broken:
                check.add(Failure.SOLVER, self._broken, first=True)
        verify = self._verify_time
        elapsed = time.perf_counter() - t0 - verify
        return ReplanUpdate(traj, check, self.X.copy(), elapsed, iterations, verify, self._clearance)

    def _hold_the_past(self, new: gtsam.NonlinearFactorGraph, remove: list[int], t_now: float, k: int,
                       x_meas: np.ndarray) -> tuple[int, int]:
        """Add to `new` the pins of the support states before the interval k of t_now, the
        measured state at t_now (replacing the last one's, listed in `remove`) and, for the
        optimizers that keep them, the anchors toward the plan. Returns the measurement's
        position in `new` and the number of anchors after it."""
        p, ctx = self.problem, self.problem.context
        K = ctx.n_states
        pin = self._isotropic(PIN_SIGMA)
        # the support states before the interval of t_now are fixed; x_k stays free: with
        # x_k fixed too, the measurement below would fix x_{k+1} as well (Psi is
        # invertible), and the plan could not change before t_{k+1}
        for j in range(1, k):
            if j not in self.pinned:
                new.add(gtsam.PriorFactorVector(p.keys[j], self.X[j], pin))
                self.pinned.add(j)
        # the measured state at t_now: Lambda x_k + Psi x_{k+1} = x_meas (a linear factor)
        if self.measurement_index is not None:
            remove.append(self.measurement_index)
        now = self._operator_at(t_now)  # (o, o K): the GP mean at t_now from the support states
        # Lambda's and Psi's per-joint blocks are the operator's entries for x_k and x_{k+1}
        A1, A2 = (per_joint(now[:, [c * K + j for c in range(ctx.order)]], ctx.n_joints) for j in (k, k + 1))
        jf = gtsam.JacobianFactor(p.keys[k], A1, p.keys[k + 1], A2, x_meas, pin)
        zero = gtsam.Values()
        zero.insert(p.keys[k], np.zeros(ctx.state_dim))
        zero.insert(p.keys[k + 1], np.zeros(ctx.state_dim))
        measurement_at = new.size()
        new.add(gtsam.LinearContainerFactor(jf, zero))
        n_anchors = 0
        if self.settings.sigma and self.settings.optimizer != "proximal":  # proximal: in the interval models
            anchors, replaced = self._anchors(self.X, self.settings.sigma)
            remove += replaced
            n_anchors = len(anchors)
            for f in anchors:
                new.add(f)
        return measurement_at, n_anchors

    def _changed_intervals(self, new: gtsam.NonlinearFactorGraph, remove: list[int], k: int, k_before: int,
                           add_obstacles, target: np.ndarray | None, remove_obstacles=()) -> list[int]:
        """Change the problem (`TrajectoryProblem.change_obstacles`, `move_target`; the
        families whose data changed forget their cached rows) and add to `new` the
        factors of the intervals to swap (their old ones listed in `remove`): for the
        proximal steps every interval that was free before this update, linearized at the
        plan; for the others the intervals the change touches. Returns those intervals."""
        p = self.problem
        K = p.context.n_states
        changed: set[int] = set()
        stale: list[FactorFamily] = []  # the families whose data change (their cached rows are forgotten)
        if add_obstacles or remove_obstacles:  # one new world for both
            stale += p.change_obstacles(add=add_obstacles, remove=remove_obstacles)
            changed |= set(range(k, K - 1))
        if target is not None:
            stale += p.move_target(target)
            changed.add(K - 2)
        if stale:  # the other families' rows at the plan stay cached
            for builder in {id(b): b for b in (self.builder, self._local)}.values():
                builder.evaluator.invalidate(stale)
        if self.settings.optimizer == "proximal":
            # the last step's factors were linearized one step before it
            changed_list = self._intervals_from(k_before)
            self._stepping = self._local
            swapped = self._local.linearized_factors(self.X, changed_list,
                                                     self._damping(self.settings.sigma, smooth=True))
        else:
            changed_list = sorted(i for i in changed if i in self.interval_index)
            swapped = [self.builder.interval_factor(i) for i in changed_list]
        for i, f in zip(changed_list, swapped):
            if i in self.interval_index:
                remove.append(self.interval_index[i])
            new.add(f)
        return changed_list

    def _steps_after(self, new: gtsam.NonlinearFactorGraph, remove: list[int], measurement_at: int,
                     n_anchors: int, changed_list: list[int], X_before: np.ndarray, t_now: float
                     ) -> tuple[Trajectory, CheckReport, int]:
        """Hand iSAM2 the update's factors, then its damped steps (`_damped`) and, when they
        do not verify, the wide ones (`_wide`). If iSAM2 gives up eliminating, the plan
        before the update stands and the replanner is marked broken."""
        hold, self._hold_theta = self._hold_theta, None
        try:
            res = self.isam.update(new, gtsam.Values(), remove, None, hold)
            idx = list(res.getNewFactorsIndices())
            self._keep_anchors(idx[measurement_at + 1:measurement_at + 1 + n_anchors])
            self.measurement_index = idx[measurement_at]
            for i, fi in zip(changed_list, idx[new.size() - len(changed_list):]):
                self.interval_index[i] = fi
            traj, check, iterations = self._damped(t_now)
            self._stepping = self.builder  # the later stages price every family
            if not check.success and self.settings.optimizer == "proximal" and self.settings.wide_steps:
                traj, check, its = self._wide(X_before, t_now)
                iterations += its
        except RuntimeError as exc:  # iSAM2 gave up eliminating: the plan before the update stands
            self._broken = _elimination_failure(exc, t_now)
            self.X, iterations = X_before, 0
            traj = self._remaining(t_now)
            check = self._check(traj)
        return traj, check, iterations

    def _damped(self, t_now: float) -> tuple[Trajectory, CheckReport, int]:
        """The update's damped steps (the first is made): up to `max_iterations`, the
        iterate checked after `early_check` steps and after each later one; the first that
        verifies (or the last) is the answer (a step after a verified iterate would only
        cost time)."""
        last = self.settings.max_iterations
        stops = range(min(self.settings.early_check or last, last), last + 1)
        done = 1
        for n in stops:
            want = n - done
            traj, check, its = self._steps_then_check(t_now, want)
            done += its
            if check.success or its < want:  # verified, or the steps settled
                break
        return traj, check, done

    def _wide(self, X_before: np.ndarray, t_now: float) -> tuple[Trajectory, CheckReport, int]:
        """The damped steps did not verify: back to the plan before the update, then up to
        `wide_steps` steps of the weaker damping `wide_sigma` (longer steps, which leave
        the local optima the short ones settle in), checked every WIDE_CHECK_EVERY steps
        from the WIDE_FIRST_CHECK-th on; the first iterate that verifies is the answer (the
        long steps do not settle either, so a later iterate may fail again)."""
        self._proximal_step(X_before, RESTART_SIGMA, smooth=False)
        iterations, done = 1, 0
        while True:
            n = min(WIDE_CHECK_EVERY if done else WIDE_FIRST_CHECK, self.settings.wide_steps - done)
            traj, check, its = self._steps_then_check(t_now, n, self.settings.wide_sigma, smooth=False)
            done += n
            iterations += its
            # verified, settled or out of steps
            if check.success or its < n or done >= self.settings.wide_steps:
                return traj, check, iterations

    def _steps_then_check(self, t_now: float, n: int, sigma: float | None = None,
                          smooth: bool = True) -> tuple[Trajectory, CheckReport, int]:
        """Up to n steps (`_iterate`), then the exact check of the plan from t_now on: the
        remaining trajectory, its check and the steps made."""
        self.X, its = self._iterate(n, sigma, smooth)
        traj = self._remaining(t_now)
        return traj, self._check(traj), its

    def _dogleg_twin(self, X_before: np.ndarray, t_now: float,
                     x_meas: np.ndarray) -> tuple[Trajectory, CheckReport, int] | None:
        """The proximal update did not verify: a Dogleg replanner of the same (changed)
        problem, built on the plan before this update, makes the same update (its trust
        region leaves some local optima the damped steps settle in). If it verifies, this
        replanner becomes it (later updates are Dogleg updates); its time is the update's."""
        start = replace(self.initial, support_states=X_before)
        twin = Replanner(self.problem, initial=start, optimizer="dogleg", max_iterations=DOGLEG_STEPS,
                         detours=0, dogleg_fallback=False, gp_scale=1.0,  # the weight is scaled already
                         without=())
        upd = twin.update(t_now, measured_state=x_meas, escape=self._clearance is not None)
        verify = self._verify_time + upd.verify_time_s
        if not upd.success:
            self._verify_time = verify
            return None
        self._adopt(twin)
        self._verify_time = verify
        return upd.trajectory, upd.check, upd.iterations

    def _adopt(self, twin: Replanner) -> None:
        """Take over a twin's iSAM2 state (`ISAM2_STATE`: its settings, graph, estimate and
        bookkeeping); the problem and the output grid are the same objects in both."""
        if twin.problem is not self.problem:
            raise ValueError("a replanner adopts only the state of a twin of its own problem")
        for name in ISAM2_STATE:
            setattr(self, name, getattr(twin, name))

    def _check(self, traj: Trajectory, fail_fast: bool = True) -> CheckReport:
        """The exact check of a remaining trajectory; its time is kept apart from the
        update's (as a plan's solve_time_s leaves out its verification). Candidates are
        checked fail-fast (a rejected one needs no full report)."""
        t0 = time.perf_counter()
        check = self.problem.world.check(traj.t, traj.q, clearance=self._clearance, start=traj.q[0],
                                         fail_fast=fail_fast)
        self._verify_time += time.perf_counter() - t0
        return check

    def _iterate(self, n: int, sigma: float | None = None, smooth: bool = True) -> tuple[np.ndarray, int]:
        """Up to n steps (fewer when one moves no state by STEP_TOL): proximal ones of
        damping `sigma` (default `anchor_sigma`; `smooth`: with the prior-metric term too),
        or iSAM2 steps of the other optimizers. The estimate and the steps made."""
        X_prev, its = self._estimate(), 0
        for _ in range(n):
            if self.settings.optimizer == "proximal":
                self._proximal_step(X_prev, sigma or self.settings.sigma, smooth=smooth)
            else:
                self.isam.update()
            its += 1
            X_new = self._estimate()
            done = np.abs(X_new - X_prev).max() < STEP_TOL
            X_prev = X_new
            if done:
                break
        return X_prev, its

    def _guided(self, t_now: float, k: int, x_meas: np.ndarray, check: CheckReport, traj: Trajectory,
                iterations: int, X_before: np.ndarray, added: list[str]):
        """The new obstacles (named in `added`) sit on the plan and the local update cannot
        leave it: move the free states onto each detour in turn, those past the obstacles
        (`obstacle_detours`, from where the plan before the update, X_before, meets them)
        first, then the via-point ones (`_restart` for proximal steps, `_pull` for the
        others), iterate from there and keep the first detour that verifies. Every step is
        an iSAM2 update of the same graph."""
        st = self.settings
        n = self.problem.context.n_joints
        X_entry = self.X.copy()  # the via-point detours replace the states after k of this

        def tries():  # the via-point detours are made only when no detour past the obstacles verifies
            past = obstacle_detours(self.problem, X_before, k, t_now, x_meas, added)
            for _, Xc in past[: st.obstacle_detours]:
                yield Xc, st.obstacle_detour_steps
            for _, Xc in self.problem.detours(X_entry, k, t_now, x_meas[:n])[: st.detours]:
                yield Xc, st.max_iterations

        for Xc, steps in tries():
            X, its = self._restart(Xc, steps) if st.optimizer == "proximal" else self._pull(Xc, k, steps)
            iterations += its
            self.X = X
            traj_c = self._remaining(t_now)
            check_c = self._check(traj_c)
            if check_c.success:
                return traj_c, check_c, iterations
            traj, check = traj_c, check_c
        return traj, check, iterations

    def _restart(self, Xc: np.ndarray, steps: int) -> tuple[np.ndarray, int]:
        """One step with the proximal terms on the detour Xc (sigma RESTART_SIGMA) moves
        the estimate there, a warm restart inside the same iSAM2; then up to `steps` damped
        steps from it."""
        self._proximal_step(Xc, RESTART_SIGMA)
        X, its = self._iterate(steps)
        return X, its + 1

    def _pull(self, Xc: np.ndarray, k: int, steps: int) -> tuple[np.ndarray, int]:
        """Temporary priors (sigma guide_sigma) pull the states after k toward the detour
        Xc while the anchors to the old plan are released; iterate (up to `steps` - 1
        steps), drop the pulls, re-anchor on the detoured plan, iterate again."""
        p = self.problem
        K = p.context.n_states
        guide = gtsam.noiseModel.Isotropic.Sigma(p.context.state_dim, self.settings.guide_sigma)
        pulls = gtsam.NonlinearFactorGraph()
        for j in range(k + 1, K):
            pulls.add(gtsam.PriorFactorVector(p.keys[j], Xc[j], guide))
        remove = [self.anchor_index.pop(j) for j in list(self.anchor_index) if j >= k]
        res = self.isam.update(pulls, gtsam.Values(), remove)
        pull_index = list(res.getNewFactorsIndices())
        X, its = self._iterate(max(steps - 1, 1))
        if self.settings.sigma:
            self._reanchor(X, self.settings.sigma, also_remove=pull_index)
        else:
            self.isam.update(gtsam.NonlinearFactorGraph(), gtsam.Values(), pull_index)
        X, its2 = self._iterate(max(steps - 1, 1))
        return X, its + its2 + 2

    def _anchors(self, X: np.ndarray, sigma: float) -> tuple[list[gtsam.PriorFactorVector], list[int]]:
        """Priors of `sigma` (rad, rad/s) centred on X for the free states (x_k on), and the
        factor indices of the anchors they replace (forgotten here; `_keep_anchors` records
        the new ones)."""
        p = self.problem
        anchor = self._isotropic(sigma)
        js = range(self._k, p.context.n_states)
        replaced = [self.anchor_index.pop(j) for j in js if j in self.anchor_index]
        return [gtsam.PriorFactorVector(p.keys[j], X[j], anchor) for j in js], replaced

    def _isotropic(self, sigma: float) -> gtsam.noiseModel.Isotropic:
        """The isotropic noise model of `sigma` on one support state (made once per sigma)."""
        model = self._noise.get(sigma)
        if model is None:
            d = self.problem.context.state_dim
            model = self._noise[sigma] = gtsam.noiseModel.Isotropic.Sigma(d, sigma)
        return model

    def _keep_anchors(self, indices) -> None:
        """The iSAM2 factor indices of the anchors `_anchors` made, in its order."""
        for j, fi in zip(range(self._k, self.problem.context.n_states), indices):
            self.anchor_index[j] = fi

    def _reanchor(self, X: np.ndarray, sigma: float, also_remove: list[int] = ()) -> None:
        """Move the anchors of the free states (x_k on) to X, removing the factors
        `also_remove` in the same iSAM2 update (the Dogleg and Gauss-Newton variants)."""
        anchors, replaced = self._anchors(X, sigma)
        g = gtsam.NonlinearFactorGraph()
        for f in anchors:
            g.add(f)
        res = self.isam.update(g, gtsam.Values(), replaced + list(also_remove))
        self._keep_anchors(list(res.getNewFactorsIndices()))

    def _proximal_step(self, X: np.ndarray, sigma: float, smooth: bool = True) -> None:
        """One damped Gauss-Newton step from X: the free intervals' models at X, each with
        the proximal term of `sigma` (rad, rad/s) on its free states and, with `smooth`,
        the prior-metric term (`_damping`), swapped in one iSAM2 update."""
        swapped = self._intervals_from(self._k)
        g = gtsam.NonlinearFactorGraph()
        for f in self._stepping.linearized_factors(X, swapped, self._damping(sigma, smooth)):
            g.add(f)
        replaced = [self.interval_index[i] for i in swapped if i in self.interval_index]
        res = self.isam.update(g, gtsam.Values(), replaced)
        for i, fi in zip(swapped, res.getNewFactorsIndices()):
            self.interval_index[i] = fi

    def _damping(self, sigma: float, smooth: bool) -> np.ndarray:
        """The proximal terms' information per interval (K-1, 2 * 2n, 2 * 2n), centred on
        the point of the models they join: I / sigma^2 on each free state (x_k on; x_j in
        interval j, the last state also in the last interval) and, with `smooth`, the
        prior-metric term (`_prior_metric`). Made once per sigma, `smooth` and k."""
        key = (sigma, smooth and self._prior_info is not None, self._k)
        M = self._damping_info.get(key)
        if M is None:
            K, d = self.problem.context.n_states, self.problem.context.state_dim
            M = self._prior_info.copy() if key[1] else np.zeros((K - 1, 2 * d, 2 * d))
            diag = np.arange(d)
            M[self._k:, diag, diag] += sigma**-2
            M[K - 2, d + diag, d + diag] += sigma**-2
            self._damping_info[key] = M
        return M

    def _prior_metric(self, damping: float) -> np.ndarray | None:
        """The information (K-1, 2 * 2n, 2 * 2n) of `damping` times the GP prior's cost on a
        step (dx_i, dx_{i+1}): E^T E with E = sqrt(damping * weight) W [Phi, -I] per interval
        (None without a GP prior or damping)."""
        prior = self.problem.family_of(GPPrior)
        if not damping or prior is None or not prior.weight:
            return None
        A, _ = prior.blocks()
        return damping * prior.weight * np.einsum("imk,iml->ikl", A, A)

    def _intervals_from(self, k: int) -> list[int]:
        """The intervals that touch a free state when the support states before k are fixed
        (k - 1 on: interval k - 1 ends at the free x_k); the proximal steps give each a
        model, with or without nonlinear groups (it carries the proximal terms)."""
        return list(range(max(k - 1, 0), self.problem.context.n_states - 1))

    def _estimate(self) -> np.ndarray:
        """iSAM2's estimate of the support states (K, 2n)."""
        est = self.isam.calculateEstimate()
        if self._x_keys:  # one call: the values of symbols x_0..x_{K-1} in key order
            return gtsam.utilities.extractVectors(est, "x")
        return np.array([est.atVector(k) for k in self.problem.keys])

    def _remaining(self, t_now: float) -> Trajectory:
        """The dense trajectory from t_now to the end, on the scene's output rate."""
        p = self.problem
        s = int(np.searchsorted(self._grid, t_now + 1e-9, side="right"))  # the grid times after t_now
        t = np.concatenate([[t_now], self._grid[s:]])
        now = interpolated_parts(self._operator_at(t_now), self.X)
        grid = interpolated_parts(self._grid_operator, self.X)
        q, qd, *qdd = (np.concatenate([a, b[s:]]) for a, b in zip(now, grid))
        return Trajectory(t, q, qd, tuple(p.robot.joint_names), qdd[0] if qdd else None)


def scratch_problem(problem: TrajectoryProblem, state_now: np.ndarray, t_now: float,
                    extra_obstacles=(), clearance: float | None = None) -> TrajectoryProblem:
    """The same changed problem planned from scratch, the replanner's fallback: start at the
    measured state [q; qd (; qdd)] at t_now (s), the remaining duration, the scene's
    obstacles plus `extra_obstacles`, the problem's GP prior (also when it was given
    apart from the scene); `clearance` (m) instead of the scene's when given."""
    n = problem.robot.nq
    sc: Scene = problem.scene
    planning = {"duration": sc.planning.duration - t_now}
    if clearance is not None:
        planning["clearance"] = clearance
    scene = sc.model_copy(update={
        "robot": sc.robot.model_copy(update={"start": [float(v) for v in state_now[:n]]}),
        "obstacles": list(sc.obstacles) + list(extra_obstacles),
        "planning": sc.planning.model_copy(update=planning),
    })
    fresh = TrajectoryProblem.from_scene(scene, robot=problem.robot, world=problem.world.with_scene(scene),
                                         spheres=problem.spheres, prior=problem.prior)
    start = fresh.family("start_state")
    start.qd_start = np.asarray(state_now[n : 2 * n], float)
    if len(state_now) > 2 * n:
        start.qdd_start = np.asarray(state_now[2 * n : 3 * n], float)
    return fresh
