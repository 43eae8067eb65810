"""What is new in a depth frame: the points off a static scene's model, the robot's own
removed at its current configuration, clustered and modelled as boxes, and tracked from
frame to frame (appeared, moved with a velocity, gone); and the static scene's obstacles
that went. The reactive run's sensing loop (`sim.sensing`) hands what changed to the
replanner.

Per frame only the image's changed region is looked at (`DepthBackground`: the pixels
nearer than the static background of the first frames). The static scene (table and the
objects on it at the start) is also perceived once from the first frame
(`pipeline.perceive`), and its grid SDF answers for the changed points in one vectorized
lookup. A point is new when it is more than `ChangeParams.threshold` from the static model,
above the table, inside the workspace and not within `robot_margin` of the robot's body
spheres at the frame's configuration. New points are clustered (one per voxel, neighbours
within `link` m, scipy's k-d tree and connected components) and each cluster of at least
`min_points` becomes an axis-aligned box of its points in the root frame; one that rests on
the table reaches down to it (a single view sees an object's top and front; what is under
them is taken as occupied, as the one-shot models do), one hanging above it reaches away
from the camera. A static obstacle whose pixels are seen through is gone (`StaticWatch`).
Root frame, metres.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from factorgraph_planner.scene import BoxObstacle

# a box is no thinner than this (m): the camera sees a face of it, not its depth
MIN_EXTENT = 0.02
RESTING = 0.03  # m: a cluster this close to the table stands on it
TRIM = 1.0  # percent of a cluster's points left out at either end of each axis of its box


@dataclass(frozen=True)
class ChangeParams:
    """How new points are told from the static scene and grouped (metres, counts)."""

    threshold: float = 0.02  # off the static model: 4-5 sigma of the default noise at 1.2 m
    robot_margin: float = 0.02  # beyond the body spheres' surfaces
    link: float = 0.02  # neighbours in one cluster
    min_points: int = 20  # a smaller cluster is noise (a handful of outliers per frame)
    voxel: float = 0.01  # new points are thinned to one per voxel before clustering
    match: float = 0.05  # a cluster within this of a tracked obstacle's centre is that obstacle
    moved: float = 0.01  # it moved when its centre did more than this
    confirm: int = 2  # frames a new cluster must be seen in a row before it is an obstacle
    forget: int = 3  # frames a tracked obstacle may go unseen before it is gone
    # s: a moving obstacle is handed on as the box it sweeps this far ahead at its speed (the
    # answer's latency, 0.2 s, and the next move's report, about 0.1 s at 0.1 m/s, with room)
    lead: float = 0.4


@dataclass
class FrameChange:
    """One frame's new points and their clusters' boxes (root frame)."""

    points: int  # valid points of the frame
    new_points: int  # off the static model, not the robot's
    boxes: list[tuple[np.ndarray, np.ndarray]]  # (centre (3,), size (3,)) per cluster


class ChangeDetector:
    """New points against a static model: `static_distance` maps points (M, 3) to their
    distance (M,) from the static scene's surfaces (a `GridSDF.distance`); `plane` the table
    (a, b, c, d, unit normal up); `workspace` (lower, upper) corners; `body` a function of
    a configuration giving the robot's body sphere centres (S, 3) and radii (S,)."""

    def __init__(self, static_distance, plane: np.ndarray, workspace, body,
                 params: ChangeParams | None = None, camera: np.ndarray | None = None):
        self.static_distance = static_distance
        self.plane = np.asarray(plane, float)
        self.lower, self.upper = (np.asarray(c, float) for c in workspace)
        self.body = body
        self.params = params or ChangeParams()
        self.camera = None if camera is None else np.asarray(camera, float)

    def new_points(self, points: np.ndarray, q: np.ndarray, every: bool = False):
        """The points (K, 3) of a frame's points (M, 3, finite) that are new: inside the
        workspace, above the table, off the static model, away from the robot at
        configuration q; one per voxel. With `every`, also every new point (P, 3) and the
        index (P,) of its voxel's point among the K."""
        prm = self.params
        x, y, z = points.T  # (a cloud's points are finite: `Cloud` keeps the valid ones)
        lo, hi = self.lower, self.upper
        keep = (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1]) & (z >= lo[2]) & (z <= hi[2])
        p = points[keep]
        p = p[p @ self.plane[:3] + self.plane[3] > prm.threshold / 2]
        p = p[self.static_distance(p) > prm.threshold]
        voxel_of = np.arange(len(p))
        if len(p):  # one point per voxel: the robot's own points are most of what is left
            keys = np.floor(p / prm.voxel).astype(np.int64)
            keys = (keys[:, 0] * 1_000_003 + keys[:, 1]) * 1_000_033 + keys[:, 2]  # one int64 per voxel
            _, first, voxel_of = np.unique(keys, return_index=True, return_inverse=True)
            order = np.argsort(first)  # the voxels in the order of their first point
            rank = np.empty_like(order)
            rank[order] = np.arange(len(order))
            thinned, voxel_of = p[first[order]], rank[voxel_of.reshape(-1)]
        else:
            thinned = p
        if len(thinned):  # the robot at q: every point within a body sphere (grown by the margin)
            near = within_spheres(thinned, *self.body(q), prm.robot_margin)
            renumber = np.cumsum(~near) - 1
            p, voxel_of = p[~near[voxel_of]], renumber[voxel_of[~near[voxel_of]]]
            thinned = thinned[~near]
        return (thinned, p, voxel_of) if every else thinned

    def frame(self, points: np.ndarray, q: np.ndarray) -> FrameChange:
        """The frame's `FrameChange`: its new points clustered into boxes (clustered one per
        voxel, each box from every new point of its voxels). A box that meets the robot's
        body spheres at q took in some of the arm's own points beside it (the spheres do not
        fit the arm exactly): it is made again from its points beyond twice the margin."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components
        from scipy.spatial import cKDTree

        prm = self.params
        new, every, voxel_of = self.new_points(points, q, every=True)
        boxes = []
        if len(new) >= prm.min_points:
            pairs = cKDTree(new).query_pairs(prm.link, output_type="ndarray")
            graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(new),) * 2)
            _, labels = connected_components(graph, directed=False)
            point_labels = labels[voxel_of]
            centres, radii = self.body(q)
            for lab in np.unique(labels):
                if (labels == lab).sum() >= prm.min_points:
                    box = self._box(every[point_labels == lab])
                    if _touches(box, centres, radii):  # the arm's own points next to it joined it
                        cluster = every[point_labels == lab]
                        gap = np.linalg.norm(cluster[:, None] - centres[None], axis=2) - radii[None]
                        cluster = cluster[gap.min(axis=1) > 2 * prm.robot_margin]
                        if len(cluster) < prm.min_points:
                            continue
                        box = self._box(cluster)
                    boxes.append(box)
        return FrameChange(len(points), len(new), boxes)

    def _box(self, cluster: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The axis-aligned box (centre, size) of a cluster's points (`TRIM` % cut at either
        end of each axis: the sensor's stray returns, not the object's extent); one whose
        lowest point is within `RESTING` of the table plane stands on it, and reaches down to
        it (root z up). One that does not (a thing held or hanging above the table) shows the
        camera only its near side: with the camera's position known, its box reaches away
        from the camera until its far side is as far behind its nearest point, along the
        camera's ray, as the cluster is wide across it (a body about as deep as it is wide: a
        sphere's cap becomes the sphere, within the sensor's noise)."""
        lo, hi = np.percentile(cluster, [TRIM, 100 - TRIM], axis=0)  # a few stray returns left out
        a, b, c, d = self.plane
        centre_xy = (lo[:2] + hi[:2]) / 2
        table_z = -(a * centre_xy[0] + b * centre_xy[1] + d) / c
        if lo[2] - table_z < RESTING:
            lo[2] = min(lo[2], table_z)
        elif self.camera is not None:
            ray = (lo + hi) / 2 - self.camera
            ray /= np.linalg.norm(ray)
            across = np.linalg.svd(np.eye(3) - np.outer(ray, ray))[0][:, :2]  # two axes across the ray
            along, side = cluster @ ray, cluster @ across
            front, back = np.percentile(along, [TRIM, 100 - TRIM])
            wide = float(np.ptp(np.percentile(side, [TRIM, 100 - TRIM], axis=0), axis=0).max())
            reach = max(0.0, front + wide - back) * ray  # its far side as far behind its front as it is wide
            lo, hi = np.minimum(lo, lo + reach), np.maximum(hi, hi + reach)
        size = np.maximum(hi - lo, MIN_EXTENT)
        return (lo + hi) / 2, size


