"""Automatic, conservative sphere approximation of the links moved by the planned joints.

Each link's collision mesh is covered by a few spheres: centres from k-means on points
sampled on its surface, each radius the distance to the farthest mesh vertex or surface
sample (4000 per link) assigned to that centre, so every vertex and the faces between
them lie inside the spheres (vertex coverage 1 by construction, checked and reported).
The overshoot (how far a sphere pokes out of the link's convex hull) is measured on points
sampled on the sphere surfaces, as the largest offset beyond the hull's face planes.
Results are cached on disk, keyed by the model's fingerprint, the link set and the
fitting parameters.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from factorgraph_planner.paths import cache_file
from factorgraph_planner.robot.model import LinkGeometry, Robot

if TYPE_CHECKING:  # the fitting's own libraries are imported when a fit runs (a cache miss)
    import trimesh

_VERSION = 4


@dataclass(frozen=True)
class BodySpheres:
    """Spheres in the frames of the reduced model's joints (metres).

    `joint_ids[s]` carries sphere s, `centres[s]` is its centre in that joint's frame,
    `radii[s]` its radius, `links[s]` the link it covers.
    """

    joint_ids: np.ndarray
    centres: np.ndarray
    radii: np.ndarray
    links: tuple[str, ...]
    coverage: float  # fraction of mesh vertices inside at least one sphere
    max_overshoot_m: float  # largest distance of a sphere surface point outside the hull

    def __len__(self) -> int:
        return len(self.radii)


def _fit_link(mesh: trimesh.Trimesh, max_radius: float, rng: np.random.Generator):
    """Sphere centres and radii (joint frame, m) covering the mesh's vertices and surface
    samples, the fewest k-means centres whose largest radius is below `max_radius`."""
    from scipy.cluster.vq import kmeans2
    from scipy.spatial import cKDTree

    vertices = np.asarray(mesh.vertices)
    samples = np.vstack([mesh.sample(4000, seed=int(rng.integers(1 << 31))), vertices])
    k = max(1, int(np.ceil(np.max(mesh.extents) / (1.6 * max_radius))))
    best = None
    for _ in range(16):
        if k == 1:
            centres = samples.mean(axis=0, keepdims=True)
        else:
            centres, _ = kmeans2(samples, k, minit="++", seed=int(rng.integers(1 << 31)))
        # every vertex and every surface sample inside its nearest centre's sphere: the
        # spheres cover the faces too, not only their corners
        owner = cKDTree(centres).query(samples)[1]
        radii = np.zeros(len(centres))
        np.maximum.at(radii, owner, np.linalg.norm(samples - centres[owner], axis=1))
        used = np.bincount(owner, minlength=len(centres)) > 0
        centres, radii = centres[used], radii[used]
        if best is None or radii.max() < best[1].max():
            best = (centres, radii)
        if radii.max() <= max_radius:
            break
        k = int(np.ceil(k * 1.25))
    return best


def _overshoot(mesh: trimesh.Trimesh, centres: np.ndarray, radii: np.ndarray) -> float:
    """Largest distance of a sphere-surface point beyond the link hull's face planes (m)."""
    import trimesh
    from scipy.spatial import ConvexHull

    hull = ConvexHull(np.asarray(mesh.vertices))
    unit = trimesh.creation.icosphere(subdivisions=2).vertices
    pts = (centres[:, None, :] + radii[:, None, None] * unit[None]).reshape(-1, 3)
    offsets = pts @ hull.equations[:, :3].T + hull.equations[:, 3]
    return float(max(0.0, offsets.max(axis=1).max()))


def fit_body_spheres(
    robot: Robot,
    links: list[LinkGeometry] | None = None,
    max_radius: float = 0.045,
    use_cache: bool = True,
) -> BodySpheres:
    """Fit (or load from the cache) spheres covering every vertex of `links`.

    Default links: all links moved by the planned joints. `max_radius` (metres) bounds the
    sphere size; a link gets more spheres until its largest is below it (or 12 tries).
    """
    links = robot.moving_links if links is None else links
    key = [_VERSION, robot.fingerprint, [lk.name for lk in links], max_radius]
    path = cache_file("spheres", key, ".json")
    if use_cache and path.is_file():
        raw = json.loads(path.read_text())
        return BodySpheres(
            np.array(raw["joint_ids"], dtype=int),
            np.array(raw["centres"]),
            np.array(raw["radii"]),
            tuple(raw["links"]),
            raw["coverage"],
            raw["max_overshoot_m"],
        )
    rng = np.random.default_rng(7)
    joint_ids, centres, radii, names = [], [], [], []
    inside, total, overshoot = 0, 0, 0.0
    for link in links:
        c, r = _fit_link(link.mesh, max_radius, rng)
        v = link.vertices
        d = np.linalg.norm(v[:, None, :] - c[None], axis=2) - r[None]
        inside += int((d.min(axis=1) <= 1e-9).sum())
        total += len(v)
        overshoot = max(overshoot, _overshoot(link.mesh, c, r))
        joint_ids += [link.joint_id] * len(r)
        centres.append(c)
        radii.append(r)
        names += [link.name] * len(r)
    spheres = BodySpheres(
        np.array(joint_ids, dtype=int),
        np.vstack(centres),
        np.concatenate(radii),
        tuple(names),
        inside / max(total, 1),
        overshoot,
    )
    path.write_text(
        json.dumps(
            {
                "joint_ids": spheres.joint_ids.tolist(),
                "centres": spheres.centres.tolist(),
                "radii": spheres.radii.tolist(),
                "links": list(spheres.links),
                "coverage": spheres.coverage,
                "max_overshoot_m": spheres.max_overshoot_m,
            }
        )
    )
    return spheres


def self_collision_sphere_pairs(
    spheres: BodySpheres,
    link_pairs: list[tuple[str, str]],
    kin,
    lower: np.ndarray,
    upper: np.ndarray,
    margin: float = 0.05,
    samples: int = 1500,
    cache_key: str | None = None,
) -> np.ndarray:
    """Sphere index pairs (a, b) of the given link pairs that can come within `margin`
    metres of touching somewhere in the joint limits (checked on random configurations).
    Cached on disk under `cache_key` (with the link pairs) when one is given."""
    path = None
    if cache_key is not None:
        digest = hashlib.sha1(spheres.centres.tobytes() + spheres.radii.tobytes()).hexdigest()
        path = cache_file("selfpairs", [_VERSION, cache_key, digest, sorted(map(list, link_pairs)), margin,
                                        samples], ".npy")
        if path.is_file():
            return np.load(path)
    link_of = np.array(spheres.links)
    wanted = {tuple(p) for p in link_pairs} | {tuple(reversed(p)) for p in link_pairs}
    cand = [
        (a, b)
        for a in range(len(spheres))
        for b in range(a + 1, len(spheres))
        if (link_of[a], link_of[b]) in wanted
    ]
    if not cand:
        return np.zeros((0, 2), dtype=int)
    cand = np.array(cand)
    rng = np.random.default_rng(3)
    Q = rng.uniform(lower, upper, size=(samples, len(lower)))
    keep = np.zeros(len(cand), dtype=bool)
    for chunk in np.array_split(Q, max(1, samples // 500)):
        c = kin.point_positions(chunk, spheres.joint_ids, spheres.centres)
        gap = (
            np.linalg.norm(c[:, cand[:, 0]] - c[:, cand[:, 1]], axis=2)
            - spheres.radii[cand[:, 0]]
            - spheres.radii[cand[:, 1]]
        )
        keep |= (gap < margin).any(axis=0)
    if path is not None:
        np.save(path, cand[keep])
    return cand[keep]
