"""Compiled (numba) prefilters of the exact check (`world.World.check`).

The self-collision test first keeps the configurations where two links' bounding spheres
overlap; for the hundreds of link pairs at the thousand-odd dense configurations of a
trajectory, numpy's gathers of (B, pairs, 3) centre differences cost 10 ms a check, the
loop here a fraction of it; then those where some two of the links' slab spheres meet
(`slabs_meet`). Metres, root frame.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def overlapping_pairs(centres: np.ndarray, a: np.ndarray, b: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """near (B, M): True where the bounding spheres of links a[m] and b[m] overlap at
    configuration k, ||c_a - c_b|| < reach[m] (the sum of their radii); centres (B, L, 3)."""
    B, M = centres.shape[0], len(a)
    near = np.empty((B, M), np.bool_)
    for k in range(B):
        for m in range(M):
            ia, ib = a[m], b[m]
            d0 = centres[k, ia, 0] - centres[k, ib, 0]
            d1 = centres[k, ia, 1] - centres[k, ib, 1]
            d2 = centres[k, ia, 2] - centres[k, ib, 2]
            near[k, m] = d0 * d0 + d1 * d1 + d2 * d2 < reach[m] * reach[m]
    return near


@numba.njit(cache=True)
def relative_motion(R: np.ndarray, p: np.ndarray, ja: int, jb: int, centre: np.ndarray,
                    radius: float) -> np.ndarray:
    """(B,) an upper bound (m) on how far any point of a link on joint ja (its bounding
    sphere: `centre` in ja's frame, `radius`) has moved relative to joint jb's frame from
    the first of B configurations (joint frames R (B, J, 3, 3), p (B, J, 3)) to each: per
    step, the displacement of the sphere's centre in jb's frame plus the angle of ja's
    rotation relative to jb times the radius (|(R' - R) v| <= angle * |v|), summed."""
    B = R.shape[0]
    out = np.zeros(B)
    prev_c = np.empty(3)
    prev_R = np.empty((3, 3))
    cur_c = np.empty(3)
    cur_R = np.empty((3, 3))
    for k in range(B):
        # b_R_a = Rb^T Ra and the centre in b's frame, Rb^T (p_a + Ra c - p_b)
        for i in range(3):
            w = p[k, ja, i] - p[k, jb, i]
            for m in range(3):
                w += R[k, ja, i, m] * centre[m]
            cur_c[i] = w  # root-frame offset, rotated below
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for m in range(3):
                    acc += R[k, jb, m, i] * R[k, ja, m, j]
                cur_R[i, j] = acc
        c0 = R[k, jb, 0, 0] * cur_c[0] + R[k, jb, 1, 0] * cur_c[1] + R[k, jb, 2, 0] * cur_c[2]
        c1 = R[k, jb, 0, 1] * cur_c[0] + R[k, jb, 1, 1] * cur_c[1] + R[k, jb, 2, 1] * cur_c[2]
        c2 = R[k, jb, 0, 2] * cur_c[0] + R[k, jb, 1, 2] * cur_c[1] + R[k, jb, 2, 2] * cur_c[2]
        cur_c[0], cur_c[1], cur_c[2] = c0, c1, c2
        if k > 0:
            trace = 0.0  # trace(prev^T cur) = sum of the elementwise products
            for i in range(3):
                for j in range(3):
                    trace += prev_R[i, j] * cur_R[i, j]
            cos = min(max((trace - 1.0) / 2.0, -1.0), 1.0)
            d0, d1, d2 = cur_c[0] - prev_c[0], cur_c[1] - prev_c[1], cur_c[2] - prev_c[2]
            out[k] = out[k - 1] + np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) + np.arccos(cos) * radius
        prev_c[:] = cur_c
        prev_R[:, :] = cur_R
    return out


@numba.njit(cache=True)
def slabs_meet(R: np.ndarray, p: np.ndarray, ja: int, jb: int, centres_a: np.ndarray, radii_a: np.ndarray,
               centres_b: np.ndarray, radii_b: np.ndarray, ks: np.ndarray) -> np.ndarray:
    """(len(ks),) True at the configurations ks where some sphere of link a (centres_a (Sa, 3)
    in joint ja's frame, radii_a) meets some sphere of link b (joint jb's): their centres'
    distance minus both radii <= 0; joint frames R (B, J, 3, 3), p (B, J, 3)."""
    Sa, Sb = len(radii_a), len(radii_b)
    out = np.zeros(len(ks), np.bool_)
    ca = np.empty((Sa, 3))
    cb = np.empty((Sb, 3))
    for n in range(len(ks)):
        k = ks[n]
        for s in range(Sa):
            for i in range(3):
                ca[s, i] = (p[k, ja, i] + R[k, ja, i, 0] * centres_a[s, 0] + R[k, ja, i, 1] * centres_a[s, 1]
                            + R[k, ja, i, 2] * centres_a[s, 2])
        for s in range(Sb):
            for i in range(3):
                cb[s, i] = (p[k, jb, i] + R[k, jb, i, 0] * centres_b[s, 0] + R[k, jb, i, 1] * centres_b[s, 1]
                            + R[k, jb, i, 2] * centres_b[s, 2])
        met = False
        for s in range(Sa):
            for t in range(Sb):
                d0, d1, d2 = ca[s, 0] - cb[t, 0], ca[s, 1] - cb[t, 1], ca[s, 2] - cb[t, 2]
                if np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - radii_a[s] - radii_b[t] <= 0.0:
                    met = True
                    break
            if met:
                break
        out[n] = met
    return out