def within_spheres(points: np.ndarray, centres: np.ndarray, radii: np.ndarray, margin: float) -> np.ndarray:
    """(M,) whether each point (M, 3) lies within `margin` m of any sphere (centres (S, 3),
    radii (S,)): the robot's own points (scipy's k-d tree of the points, one ball query per
    sphere)."""
    from scipy.spatial import cKDTree

    hits = cKDTree(points).query_ball_point(centres, radii + margin, return_sorted=False)
    near = np.zeros(len(points), bool)
    near[np.fromiter((i for h in hits for i in h), np.int64)] = True
    return near


def _touches(box: tuple[np.ndarray, np.ndarray], centres: np.ndarray, radii: np.ndarray) -> bool:
    """Whether an axis-aligned box (centre, size) meets any of the spheres (S, 3), (S,)."""
    centre, size = box
    outside = np.maximum(np.abs(centres - centre) - size / 2, 0.0)
    return bool((np.linalg.norm(outside, axis=1) < radii).any())


@dataclass
class Tracked:
    """An obstacle the tracker follows: its box (centre, size, root frame, m), the frames
    it was seen in a row (`seen`) and missed in a row (`missed`), and whether it was handed
    on (`confirmed`)."""

    name: str
    centre: np.ndarray
    size: np.ndarray
    seen: int = 1
    missed: int = 0
    confirmed: bool = False
    reported_centre: np.ndarray | None = None
    reported_t: float | None = None  # s: when it was last handed on
    velocity: np.ndarray | None = None  # m/s, from its moves' reports; None: not seen moving


