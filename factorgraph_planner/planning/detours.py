"""Detours around an obstacle that appeared on the plan: the replanner's way past it when
its local steps settle with a link inside it.

A new obstacle dropped where the hand will pass traps the damped steps in a local optimum:
the hinge pushes each sphere of the forearm toward the face nearest to it, and those faces
disagree. The via-point detours of the planner (`TrajectoryProblem.detours`) pass a point
halfway to the target, seconds after the obstacle is met. These pass the obstacle itself:
at the time the planned hand comes closest to it, the hand goes through a point just outside
it on one of `DIRECTIONS`, then on to the plan's goal configuration.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from factorgraph_planner.geometry.distance_field import Primitive
from factorgraph_planner.robot.ik import solve_position_ik_batch
from factors.gp import interpolate, prior_mean_through

if TYPE_CHECKING:  # the problem imports nothing from here
    from factorgraph_planner.geometry.world import ObstacleModel
    from factorgraph_planner.planning.problem import TrajectoryProblem

# root-frame directions from the obstacle's centre to a via point: the six axes and the
# four upward diagonals (over an obstacle is the usual way past one on a table)
DIRECTIONS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1],
                       [1, 0, 1], [-1, 0, 1], [0, 1, 1], [0, -1, 1]], float)
DIRECTIONS /= np.linalg.norm(DIRECTIONS, axis=1)[:, None]
STANDOFF_M = 0.07  # via point beyond the obstacle's surface: the hand's half width and more
VIA_IK_TOLERANCE_M = 0.02  # a via point the IK misses by more gives no detour
SCAN_STEP_S = 0.05  # the plan's hand is looked at this often for its closest approach
EARLIEST_S = 0.2  # the via point comes at least this long after the update's time
LATEST_FRACTION = 0.8  # and before this fraction of the time left
# the jerk prior's mean needs the update's time this far before the next support time (its
# Q(dt) is near singular closer); nearer, the detour is piecewise linear for it too
MIN_GAP_S = 0.01


def support_extent(model: ObstacleModel, u: np.ndarray) -> float:
    """How far the obstacle reaches from its centre along the unit direction u (root frame,
    m): a box's and a sphere's support exactly (a mesh obstacle's oriented bounding box's),
    a cylinder's by its bounding box, a perceived polytope's by its bounding sphere."""
    prim = model.primitive
    if isinstance(prim, Primitive):
        if prim.kind == "sphere":
            return float(prim.half_extents[0])
        return float(np.abs(u @ prim.R) @ prim.half_extents)
    return float(model.radius)


def closest_approach(problem: TrajectoryProblem, X: np.ndarray, t_from: float, centre: np.ndarray
                     ) -> tuple[float, np.ndarray]:
    """The time (s) after t_from at which the hand of the plan X (support states) comes
    closest to `centre` (root frame, m), and the plan's configuration then."""
    ctx = problem.context
    t_end = float(ctx.times[-1])
    t = np.arange(t_from + SCAN_STEP_S, t_end, SCAN_STEP_S)
    if not len(t):
        t = np.array([t_end])
    Q = interpolate(ctx.times, X, t, ctx.qc)[:, : ctx.n_joints]
    hand = problem.kinematics.frame_positions(Q, problem.robot.end_effector)
    j = int(np.argmin(np.linalg.norm(hand - centre, axis=1)))
    return float(t[j]), Q[j]


def obstacle_detours(problem: TrajectoryProblem, X: np.ndarray, k: int, t_from: float,
                     x_from: np.ndarray, names: list[str]) -> list[tuple[str, np.ndarray]]:
    """Support states that leave the plan X (K, d) at the state x_from (its [q; qd (; qdd)]
    at t_from, s; the states after k replaced) and pass each named obstacle of the
    problem's world on each of `DIRECTIONS`, reaching the plan's final configuration at the
    end: with the jerk prior its own mean through the via configuration (from x_from's
    velocity and acceleration), with the constant-velocity prior piecewise linear in the
    joints (as `TrajectoryProblem.detours`). Ranked by how far they leave the plan: the
    largest change of a joint over the replaced support states, smallest first (on the
    jerk prior's drop scenarios the first that verified was the least changed one in each
    of the four it frees, where the cost ranking of `TrajectoryProblem.detours` put it 3rd
    to 5th); a via point the IK misses by more than VIA_IK_TOLERANCE_M gives none."""
    ctx, robot = problem.context, problem.robot
    n, times, T = ctx.n_joints, ctx.times, float(ctx.times[-1])
    models = {m.name: m for m in problem.world.obstacles}
    later = times[k + 1 :]
    if not len(later) or t_from >= T:
        return []
    out = []
    for name in names:
        model = models.get(name)
        if model is None:
            continue
        centre = np.asarray(model.centre, float)
        t_hit, q_hit = closest_approach(problem, X, t_from, centre)
        t_via = min(max(t_hit, t_from + EARLIEST_S), t_from + LATEST_FRACTION * (T - t_from))
        vias = np.array([centre + u * (support_extent(model, u) + STANDOFF_M) for u in DIRECTIONS])
        q_via, err = solve_position_ik_batch(problem.kinematics, robot.end_effector, vias, q_hit,
                                             robot.lower, robot.upper, iterations=60)
        q_end = X[-1, :n]
        for v, qv, e in zip(vias, q_via, err):
            if e > VIA_IK_TOLERANCE_M:
                continue
            states = _detour_states(problem, t_from, x_from, later, t_via, qv, q_end)
            Xd = X.copy()
            Xd[k + 1 :] = states
            change = float(np.abs(states[:, :n] - X[k + 1 :, :n]).max())
            out.append((change, f"past {name} via {np.round(v, 3).tolist()} at t = {t_via:.2f} s", Xd))
    out.sort(key=lambda c: c[0])
    return [(label, Xd) for _, label, Xd in out]


def _detour_states(problem: TrajectoryProblem, t_from: float, x_from: np.ndarray, later: np.ndarray,
                   t_via: float, q_via: np.ndarray, q_end: np.ndarray) -> np.ndarray:
    """The states at the support times `later` of a motion from x_from at t_from through
    q_via at t_via to q_end at rest at the end."""
    n = problem.context.n_joints
    t_way = np.array([t_from, t_via, later[-1]])
    q_way = np.stack([x_from[:n], q_via, q_end])
    if problem.context.order == 3 and later[0] - t_from > MIN_GAP_S:
        tt = np.concatenate([[t_from], later])
        derivatives = np.stack([x_from[n : 2 * n], x_from[2 * n : 3 * n]])
        return prior_mean_through(tt, t_way, q_way, 3, start_derivatives=derivatives)[1:]
    return problem.piecewise_linear_states(later, t_way, q_way)
