"""Segmentation against the labelled mOSD Kinect scans (../shared/data/pointclouds/mosd_learn).

Labels: 0 invalid, 1-9 the table, 20-29 the first object, 30-39 the second, ... Within an
object, disjoint parts carry different labels (20, 21, ...): the dataset's own model-free
ground truth counts those parts separately ("a model-free algorithm can not be expected to
know that such segments belong to the same object", its README). Both counts are reported:
`segments` (distinct labels >= 20) and `objects` (distinct label // 10).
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
    )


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
        "| read (s) | segment (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r.scan} | {r.points} | {r.table_iou:.3f} | {r.found} | {r.segments} | {r.objects} "
            f"| {r.read_s:.3f} | {r.segment_s:.3f} |"
        )
    return "\n".join(lines)