@dataclass
class TrackUpdate:
    """What changed in one frame: obstacles to add (specs), to remove (names), moved ones
    appear in both (removed by name, added again at their new place)."""

    add: list[BoxObstacle] = field(default_factory=list)
    remove: list[str] = field(default_factory=list)

    def __bool__(self) -> bool:
        return bool(self.add or self.remove)


class ObstacleTracker:
    """Boxes from frame to frame: a cluster near a tracked box's centre is that box (moved
    when its centre did more than `moved`); a cluster seen `confirm` frames in a row becomes
    an obstacle; an obstacle unseen `forget` frames in a row is gone.

    With the frames' times given, a box that moved has a velocity (its displacement since
    the last report over the time since, averaged with the last estimate), and is handed on
    as the box it sweeps over the next `lead` seconds at that velocity, so the plan keeps
    clear of where it will be by the time the answer runs; one that has not moved for twice
    `lead` is handed on again at rest."""

    def __init__(self, params: ChangeParams | None = None, prefix: str = "seen"):
        self.params = params or ChangeParams()
        self.prefix = prefix
        self.tracked: list[Tracked] = []
        self._count = 0

    def step(self, boxes: list[tuple[np.ndarray, np.ndarray]], t: float | None = None) -> TrackUpdate:
        """Take one frame's boxes (seen at time t, s); return what the planner must change."""
        prm, upd = self.params, TrackUpdate()
        unmatched = list(range(len(boxes)))
        for tr in self.tracked:
            dists = [np.linalg.norm(boxes[i][0] - tr.centre) for i in unmatched]
            if dists and min(dists) <= prm.match:
                i = unmatched.pop(int(np.argmin(dists)))
                tr.centre, tr.size = boxes[i]
                tr.seen, tr.missed = tr.seen + 1, 0
            else:
                tr.missed += 1
        for i in unmatched:
            self._count += 1
            self.tracked.append(Tracked(f"{self.prefix}{self._count}", *boxes[i]))
        kept = []
        for tr in self.tracked:
            if tr.missed >= prm.forget:
                if tr.confirmed:
                    upd.remove.append(tr.name)
                continue
            kept.append(tr)
            if not tr.confirmed and tr.seen >= prm.confirm:
                tr.confirmed, tr.reported_centre, tr.reported_t = True, tr.centre.copy(), t
                upd.add.append(self._spec(tr))
            elif tr.confirmed and np.linalg.norm(tr.centre - tr.reported_centre) > prm.moved:
                if t is not None and tr.reported_t is not None and t > tr.reported_t:
                    seen_v = (tr.centre - tr.reported_centre) / (t - tr.reported_t)
                    tr.velocity = seen_v if tr.velocity is None else 0.5 * (tr.velocity + seen_v)
                tr.reported_centre, tr.reported_t = tr.centre.copy(), t
                upd.remove.append(tr.name)
                upd.add.append(self._spec(tr))
            elif (tr.velocity is not None and t is not None and tr.reported_t is not None
                  and t - tr.reported_t > 2 * prm.lead):  # it stopped: at rest where it is
                tr.velocity, tr.reported_centre, tr.reported_t = None, tr.centre.copy(), t
                upd.remove.append(tr.name)
                upd.add.append(self._spec(tr))
        self.tracked = kept
        return upd

    def _spec(self, tr: Tracked) -> BoxObstacle:
        """The box handed on: the tracked one, or with a velocity the box it sweeps over the
        next `lead` seconds (axis-aligned: it holds both ends' boxes)."""
        lo, hi = tr.centre - tr.size / 2, tr.centre + tr.size / 2
        if tr.velocity is not None:
            ahead = tr.velocity * self.params.lead
            lo, hi = np.minimum(lo, lo + ahead), np.maximum(hi, hi + ahead)
        return BoxObstacle(type="box", name=tr.name, position=tuple(np.round((lo + hi) / 2, 4).tolist()),
                           size=tuple(np.round(hi - lo, 4).tolist()))


