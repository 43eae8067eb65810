"""Compiled (numba) signed distances of unions of boxes, spheres and cylinders.

One loop over points and primitives: the obstacle factor asks for thousands of sphere
centres per pass, and numpy's per-primitive temporaries cost more than the arithmetic.
`tree_hinges` also walks the obstacle factor's sphere tree (groups, sub-groups, spheres)
from the joint frames in the same loop, placing each bounding sphere as it goes. Distances
in metres (negative inside), gradients unit vectors in the root frame.
`distance_field.PrimitiveField` is the public interface.
"""

from __future__ import annotations

import numba
import numpy as np

from factors.placement import place_point

BOX, SPHERE, CYLINDER = 0, 1, 2
KIND_CODES = {"box": BOX, "sphere": SPHERE, "cylinder": CYLINDER}


@numba.njit(cache=True, inline="always")
def _local_sdf(kind, x0, x1, x2, h0, h1, h2):
    """Signed distance of the object-frame point x and its object-frame gradient."""
    if kind == SPHERE:
        n = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        if n > 1e-12:
            return n - h0, x0 / n, x1 / n, x2 / n
        return n - h0, 0.0, 0.0, 1.0
    if kind == BOX:
        q0, q1, q2 = abs(x0) - h0, abs(x1) - h1, abs(x2) - h2
        s0 = 1.0 if x0 >= 0 else -1.0
        s1 = 1.0 if x1 >= 0 else -1.0
        s2 = 1.0 if x2 >= 0 else -1.0
        o0, o1, o2 = max(q0, 0.0), max(q1, 0.0), max(q2, 0.0)
        n_out = np.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
        if n_out > 0.0:
            return n_out, o0 * s0 / n_out, o1 * s1 / n_out, o2 * s2 / n_out
        if q0 >= q1 and q0 >= q2:  # inside: the face nearest (first of ties, as argmax)
            return q0, s0, 0.0, 0.0
        if q1 >= q2:
            return q1, 0.0, s1, 0.0
        return q2, 0.0, 0.0, s2
    # cylinder about the object's z axis: radius h0, half length h2
    rho = np.sqrt(x0 * x0 + x1 * x1)
    r0, r1 = (x0 / rho, x1 / rho) if rho > 1e-12 else (1.0, 0.0)
    a = rho - h0
    b = abs(x2) - h2
    sz = 1.0 if x2 >= 0 else -1.0
    oa, ob = max(a, 0.0), max(b, 0.0)
    n_out = np.sqrt(oa * oa + ob * ob)
    if n_out <= 0.0:
        if a > b:
            return a, r0, r1, 0.0
        return b, 0.0, 0.0, sz
    return n_out, r0 * oa / n_out, r1 * oa / n_out, sz * ob / n_out


@numba.njit(cache=True, inline="always")
def _union_point(x0, x1, x2, kinds, R, p, half, want_gradient):
    """Signed distance of the root-frame point x to the nearest primitive and, if asked,
    that primitive's root-frame gradient (0 otherwise)."""
    d, r0, r1, r2 = np.inf, 0.0, 0.0, 0.0
    for k in range(len(kinds)):
        e0, e1, e2 = x0 - p[k, 0], x1 - p[k, 1], x2 - p[k, 2]
        y0 = R[k, 0, 0] * e0 + R[k, 1, 0] * e1 + R[k, 2, 0] * e2  # y = R^T (x - p)
        y1 = R[k, 0, 1] * e0 + R[k, 1, 1] * e1 + R[k, 2, 1] * e2
        y2 = R[k, 0, 2] * e0 + R[k, 1, 2] * e1 + R[k, 2, 2] * e2
        dk, g0, g1, g2 = _local_sdf(kinds[k], y0, y1, y2, half[k, 0], half[k, 1], half[k, 2])
        if dk < d:
            d = dk
            if want_gradient:
                r0 = R[k, 0, 0] * g0 + R[k, 0, 1] * g1 + R[k, 0, 2] * g2
                r1 = R[k, 1, 0] * g0 + R[k, 1, 1] * g1 + R[k, 1, 2] * g2
                r2 = R[k, 2, 0] * g0 + R[k, 2, 1] * g1 + R[k, 2, 2] * g2
    return d, r0, r1, r2


@numba.njit(cache=True)
def union_sdf(points, kinds, R, p, half, want_gradient):
    """Distance (M,) to the nearest of the primitives (kind codes (N,), root_R_obj (N, 3, 3),
    root_p_obj (N, 3), half extents (N, 3)) and, if asked, its root-frame gradient (M, 3)."""
    M = points.shape[0]
    d = np.empty(M)
    grad = np.zeros((M, 3)) if want_gradient else np.zeros((0, 3))
    for m in range(M):
        d[m], g0, g1, g2 = _union_point(points[m, 0], points[m, 1], points[m, 2], kinds, R, p, half,
                                         want_gradient)
        if want_gradient:
            grad[m, 0], grad[m, 1], grad[m, 2] = g0, g1, g2
    return d, grad


@numba.njit(cache=True, inline="always")
def _placed_distance(JR, Jp, b, joint, local, i, field, want_gradient):
    """`_union_point` of the primitives `field` (kinds, R, p, half) at point local[i] of joint
    joint[i], placed at configuration b."""
    x0, x1, x2 = place_point(JR, Jp, b, joint[i], local, i)
    kinds, R, p, half = field
    return _union_point(x0, x1, x2, kinds, R, p, half, want_gradient)


@numba.njit(cache=True)
def tree_hinges(JR, Jp, group_joint, group_centre, group_radius, sub_start, sub_count, sub_flat, sub_joint,
                sub_centre, sub_radius, member_start, member_count, member_flat, sphere_joint, sphere_centre,
                sphere_radius, eps, kinds, R, p, half, b_out, s_out, h_out, g_out):
    """The positive hinges eps + r_s - d(c_s) of a sphere tree (groups, their sub-groups,
    their spheres: bounding spheres in joint frames, CSR member lists) against the union of
    primitives, at every configuration b of the joint frames: a group's bounding sphere is
    tested first, then those of its sub-groups, then their spheres. Writes (b, s, h,
    root-frame gradient of d) in that order into the outputs while they have room and
    returns how many there are."""
    cap = len(b_out)
    count = 0
    field = (kinds, R, p, half)
    for b in range(JR.shape[0]):
        for g in range(len(group_joint)):
            d = _placed_distance(JR, Jp, b, group_joint, group_centre, g, field, False)[0]
            if not d - group_radius[g] < eps:
                continue
            for t in range(sub_start[g], sub_start[g] + sub_count[g]):
                k = sub_flat[t]
                d = _placed_distance(JR, Jp, b, sub_joint, sub_centre, k, field, False)[0]
                if not d - sub_radius[k] < eps:
                    continue
                for u in range(member_start[k], member_start[k] + member_count[k]):
                    s = member_flat[u]
                    d, r0, r1, r2 = _placed_distance(JR, Jp, b, sphere_joint, sphere_centre, s, field, True)
                    h = eps + sphere_radius[s] - d
                    if h > 0:
                        if count < cap:
                            b_out[count], s_out[count], h_out[count] = b, s, h
                            g_out[count, 0], g_out[count, 1], g_out[count, 2] = r0, r1, r2
                        count += 1
    return count
