"""Compiled (numba) signed distances of unions of boxes, spheres and cylinders.

One loop over points and primitives: the obstacle factor asks for thousands of sphere
centres per pass, and numpy's per-primitive temporaries cost more than the arithmetic.
Distances in metres (negative inside), gradients unit vectors in the root frame.
`distance_field.PrimitiveField` is the public interface.
"""

from __future__ import annotations

import numba
import numpy as np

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


@numba.njit(cache=True)
def union_sdf(points, kinds, R, p, half, want_gradient):
    """Distance (M,) to the nearest of the primitives (kind codes (N,), root_R_obj (N, 3, 3),
    root_p_obj (N, 3), half extents (N, 3)) and, if asked, its root-frame gradient (M, 3)."""
    M, N = points.shape[0], len(kinds)
    d = np.full(M, np.inf)
    grad = np.zeros((M, 3)) if want_gradient else np.zeros((0, 3))
    for m in range(M):
        for k in range(N):
            e0, e1, e2 = points[m, 0] - p[k, 0], points[m, 1] - p[k, 1], points[m, 2] - p[k, 2]
            x0 = R[k, 0, 0] * e0 + R[k, 1, 0] * e1 + R[k, 2, 0] * e2  # x = R^T (point - p)
            x1 = R[k, 0, 1] * e0 + R[k, 1, 1] * e1 + R[k, 2, 1] * e2
            x2 = R[k, 0, 2] * e0 + R[k, 1, 2] * e1 + R[k, 2, 2] * e2
            dk, g0, g1, g2 = _local_sdf(kinds[k], x0, x1, x2, half[k, 0], half[k, 1], half[k, 2])
            if dk < d[m]:
                d[m] = dk
                if want_gradient:
                    for i in range(3):
                        grad[m, i] = R[k, i, 0] * g0 + R[k, i, 1] * g1 + R[k, i, 2] * g2
    return d, grad
