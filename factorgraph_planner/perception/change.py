"""What is new in a depth frame: the points off a static scene's model, the robot's own
removed at its current configuration, clustered and modelled as boxes, and tracked from
frame to frame (appeared, moved, gone). The reactive run's sensing loop (`sim.react`) hands
what changed to the replanner.

Per frame, only the points away from the static model are looked at: the static scene
(table and the objects on it at the start) is perceived once from the first frame
(`pipeline.perceive`), and its grid SDF answers for every point in one vectorized lookup.
A point is new when it is more than `ChangeParams.threshold` from the static model, above
the table, inside the workspace and not within `robot_margin` of the robot's body spheres
at the frame's configuration. New points are clustered (neighbours within `link` m,
scipy's k-d tree and connected components) and each cluster of at least `min_points`
becomes an axis-aligned box in the root frame; one that rests on the table reaches down to
it (a single view sees an object's top and front; what is under them is taken as occupied,
as the one-shot models do). Root frame, metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from factorgraph_planner.scene import BoxObstacle

# a box is no thinner than this (m): the camera sees a face of it, not its depth
MIN_EXTENT = 0.02
RESTING = 0.03  # m: a cluster this close to the table stands on it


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
                 params: ChangeParams | None = None):
        self.static_distance = static_distance
        self.plane = np.asarray(plane, float)
        self.lower, self.upper = (np.asarray(c, float) for c in workspace)
        self.body = body
        self.params = params or ChangeParams()

    def new_points(self, points: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The points (K, 3) of a frame's points (M, 3, finite) that are new: inside the
        workspace, above the table, off the static model, away from the robot at
        configuration q; one per voxel."""
        prm = self.params
        x, y, z = points.T  # (a cloud's points are finite: `Cloud` keeps the valid ones)
        lo, hi = self.lower, self.upper
        keep = (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1]) & (z >= lo[2]) & (z <= hi[2])
        p = points[keep]
        p = p[p @ self.plane[:3] + self.plane[3] > prm.threshold / 2]
        p = p[self.static_distance(p) > prm.threshold]
        if len(p):  # one point per voxel: the robot's own points are most of what is left
            keys = np.floor(p / prm.voxel).astype(np.int64)
            keys = (keys[:, 0] * 1_000_003 + keys[:, 1]) * 1_000_033 + keys[:, 2]  # one int64 per voxel
            _, keep = np.unique(keys, return_index=True)
            p = p[np.sort(keep)]
        if len(p):  # the robot at q: every point within a body sphere (grown by the margin)
            from scipy.spatial import cKDTree

            centres, radii = self.body(q)
            hits = cKDTree(p).query_ball_point(centres, radii + prm.robot_margin, return_sorted=False)
            inside = np.fromiter((i for h in hits for i in h), np.int64)
            near = np.zeros(len(p), bool)
            near[inside] = True
            p = p[~near]
        return p

    def frame(self, points: np.ndarray, q: np.ndarray) -> FrameChange:
        """The frame's `FrameChange`: its new points clustered into boxes."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components
        from scipy.spatial import cKDTree

        prm = self.params
        new = self.new_points(points, q)
        boxes = []
        if len(new) >= prm.min_points:
            pairs = cKDTree(new).query_pairs(prm.link, output_type="ndarray")
            graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(new),) * 2)
            _, labels = connected_components(graph, directed=False)
            for lab in np.unique(labels):
                cluster = new[labels == lab]
                if len(cluster) >= prm.min_points:
                    boxes.append(self._box(cluster))
        return FrameChange(len(points), len(new), boxes)

    def _box(self, cluster: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The axis-aligned box (centre, size) of a cluster, grown by half a voxel; one whose
        lowest point is within `RESTING` of the table plane stands on it, and reaches down to
        it (root z up)."""
        half = self.params.voxel / 2
        lo, hi = cluster.min(axis=0) - half, cluster.max(axis=0) + half
        a, b, c, d = self.plane
        centre_xy = (lo[:2] + hi[:2]) / 2
        table_z = -(a * centre_xy[0] + b * centre_xy[1] + d) / c
        if lo[2] - table_z < RESTING:
            lo[2] = min(lo[2], table_z)
        size = np.maximum(hi - lo, MIN_EXTENT)
        return (lo + hi) / 2, size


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
    an obstacle; an obstacle unseen `forget` frames in a row is gone."""

    def __init__(self, params: ChangeParams | None = None, prefix: str = "seen"):
        self.params = params or ChangeParams()
        self.prefix = prefix
        self.tracked: list[Tracked] = []
        self._count = 0

    def step(self, boxes: list[tuple[np.ndarray, np.ndarray]]) -> TrackUpdate:
        """Take one frame's boxes; return what the planner must change."""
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
                tr.confirmed, tr.reported_centre = True, tr.centre.copy()
                upd.add.append(self._spec(tr))
            elif tr.confirmed and np.linalg.norm(tr.centre - tr.reported_centre) > prm.moved:
                tr.reported_centre = tr.centre.copy()
                upd.remove.append(tr.name)
                upd.add.append(self._spec(tr))
        self.tracked = kept
        return upd

    @staticmethod
    def _spec(tr: Tracked) -> BoxObstacle:
        return BoxObstacle(type="box", name=tr.name, position=tuple(np.round(tr.centre, 4).tolist()),
                           size=tuple(np.round(tr.size, 4).tolist()))
