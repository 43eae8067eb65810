"""Compile (or load from numba's on-disk cache) the evaluation pass's kernels (and the
replanner's and the exact check's) once per process, before anything is timed.

The first run on a machine compiles them (about 4 s); later runs load them from the cache
next to the sources in milliseconds. `TrajectoryProblem` calls `warm_up_kernels()` when it
is made, so a plan's `solve_time_s` never includes compilation (as it leaves out imports).
"""

from __future__ import annotations

import numpy as np

from factorgraph_planner.geometry.check_kernels import overlapping_pairs, relative_motion, slabs_meet
from factorgraph_planner.geometry.sdf_kernels import tree_hinges, union_sdf
from factorgraph_planner.robot import kinematics_kernels as kk
from factors.context import interpolate_points
from factors.gp import interpolation_blocks, interpolation_operator
from factors.graph import accumulate_information, scatter_rows
from factors.interval import aggregate_terms, interval_information
from factors.limits import box_hinge_terms
from factors.sphere_pairs import PairRuns, PlacedSpheres, penetrating_pairs

_warm = False


def warm_up_kernels() -> None:
    """Call every kernel once on tiny inputs of the types the families pass (idempotent)."""
    global _warm
    if _warm:
        return
    ids = np.zeros(1, np.int64)
    R, p = kk.joint_frames(np.zeros((1, 2)), np.eye(3)[:2].copy(), np.zeros(2, np.int64), np.zeros((2, 3, 3)),
                           np.zeros((2, 3)))
    local = np.zeros((1, 3))
    c = kk.points_at(R, p, ids, local, ids, ids)
    kk.points(R, p, ids, local)
    kk.point_jacobians_at(R, p, np.eye(3)[:2].copy(), np.ones((2, 2), bool), np.ones(1, np.int64),
                          np.array([-1, 0], np.int64), 1, ids, c, ids, ids)
    two_axes = np.eye(3)[:2].copy()
    kk.position_ik(np.zeros((1, 1)), np.ones((1, 3)), -np.ones(1), np.ones(1), two_axes,
                   np.zeros(2, np.int64), np.zeros((2, 3, 3)), np.zeros((2, 3)), np.ones((2, 2), bool),
                   np.ones(1, np.int64), np.array([-1, 0], np.int64), 1, local, 1, 1e-3, 1e-4, 1e-3, 1e-8)
    for minus in (np.zeros(0, np.int64), ids):  # one point's, a pair's difference
        kk.directional_jacobians_at(R, p, np.eye(3)[:2].copy(), np.ones((2, 2), bool), np.ones(1, np.int64),
                                    np.array([-1, 0], np.int64), 2, -1.0, ids, local, ids, ids, minus,
                                    np.ones((1, 3)))
    union_sdf(c, ids, np.eye(3)[None].copy(), np.zeros((1, 3)), np.ones((1, 3)), True)
    one, zero3 = np.ones(1), np.zeros((1, 3))
    tree_hinges(R, p, ids, zero3, one, ids, ids, ids, ids, zero3, one, ids, ids, ids, ids, zero3, one, 0.01,
                ids, np.eye(3)[None].copy(), zero3, np.ones((1, 3)), ids.copy(), ids.copy(), np.zeros(1),
                np.zeros((1, 3)))
    pairs = np.array([[0, 1]], np.int64)
    group_of = np.array([0, 1])
    two = PlacedSpheres.moving(np.zeros(2, np.int64), np.zeros((2, 3)))
    penetrating_pairs((R, p), two, two, PairRuns.build(pairs, group_of, np.ones(1), np.ones(2), np.ones(2)))
    for o in (2, 3):  # the constant-velocity and constant-acceleration priors' blocks
        blocks = np.zeros((1, o, o))
        aggregate_terms(ids, ids, ids, np.ones(1), np.ones((1, o)), blocks, blocks, 1, 1, True)
        interval_information(np.zeros((1, 2 * o + 1, 2 * o + 1)), ids, ids, ids, np.ones(1), np.ones((1, o)),
                             blocks, blocks, 1, 1.0)
        interpolate_points(ids, blocks, blocks, np.zeros((2, o)))
        interpolation_blocks(np.ones(1), np.ones(1), o)
        interpolation_operator(np.arange(2.0), np.ones(1), o)
    states = np.zeros((1, 2))
    states.flags.writeable = False  # as the interval states are
    box_hinge_terms(states, 0, np.zeros(1), np.ones(1), True)
    scatter_rows(np.zeros((1, 1, 3)), np.zeros(1, np.int64), ids, np.zeros((1, 1), np.int64), ids, ids,
                 np.ones((1, 1)), np.ones((1, 1)), 1.0, 1)
    accumulate_information(np.zeros((1, 3, 3)), ids, np.zeros((1, 1), np.int64), ids, ids, np.ones((1, 1)),
                           np.ones((1, 1)), 1.0, 1)
    overlapping_pairs(np.zeros((1, 2, 3)), ids, ids, one)
    relative_motion(R, p, 0, 1, np.zeros(3), 1.0)
    slabs_meet(R, p, 0, 1, zero3, one, zero3, one, ids)
    _warm = True
