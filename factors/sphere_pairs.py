"""The compiled (numba) inner loop of the self-collision family: penetrating sphere pairs.

Three tests, coarse to fine: the bounding spheres of two link groups; one sphere of the
first group against the bounding sphere of the second (a "run": the pairs sharing that
sphere); then each sphere pair's hinge eps + r_a + r_b - ||c_a - c_b||. Only positive
hinges are returned. The spheres are placed one configuration at a time from the joint
frames, inside the sweep, and only those of groups in a group pair within reach.
Positions are in the root frame (metres).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from factors.arrays import remembered
from factors.placement import place_point


@dataclass(frozen=True)
class PairRuns:
    """Sphere pairs grouped by pair of link groups, then by a shared lead sphere (CSR).

    Group pair g holds runs run_start[g]:run_start[g+1]; run r tests sphere run_lead[r]
    against the bounding sphere of group run_other[r] and holds the pair indices
    members[member_start[r]:member_start[r+1]]."""

    group_pairs: np.ndarray  # (GP, 2) group indices
    group_reach: np.ndarray  # (GP,) the largest margin of its sphere pairs plus both groups' radii (m)
    run_start: np.ndarray
    run_lead: np.ndarray
    run_other: np.ndarray
    run_reach: np.ndarray  # (R,) that margin plus the lead's radius and the other group's (m)
    member_start: np.ndarray
    members: np.ndarray
    member_a: np.ndarray  # per member: the pair's spheres pairs[k, 0], pairs[k, 1] and its
    member_b: np.ndarray  # reach eps_k + r_a + r_b (m), read in the sweep's inner loop
    member_reach: np.ndarray
    group_sphere_start: np.ndarray  # CSR: the spheres of group g are
    group_spheres: np.ndarray  # group_spheres[group_sphere_start[g]:group_sphere_start[g + 1]]

    @staticmethod
    @remembered()
    def build(pairs: np.ndarray, group_of: np.ndarray, epsilon: np.ndarray, radii: np.ndarray,
              group_radius: np.ndarray) -> PairRuns:
        """From sphere pairs (E, 2), each sphere's group (S,), each pair's margin (E,), the
        spheres' radii (S,) and the groups' bounding radii (G,) (m). Kept for the last few
        (`arrays.remembered`): the problems of one robot and start build the same runs."""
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
        run_start, run_lead, run_other, member_start, members = ints
        group_eps = np.asarray(group_eps, float)
        group_reach = group_eps + group_radius[gpairs[:, 0]] + group_radius[gpairs[:, 1]]
        run_group = np.repeat(np.arange(len(gpairs)), np.diff(run_start))
        run_reach = group_eps[run_group] + radii[run_lead] + group_radius[run_other]
        a, b = (np.ascontiguousarray(pairs[members, j], np.int64) for j in (0, 1))
        reach = epsilon[members] + radii[a] + radii[b]
        order = np.argsort(group_of, kind="stable")
        start = np.searchsorted(group_of[order], np.arange(int(group_of.max(initial=-1)) + 2))
        return PairRuns(gpairs, np.ascontiguousarray(group_reach, float), run_start, run_lead, run_other,
                        np.ascontiguousarray(run_reach, float), member_start, members, a, b,
                        np.ascontiguousarray(reach, float), np.asarray(start, np.int64),
                        np.asarray(order, np.int64))


@numba.njit(cache=True, inline="always")
def _within(x, a, y, b, reach):
    """True when ||x[a] - y[b]|| < reach (squared distances: no square root)."""
    d0 = x[a, 0] - y[b, 0]
    d1 = x[a, 1] - y[b, 1]
    d2 = x[a, 2] - y[b, 2]
    return d0 * d0 + d1 * d1 + d2 * d2 < reach * reach


@numba.njit(cache=True)
def _sweep(JR, Jp, sphere_joint, sphere_local, n_moving, fixed_centres, group_joint, group_local,
           group_pairs, group_reach, run_start, run_lead, run_other, run_reach, member_start, members,
           member_a, member_b, member_reach, group_sphere_start, group_spheres, p_out, k_out, h_out, u_out):
    S, G, GP = len(sphere_joint), len(group_joint), len(group_pairs)
    c = np.empty((S, 3))  # one configuration's centres: the fixed given, the moving placed by group
    c[n_moving:] = fixed_centres
    gc = np.empty((G, 3))
    near = np.empty(GP, np.bool_)
    placed = np.empty(G, np.bool_)
    count = 0
    for p in range(JR.shape[0]):
        for g in range(G):
            gc[g, 0], gc[g, 1], gc[g, 2] = place_point(JR, Jp, p, group_joint[g], group_local, g)
        placed[:] = False
        for g in range(GP):  # the group pairs within reach; their groups' spheres are placed
            ga, gb = group_pairs[g, 0], group_pairs[g, 1]
            near[g] = _within(gc, ga, gc, gb, group_reach[g])
            if not near[g]:
                continue
            for grp in (ga, gb):
                if placed[grp]:
                    continue
                placed[grp] = True
                for i in range(group_sphere_start[grp], group_sphere_start[grp + 1]):
                    s = group_spheres[i]
                    if s < n_moving:
                        c[s, 0], c[s, 1], c[s, 2] = place_point(JR, Jp, p, sphere_joint[s], sphere_local, s)
        for g in range(GP):
            if not near[g]:
                continue
            for r in range(run_start[g], run_start[g + 1]):
                if not _within(c, run_lead[r], gc, run_other[r], run_reach[r]):
                    continue
                for m in range(member_start[r], member_start[r + 1]):
                    a, b, reach = member_a[m], member_b[m], member_reach[m]
                    if not _within(c, a, c, b, reach):
                        continue
                    if count < len(p_out):  # past the buffer: only count
                        d0, d1, d2 = c[a, 0] - c[b, 0], c[a, 1] - c[b, 1], c[a, 2] - c[b, 2]
                        dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                        p_out[count], k_out[count], h_out[count] = p, members[m], reach - dist
                        inv = 1.0 / max(dist, 1e-12)
                        u_out[count, 0], u_out[count, 1], u_out[count, 2] = d0 * inv, d1 * inv, d2 * inv
                    count += 1
    return count


@dataclass(frozen=True)
class PlacedSpheres:
    """Spheres (or bounding spheres) attached to joints: joint ids (S,) and centres (S, 3) in
    those joints' frames; the first `n_moving` move with the planned joints, the others'
    root-frame centres `fixed_centres` (S - n_moving, 3) are the same at every configuration."""

    joint: np.ndarray
    local: np.ndarray
    n_moving: int
    fixed_centres: np.ndarray

    @staticmethod
    def moving(joint: np.ndarray, local: np.ndarray) -> PlacedSpheres:
        """Every sphere placed at every configuration."""
        return PlacedSpheres(np.ascontiguousarray(joint, np.int64), np.ascontiguousarray(local, float),
                             len(joint), np.zeros((0, 3)))


def penetrating_pairs(frames: tuple[np.ndarray, np.ndarray], spheres: PlacedSpheres, groups: PlacedSpheres,
                      runs: PairRuns, capacity: int = 1024):
    """At every configuration p of the joint frames (root_R_joint (P, nj, 3, 3), root_p_joint
    (P, nj, 3)), the groups' bounding spheres placed there, then the spheres of the groups
    in a group pair within reach: the positive hinge terms of the sphere pairs `runs` was
    built from, as (p_idx, pair_idx k, h, u), u (A, 3) the unit vector from sphere
    pairs[k, 1] to pairs[k, 0] (root frame). `capacity`: the expected number of terms (one
    more sweep when there are more)."""
    args = (*frames, spheres.joint, spheres.local, spheres.n_moving, spheres.fixed_centres, groups.joint,
            groups.local, runs.group_pairs, runs.group_reach, runs.run_start, runs.run_lead, runs.run_other,
            runs.run_reach, runs.member_start, runs.members, runs.member_a, runs.member_b, runs.member_reach,
            runs.group_sphere_start, runs.group_spheres)
    while True:
        out = (np.empty(capacity, np.int64), np.empty(capacity, np.int64), np.empty(capacity),
               np.empty((capacity, 3)))
        n = _sweep(*args, *out)
        if n <= capacity:
            return tuple(a[:n] for a in out)
        capacity = n
