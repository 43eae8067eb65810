"""Uncertain obstacles: risk-aware clearance as grown geometry, and its validation by
sampling worlds.

An obstacle with `position_std` s (root frame, metres) sits at its nominal position plus an
offset delta ~ N(0, diag(s^2)). A point at signed distance d0 outside a face of outward
normal n is at d0 - n . delta once the obstacle is moved: a Gaussian of standard deviation
sigma_n = sqrt(sum_i (n_i s_i)^2). The probability of contact there, P(d0 - n . delta < 0),
is at most `delta` when d0 >= z sigma_n, z = Phi^-1(1 - delta). Along a trajectory the events
of the points near one face of a box are nested (the face moved far enough to reach the
nearest one), so the trajectory's contact probability is at most the sum of its faces'
(Boole): `risk_scene` gives each uncertain face delta / F of the budget, F the number of
faces with a standard deviation, and the trajectory as a whole keeps delta (round faces:
per point).

`risk_scene` turns that chance constraint into geometry the planner and the exact check
already handle: each face of an uncertain obstacle is moved outward by
m = max(0, z sigma_n - clearance), so keeping the scene's clearance from the grown obstacle
is keeping z sigma_n from the nominal one, at every checked configuration. Exact on a box's
faces; conservative at its edges and corners (the grown box is square there) and on round
sides (a sphere grows by its largest sigma, a cylinder's side by its largest sigma across
the axis). A face the start configuration is nearer to is grown only as far as the start
keeps the clearance: the robot is where it starts, and a plan cannot make that safer (the
`Inflation` records the bound it could keep there).

`sample_contacts` validates a trajectory: worlds drawn from the obstacles' distributions, the
exact contact test (python-fcl) in each. A world in which the start configuration itself
touches is one the robot could not be in: it is counted apart (`start_contacts`), and the
fraction is over the others.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from statistics import NormalDist

import numpy as np

from factorgraph_planner.geometry.distance_field import rpy_matrix
from factorgraph_planner.geometry.world import World
from factorgraph_planner.scene import BoxObstacle, CylinderObstacle, Scene

CAP_ROUNDS = 6  # attempts to shrink a face's growth until the start keeps the clearance


def risk_quantile(delta: float) -> float:
    """z = Phi^-1(1 - delta): standard deviations of margin for a contact probability delta."""
    if not 0 < delta < 0.5:
        raise ValueError(f"a collision risk is in (0, 0.5), got {delta}")
    return NormalDist().inv_cdf(1.0 - delta)


def face_sigmas(obs) -> dict[str, float]:
    """The standard deviation (m) of the obstacle's position along each face's normal, by face:
    a box's "x-", "x+", "y-", ... (its own axes), a cylinder's "side", "bottom", "top", a
    sphere's "surface" (the largest sigma over directions where the face is round)."""
    s = np.asarray(obs.position_std or (0.0, 0.0, 0.0), float)
    R = rpy_matrix(obs.rpy)
    along = [float(np.linalg.norm(R[:, j] * s)) for j in range(3)]  # sigma along the body's axes
    if isinstance(obs, BoxObstacle):
        return {f"{'xyz'[j]}{sign}": along[j] for j in range(3) for sign in "-+"}
    if isinstance(obs, CylinderObstacle):
        a = R[:, 2]
        across = np.diag(s**2) - np.outer(a, a) @ np.diag(s**2) - np.diag(s**2) @ np.outer(a, a)
        across += np.outer(a, a) * float(a @ np.diag(s**2) @ a)  # (I - aa') S (I - aa')
        return {"side": float(math.sqrt(max(np.linalg.eigvalsh(across).max(), 0.0))),
                "bottom": along[2], "top": along[2]}
    return {"surface": float(s.max())}


def grown(obs, margins: dict[str, float]):
    """The obstacle spec with each face moved outward by its margin (m; faces as
    `face_sigmas` names them, a missing face not moved)."""
    m = {f: float(margins.get(f, 0.0)) for f in face_sigmas(obs)}
    R = rpy_matrix(obs.rpy)
    p = np.asarray(obs.position, float)
    if isinstance(obs, BoxObstacle):
        lo = np.array([m[f"{c}-"] for c in "xyz"])
        hi = np.array([m[f"{c}+"] for c in "xyz"])
        size = tuple((np.asarray(obs.size) + lo + hi).tolist())
        position = tuple((p + R @ ((hi - lo) / 2)).tolist())
        return obs.model_copy(update={"size": size, "position": position})
    if isinstance(obs, CylinderObstacle):
        position = tuple((p + R[:, 2] * (m["top"] - m["bottom"]) / 2).tolist())
        return obs.model_copy(update={"radius": obs.radius + m["side"], "position": position,
                                      "length": obs.length + m["bottom"] + m["top"]})
    return obs.model_copy(update={"radius": obs.radius + m["surface"]})