class DepthBackground:
    """The static scene as the camera sees it, pixel by pixel: the first frames' depth image
    (H, W, metres along the optical axis; given (F, H, W), each pixel's median), where it had
    no return taken as infinitely far. A pixel's threshold is `threshold` or, where the
    sensor's `noise` makes it more, three sigmas of two depths' difference. Per frame only
    the pixels now nearer than it by more than their threshold are back-projected
    (`changed_points`): the image's changed region, a few thousand of its 77 thousand pixels
    while the arm moves; where the robot was at its start (`leave_out`) farther counts too
    (what the moving arm uncovers). A named static obstacle's pixels (`own`) seen through,
    farther than it was by more than their threshold, say it has gone (`seen_through`); the
    arm in front of one makes its pixels nearer, never farther, so no occlusion takes an
    obstacle away. `intrinsics` (perception.pointcloud.Intrinsics) and `root_T_camera` (4x4)
    place the pixels in the root frame."""

    def __init__(self, depth: np.ndarray, intrinsics, root_T_camera: np.ndarray, threshold: float,
                 noise: tuple[float, float] = (0.0, 0.0)):
        depth = np.asarray(depth, float)
        if depth.ndim == 3:  # a few frames: each pixel's median of its returns (a dropout is none)
            with np.errstate(invalid="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # a pixel without any return
                depth = np.nanmedian(np.where(depth > 0, depth, np.nan), axis=0)
        self.shape = depth.shape
        flat = depth.reshape(-1)
        self.seen = np.isfinite(flat) & (flat > 0)  # pixels with a return in the first frame
        self.depth = np.where(self.seen, flat, np.inf)
        self.robot = np.zeros(flat.size, bool)
        # per pixel: the threshold, or three sigmas of the difference of two noisy depths
        # (noise = (sigma0, sigma_per_m2): sigma = sigma0 + sigma_per_m2 z^2) where that is more
        sigma = noise[0] + noise[1] * np.where(self.seen, flat, 0.0) ** 2
        self.threshold = np.maximum(threshold, 3 * np.sqrt(2) * sigma)
        v, u = np.divmod(np.arange(flat.size), self.shape[1])
        # the optical-frame ray of each pixel (x/z, y/z, 1) in the root frame: a point is ray * depth + origin
        rays = np.stack([(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy,
                         np.ones(flat.size)], axis=1)
        self.rays = rays @ np.asarray(root_T_camera, float)[:3, :3].T
        self.origin = np.asarray(root_T_camera, float)[:3, 3]
        self.owned: dict[str, np.ndarray] = {}

    def leave_out(self, pixels: np.ndarray) -> None:
        """Mark flat pixel indices as the robot's at the first frame: they belong to no
        obstacle, and they changed when they are now nearer or farther than they were by more
        than the threshold (what the arm uncovers as it moves is looked at too)."""
        self.seen[pixels] = False
        self.robot[pixels] = True

    def points(self, depth_flat: np.ndarray, pixels: np.ndarray) -> np.ndarray:
        """Root-frame points (K, 3) of the given flat pixel indices of a depth image."""
        return self.rays[pixels] * depth_flat[pixels, None] + self.origin

    def changed_points(self, depth: np.ndarray) -> np.ndarray:
        """The root-frame points (K, 3) of a frame's pixels nearer than the background by
        more than the threshold (no return: not a point)."""
        flat = np.asarray(depth, float).reshape(-1)
        with np.errstate(invalid="ignore"):  # NaN compares False
            nearer = flat < self.depth - self.threshold
            changed = nearer | (self.robot & (flat > self.depth + self.threshold))
        pixels = np.flatnonzero(changed)
        return self.points(flat, pixels[flat[pixels] > 0])

    def own(self, name: str, surface_distance) -> int:
        """Give obstacle `name` the background pixels whose points lie within the threshold of
        its surface (`surface_distance` maps points (M, 3) to signed distances (M,), m);
        returns how many."""
        pixels = np.flatnonzero(self.seen)
        d = np.asarray(surface_distance(self.points(self.depth, pixels)), float)
        self.owned[name] = pixels[np.abs(d) < self.threshold[pixels]]
        return len(self.owned[name])

    def seen_through(self, depth: np.ndarray, min_pixels: int = 30) -> dict[str, float]:
        """Per owned obstacle with at least `min_pixels` pixels, the fraction of those with a
        return now that are farther than the background by more than the threshold."""
        flat = np.asarray(depth, float).reshape(-1)
        out = {}
        for name, pixels in self.owned.items():
            now = flat[pixels]
            valid = np.isfinite(now) & (now > 0)
            if len(pixels) >= min_pixels and valid.any():
                bg = self.depth[pixels][valid] + self.threshold[pixels][valid]
                out[name] = float((now[valid] > bg).mean())
        return out


class StaticWatch:
    """The static scene's obstacles (named, `DepthBackground.own`) watched for going: one
    seen through on more than `fraction` of its pixels in `forget` frames in a row is
    gone, reported once."""

    def __init__(self, background: DepthBackground, params: ChangeParams | None = None,
                 fraction: float = 0.5):
        self.background, self.params, self.fraction = background, params or ChangeParams(), fraction
        self.run = dict.fromkeys(background.owned, 0)
        self.gone: set[str] = set()

    def step(self, depth: np.ndarray) -> list[str]:
        """The obstacles gone as of this frame (names)."""
        out = []
        for name, f in self.background.seen_through(depth).items():
            if name in self.gone:
                continue
            self.run[name] = self.run.get(name, 0) + 1 if f > self.fraction else 0
            if self.run[name] >= self.params.forget:
                self.gone.add(name)
                out.append(name)
        return out
