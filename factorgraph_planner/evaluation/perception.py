"""Segmentation against the labelled mOSD Kinect scans (../shared/data/pointclouds/mosd_learn).

Labels: 0 invalid, 1-9 the table, 20-29 the first object, 30-39 the second, ... Within an
object, disjoint parts carry different labels (20, 21, ...): the dataset's own model-free
ground truth counts those parts separately ("a model-free algorithm can not be expected to
know that such segments belong to the same object", its README). Both counts are reported:
`segments` (distinct labels >= 20) and `objects` (distinct label // 10).

The overlap F-measure (`overlap_f_measure`) follows the dataset's protocol: every labelled
point gets the segment whose (downsampled) points lie nearest, within `MATCH_RADIUS`;
each segment is matched to the labelled object (label // 10) it overlaps most; an object's
precision is the share of its matched segments' points that are its own, its recall the
share of its points they cover, its F the harmonic mean (0 when no segment is matched to
it), and a scan's figure the mean over its objects.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from factorgraph_planner.perception.pointcloud import read_cloud
from factorgraph_planner.perception.segmentation import SegmentationParams, segment_tabletop


@dataclass
class ScanResult:
    """One scan: table IoU (point level, all valid points), counts, seconds."""

    scan: str
    points: int
    table_iou: float
    found: int
    segments: int
    objects: int
    read_s: float
    segment_s: float
    f_measure: float  # the mean overlap F-measure of the labelled objects (`overlap_f_measure`)
    part_f_measure: float  # the mean of the labelled parts' against their best segment (`part_f_measure`)

    def as_dict(self) -> dict:
        """JSON-ready dict."""
        return asdict(self)


def evaluate_scan(path: Path, params: SegmentationParams | None = None) -> ScanResult:
    """Read one labelled scan, segment it, compare with its labels."""
    t0 = time.perf_counter()
    cloud = read_cloud(path)
    t1 = time.perf_counter()
    seg = segment_tabletop(cloud.in_root(), cloud.root_T_camera[:3, 3], params, source=str(path))
    t2 = time.perf_counter()
    if cloud.labels is None:
        raise ValueError(f"{path}: no `label` field to evaluate against")
    truth = (cloud.labels >= 1) & (cloud.labels <= 9)
    found = seg.table_mask(cloud.points)
    iou = float((truth & found).sum() / max((truth | found).sum(), 1))
    parts = np.unique(cloud.labels[cloud.labels >= 20])
    return ScanResult(
        path.stem,
        len(cloud) + cloud.dropped_invalid,
        iou,
        len(seg.objects),
        len(parts),
        len(np.unique(parts // 10)),
        t1 - t0,
        t2 - t1,
        float(np.mean(list(overlap_f_measure(cloud.in_root(), cloud.labels, seg.objects).values()))),
        float(np.mean(list(part_f_measure(cloud.in_root(), cloud.labels, seg.objects).values()))),
    )


MATCH_RADIUS = 0.015  # m: a labelled point belongs to the segment with a point this near (1.5 voxels)


def segment_owners(points: np.ndarray, segments: list[np.ndarray]) -> np.ndarray:
    """The segment (index into `segments`) each of `points` (M, 3) belongs to: the one with
    the nearest point within `MATCH_RADIUS`, else -1."""
    from scipy.spatial import cKDTree

    owner = np.full(len(points), -1)
    if segments:
        which = np.concatenate([np.full(len(s), k) for k, s in enumerate(segments)])
        dist, nn = cKDTree(np.vstack(segments)).query(points, distance_upper_bound=MATCH_RADIUS)
        hit = np.isfinite(dist)
        owner[hit] = which[nn[hit]]
    return owner


def part_f_measure(points: np.ndarray, labels: np.ndarray, segments: list[np.ndarray]) -> dict[int, float]:
    """The stricter figure: each labelled part (label >= 20) against its single best
    segment, F = 2 |S & P| / (|S| + |P|) over the labelled points (a part split in two
    scores its larger piece; two parts in one segment each score less). Returns {label: F}."""
    points, labels = np.asarray(points, float), np.asarray(labels)
    owner = segment_owners(points, segments)
    sizes = np.bincount(owner[owner >= 0], minlength=len(segments))
    f = {}
    for part in np.unique(labels[labels >= 20]):
        mine = owner[(labels == part) & (owner >= 0)]
        if not len(mine):
            f[int(part)] = 0.0
            continue
        k = np.bincount(mine).argmax()
        f[int(part)] = float(2 * (mine == k).sum() / (sizes[k] + (labels == part).sum()))
    return f


def overlap_f_measure(points: np.ndarray, labels: np.ndarray, segments: list[np.ndarray]) -> dict[int, float]:
    """The overlap F-measure of each labelled object (label // 10 of labels >= 20) against
    `segments` ((Ni, 3) arrays of the same frame's points, e.g. downsampled): see the
    module's docstring. Returns {object: F}."""
    points, labels = np.asarray(points, float), np.asarray(labels)
    objects = labels // 10
    owner = segment_owners(points, segments)
    names = np.unique(objects[labels >= 20])
    matched: dict[int, list[int]] = {int(o): [] for o in names}
    for k in range(len(segments)):
        mine = objects[owner == k]
        mine = mine[mine >= 2]  # labelled object points (the table and invalid points are not objects)
        if len(mine):
            values, counts = np.unique(mine, return_counts=True)
            matched[int(values[np.argmax(counts)])].append(k)
    f = {}
    for o, ks in matched.items():
        covered = np.isin(owner, ks)
        own = covered & (objects == o)
        precision = own.sum() / max(covered.sum(), 1)
        recall = own.sum() / max((objects == o).sum(), 1)
        f[o] = float(2 * precision * recall / (precision + recall)) if own.any() else 0.0
    return f


def scans(folder: Path) -> list[Path]:
    """The scans of a folder in numeric order (learn0, learn5, learn12, ...)."""
    return sorted(folder.glob("*.pcd"), key=lambda p: int("".join(c for c in p.stem if c.isdigit()) or 0))


def evaluate_folder(folder: Path, params: SegmentationParams | None = None) -> list[ScanResult]:
    """`evaluate_scan` on every scan of a folder."""
    return [evaluate_scan(p, params) for p in scans(folder)]


def markdown_table(rows: list[ScanResult]) -> str:
    """The per-scan table as Markdown."""
    lines = [
        "| scan | points | table IoU | objects found | labelled parts | labelled objects "
        "| overlap F-measure (objects) | F-measure (parts, best segment) | read (s) | segment (s) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r.scan} | {r.points} | {r.table_iou:.3f} | {r.found} | {r.segments} | {r.objects} "
            f"| {r.f_measure:.3f} | {r.part_f_measure:.3f} | {r.read_s:.3f} | {r.segment_s:.3f} |"
        )
    return "\n".join(lines)