@dataclass(frozen=True)
class Inflation:
    """How far each face of one uncertain obstacle was grown (m): `wanted` for the chance
    constraint, `granted` what the start configuration left room for, and each face's
    `sigma` (m); `bound` the contact probability its faces keep together along a trajectory
    that verifies in the grown scene (their share of `delta` unless the start kept a face
    nearer)."""

    name: str
    sigma: dict[str, float]
    wanted: dict[str, float]
    granted: dict[str, float]
    clearance: float

    @property
    def bound(self) -> float:
        """The sum over faces of Phi(-(clearance + granted) / sigma), 0 without uncertainty."""
        return float(sum(NormalDist().cdf(-(self.clearance + self.granted[f]) / s)
                         for f, s in self.sigma.items() if s > 0))

    def as_dict(self) -> dict:
        """The JSON form (report.json's `collision_risk.obstacles`)."""
        return {"name": self.name, "bound": self.bound, "sigma_m": self.sigma, "wanted_m": self.wanted,
                "granted_m": self.granted}


def _capped(world: World, obs, wanted: dict[str, float], q0: np.ndarray, keep: float) -> dict[str, float]:
    """The face margins, each no larger than `wanted`, that leave the start q0 at least
    `keep` metres from the grown obstacle: each face alone first, then all together."""
    granted = {}
    for f, w in wanted.items():
        g = w
        for _ in range(CAP_ROUNDS):
            if g <= 0:
                break
            short = keep - world.distance_to(grown(obs, {f: g}), q0)
            if short <= 0:
                break
            g = max(0.0, g - short - 1e-4)
        else:
            g = 0.0
        granted[f] = g
    for _ in range(CAP_ROUNDS):
        if not any(granted.values()) or world.distance_to(grown(obs, granted), q0) >= keep:
            return granted
        granted = {f: g / 2 for f, g in granted.items()}
    return dict.fromkeys(granted, 0.0)


def uncertain_faces(scene: Scene) -> int:
    """How many faces of the scene's obstacles have a standard deviation (`face_sigmas`)."""
    return sum(s > 0 for o in scene.obstacles if getattr(o, "position_std", None) is not None
               for s in face_sigmas(o).values())


def risk_scene(scene: Scene, world: World, faces: int | None = None) -> tuple[Scene, list[Inflation]]:
    """The scene the risk-aware planner plans in (`planning.collision_risk`): each obstacle with
    a `position_std` grown face by face (module docstring), with the growth of each face
    `Inflation`; the scene itself and no inflations without a risk or uncertain obstacle.
    `world` is the nominal scene's (the start configuration's distances); `faces` the count
    the budget is split over (default `uncertain_faces(scene)`; more where perceived models
    share it)."""
    delta = scene.planning.collision_risk
    uncertain = [o for o in scene.obstacles if getattr(o, "position_std", None) is not None]
    if delta is None or not uncertain:
        return scene, []
    # the budget split over the faces that can move (module docstring: Boole's inequality)
    faces = uncertain_faces(scene) if faces is None else faces
    z, clearance = risk_quantile(delta / max(faces, 1)), scene.planning.clearance
    q0 = np.asarray(scene.robot.start, float)
    obstacles, inflations = [], []
    for obs in scene.obstacles:
        if getattr(obs, "position_std", None) is None:
            obstacles.append(obs)
            continue
        sigma = face_sigmas(obs)
        wanted = {f: max(0.0, z * s - clearance) for f, s in sigma.items()}
        keep = min(clearance, world.distance_to(obs, q0))
        granted = _capped(world, obs, wanted, q0, keep)
        obstacles.append(grown(obs, granted))
        inflations.append(Inflation(obs.name, sigma, wanted, granted, clearance))
    return scene.model_copy(update={"obstacles": obstacles}), inflations


