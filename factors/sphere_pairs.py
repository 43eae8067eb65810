"""The compiled (numba) inner loop of the self-collision family: penetrating sphere pairs.

Three tests, coarse to fine: the bounding spheres of two link groups; one sphere of the
first group against the bounding sphere of the second (a "run": the pairs sharing that
sphere); then each sphere pair's hinge eps + r_a + r_b - ||c_a - c_b||. Only positive
hinges are returned. Positions are in the root frame (metres).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np


@dataclass(frozen=True)
class PairRuns:
    """Sphere pairs grouped by pair of link groups, then by a shared lead sphere (CSR).

    Group pair g holds runs run_start[g]:run_start[g+1]; run r tests sphere run_lead[r]
    against the bounding sphere of group run_other[r] and holds the pair indices
    members[member_start[r]:member_start[r+1]]."""

    group_pairs: np.ndarray  # (GP, 2) group indices
    group_eps: np.ndarray  # (GP,) the largest margin of the group pair's sphere pairs
    run_start: np.ndarray
    run_lead: np.ndarray
    run_other: np.ndarray
    member_start: np.ndarray
    members: np.ndarray

    @staticmethod
    def build(pairs: np.ndarray, group_of: np.ndarray, epsilon: np.ndarray) -> PairRuns:
        """From sphere pairs (E, 2), each sphere's group (S,) and each pair's margin (E,)."""
        gpair = np.sort(group_of[pairs], axis=1)
        group_pairs, pair_group = np.unique(gpair.reshape(-1, 2), axis=0, return_inverse=True)
        pair_group = pair_group.ravel()
        run_start, run_lead, run_other, member_start, members, group_eps = [0], [], [], [0], [], []
        for g, (ga, gb) in enumerate(group_pairs):
            ks = np.flatnonzero(pair_group == g)
            group_eps.append(epsilon[ks].max())
            a_in_ga = group_of[pairs[ks, 0]] == ga
            lead = np.where(a_in_ga, pairs[ks, 0], pairs[ks, 1])
            for s in np.unique(lead):
                run_lead.append(s)
                run_other.append(gb if group_of[s] == ga else ga)
                members.extend(ks[lead == s])
                member_start.append(len(members))
            run_start.append(len(run_lead))
        ints = [np.asarray(v, np.int64) for v in (run_start, run_lead, run_other, member_start, members)]
        gpairs = np.ascontiguousarray(group_pairs, np.int64).reshape(-1, 2)
        return PairRuns(gpairs, np.asarray(group_eps, float), *ints)


@numba.njit(cache=True, inline="always")
def _within(x, p, a, y, q, b, reach):
    """True when ||x[p, a] - y[q, b]|| < reach (squared distances: no square root)."""
    d0 = x[p, a, 0] - y[q, b, 0]
    d1 = x[p, a, 1] - y[q, b, 1]
    d2 = x[p, a, 2] - y[q, b, 2]
    return d0 * d0 + d1 * d1 + d2 * d2 < reach * reach


@numba.njit(cache=True)
def _sweep(c, gc, group_radius, radii, pairs, eps, group_pairs, group_eps, run_start, run_lead, run_other,
           member_start, members, p_out, k_out, h_out, u_out):
    count = 0
    for p in range(c.shape[0]):
        for g in range(len(group_pairs)):
            ga, gb = group_pairs[g, 0], group_pairs[g, 1]
            if not _within(gc, p, ga, gc, p, gb, group_eps[g] + group_radius[ga] + group_radius[gb]):
                continue
            for r in range(run_start[g], run_start[g + 1]):
                s, og = run_lead[r], run_other[r]
                if not _within(c, p, s, gc, p, og, group_eps[g] + radii[s] + group_radius[og]):
                    continue
                for m in range(member_start[r], member_start[r + 1]):
                    k = members[m]
                    a, b = pairs[k, 0], pairs[k, 1]
                    reach = eps[k] + radii[a] + radii[b]
                    if not _within(c, p, a, c, p, b, reach):
                        continue
                    if count < len(p_out):  # past the buffer: only count
                        d0, d1, d2 = c[p, a, 0] - c[p, b, 0], c[p, a, 1] - c[p, b, 1], c[p, a, 2] - c[p, b, 2]
                        dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                        p_out[count], k_out[count], h_out[count] = p, k, reach - dist
                        inv = 1.0 / max(dist, 1e-12)
                        u_out[count, 0], u_out[count, 1], u_out[count, 2] = d0 * inv, d1 * inv, d2 * inv
                    count += 1
    return count


def penetrating_pairs(c: np.ndarray, gc: np.ndarray, group_radius: np.ndarray, radii: np.ndarray,
                      pairs: np.ndarray, eps: np.ndarray, runs: PairRuns, capacity: int = 1024):
    """At every point p, from sphere centres c (P, S, 3) and group bounding-sphere centres
    gc (P, G, 3): the positive hinge terms as (p_idx, pair_idx, h, u), u (A, 3) the unit
    vector from sphere pairs[k, 1] to pairs[k, 0]. `capacity`: the expected number of
    terms (one more sweep when there are more)."""
    args = (c, gc, group_radius, radii, pairs, eps, runs.group_pairs, runs.group_eps, runs.run_start,
            runs.run_lead, runs.run_other, runs.member_start, runs.members)
    while True:
        out = (np.empty(capacity, np.int64), np.empty(capacity, np.int64), np.empty(capacity),
               np.empty((capacity, 3)))
        n = _sweep(*args, *out)
        if n <= capacity:
            return tuple(a[:n] for a in out)
        capacity = n