@dataclass
class ContactEstimate:
    """Contacts of one trajectory over sampled worlds: of `worlds` drawn, `start_contacts`
    had the start configuration already touching (counted apart); of the others,
    `contacts` touched somewhere along the trajectory (`by_obstacle`: which obstacle)."""

    worlds: int
    start_contacts: int
    contacts: int
    by_obstacle: dict[str, int] = field(default_factory=dict)
    seed: int = 0

    @property
    def fraction(self) -> float:
        """contacts / (worlds - start_contacts)."""
        n = self.worlds - self.start_contacts
        return self.contacts / n if n else 0.0

    def interval(self, confidence: float = 0.95) -> tuple[float, float]:
        """The Wilson score interval of `fraction` at `confidence`."""
        n = self.worlds - self.start_contacts
        if n == 0:
            return 0.0, 1.0
        zq = NormalDist().inv_cdf(0.5 + confidence / 2)
        p = self.fraction
        centre = (p + zq**2 / (2 * n)) / (1 + zq**2 / n)
        half = zq * math.sqrt(p * (1 - p) / n + zq**2 / (4 * n * n)) / (1 + zq**2 / n)
        return max(0.0, centre - half), min(1.0, centre + half)

    def as_dict(self) -> dict:
        """The JSON form (`fgplan risk`'s risk.json)."""
        lo, hi = self.interval()
        return {"worlds": self.worlds, "start_contacts": self.start_contacts, "contacts": self.contacts,
                "contact_fraction": self.fraction, "interval_95": [lo, hi], "by_obstacle": self.by_obstacle,
                "seed": self.seed}


def sample_offsets(world: World, count: int, seed: int) -> dict[str, np.ndarray]:
    """Position offsets (count, 3) in metres of each obstacle of `world` with a position
    covariance (`ObstacleModel.position_cov`), by name: N(0, cov), reproducible by `seed`."""
    rng = np.random.default_rng(seed)
    out = {}
    for model in world.obstacles:
        if model.position_cov is None:
            continue
        values, vectors = np.linalg.eigh(model.position_cov)
        root = vectors * np.sqrt(np.clip(values, 0.0, None))
        out[model.name] = rng.standard_normal((count, 3)) @ root.T
    return out


def uncertain_obstacles(world: World) -> list[str]:
    """The names of `world`'s obstacles with a position covariance."""
    return [m.name for m in world.obstacles if m.position_cov is not None]


def sample_contacts(world: World, q: np.ndarray, count: int, seed: int = 0,
                    max_step: float = 0.0025) -> ContactEstimate:
    """Contacts of the trajectory q (N, n) (scene joint order, its first row the start) over
    `count` worlds drawn about `world`, each of its uncertain obstacles (a scene obstacle's
    `position_std`, a perceived one's covariance) moved by its sampled offset
    (`sample_offsets`). Exact: the trajectory is densified until no link's bounding
    sphere moves more than `max_step` m a step; a configuration whose link is farther from
    the nominal obstacle than the offset's length cannot touch the moved one (a translation
    moves every distance by at most its length), the others are tested with fcl."""
    if count < 1:
        raise ValueError(f"count must be at least 1, got {count}")
    offsets = sample_offsets(world, count, seed)
    Q = world.dense_configurations(np.asarray(q, float), max_step)
    touched = {name: np.zeros(count, bool) for name in offsets}
    at_start = np.zeros(count, bool)
    for name, off in offsets.items():
        length = np.linalg.norm(off, axis=1)
        b_idx, i_idx, d = world.obstacle_link_distances(Q, name, float(length.max()))
        order = np.argsort(d, kind="stable")  # the nearest pairs first: a contact is found soonest
        b_idx, i_idx, d = b_idx[order].tolist(), i_idx[order].tolist(), d[order]
        for w in np.flatnonzero(length > (d.min() if len(d) else np.inf)).tolist():
            pairs = [(b, i) for b, i, di in zip(b_idx, i_idx, d) if di < length[w]]
            if any(world.link_touches_moved(Q[b], i, name, off[w]) for b, i in pairs):
                touched[name][w] = True
                start = [i for b, i in pairs if b == 0]
                at_start[w] |= any(world.link_touches_moved(Q[0], i, name, off[w]) for i in start)
    free = ~at_start
    any_contact = np.zeros(count, bool)
    for t in touched.values():
        any_contact |= t
    return ContactEstimate(count, int(at_start.sum()), int((any_contact & free).sum()),
                           {name: int((t & free).sum()) for name, t in touched.items()}, seed)
