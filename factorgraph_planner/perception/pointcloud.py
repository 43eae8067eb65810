"""Point clouds in: `.pcd`/`.ply` files (Open3D's readers, labels kept) and depth images.

A `Cloud` holds points in the sensor's optical frame (x right, y down, z forward, metres)
plus the pose of that frame in the robot's root frame (`root_T_camera`, 4x4), so
`Cloud.in_root()` gives root-frame points. Invalid points (NaN or infinite: a depth
camera's dropouts, an organized scan's holes) are removed and counted, never silently
kept; a cloud with no valid point is an error naming the file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.outputs import atomic_path

SUPPORTED_SUFFIXES = (".pcd", ".ply")


def camera_pose_matrix(pose: list[float] | np.ndarray | None, where: str = "camera_pose") -> np.ndarray:
    """root_T_camera (4x4) from [x, y, z, roll, pitch, yaw] (metres, radians, extrinsic xyz)
    or a 4x4 matrix; None is the identity (points already in the root frame)."""
    if pose is None:
        return np.eye(4)
    a = np.asarray(pose, float)
    if a.shape == (4, 4):
        T = a
    elif a.shape == (6,):
        from scipy.spatial.transform import Rotation

        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("xyz", a[3:]).as_matrix()
        T[:3, 3] = a[:3]
    else:
        raise PlannerInputError(
            f"a camera pose is [x, y, z, roll, pitch, yaw] or a 4x4 matrix, got shape {a.shape}",
            field=where,
        )
    if not np.isfinite(T).all() or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6):
        raise PlannerInputError("the camera pose is not a finite rigid transform", field=where)
    return T


def camera_pose_vector(root_T_camera: np.ndarray) -> list[float]:
    """[x, y, z, roll, pitch, yaw] of a 4x4 pose (the scene files' `camera_pose`)."""
    from scipy.spatial.transform import Rotation

    T = np.asarray(root_T_camera, float)
    return [*T[:3, 3].tolist(), *Rotation.from_matrix(T[:3, :3]).as_euler("xyz").tolist()]


@dataclass
class Cloud:
    """Valid points (N, 3) in the sensor frame, optional labels (N,) and colours (N, 3) in
    [0, 1], the sensor pose root_T_camera, and what was dropped on the way in."""

    points: np.ndarray
    root_T_camera: np.ndarray = field(default_factory=lambda: np.eye(4))
    labels: np.ndarray | None = None
    colors: np.ndarray | None = None
    source: str = "<memory>"
    dropped_invalid: int = 0

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, float).reshape(-1, 3)
        if len(self.points) == 0:
            reason = "the point cloud is empty"
            if self.dropped_invalid:
                reason = f"the point cloud has no valid point ({self.dropped_invalid} NaN/inf points)"
            raise PlannerInputError(reason, file=self.source)

    def __len__(self) -> int:
        return len(self.points)

    def in_root(self) -> np.ndarray:
        """The points (N, 3) in the robot's root frame."""
        R, p = self.root_T_camera[:3, :3], self.root_T_camera[:3, 3]
        return self.points @ R.T + p

    @staticmethod
    def from_points(
        points: np.ndarray,
        root_T_camera: np.ndarray | None = None,
        labels: np.ndarray | None = None,
        colors: np.ndarray | None = None,
        source: str = "<memory>",
    ) -> Cloud:
        """A cloud from raw points, dropping (and counting) non-finite ones."""
        points = np.asarray(points, float).reshape(-1, 3)
        ok = np.isfinite(points).all(axis=1)
        return Cloud(
            points[ok],
            np.eye(4) if root_T_camera is None else np.asarray(root_T_camera, float),
            None if labels is None else np.asarray(labels).reshape(-1)[ok],
            None if colors is None else np.asarray(colors, float).reshape(-1, 3)[ok],
            source,
            int((~ok).sum()),
        )


def _check_pcd_body(path: Path) -> None:
    """A .pcd's body holds the points its header announces (`POINTS`): Open3D fills a
    truncated file's missing points with whatever memory held, different on each read."""
    with path.open("rb") as f:
        header: dict[str, list[str]] = {}
        while True:
            line = f.readline()
            if not line:
                raise PlannerInputError("not a PCD file: its header has no DATA line", file=str(path))
            words = line.decode("ascii", "replace").split()
            if words and not words[0].startswith("#"):
                header[words[0].upper()] = words[1:]
            if words and words[0].upper() == "DATA":
                break
        body = f.read()
    try:
        n = int(header["POINTS"][0])
        kind = header["DATA"][0].lower()
        counts = header.get("COUNT", ["1"] * len(header["SIZE"]))
        size = sum(int(a) * int(b) for a, b in zip(header["SIZE"], counts))
    except (KeyError, IndexError, ValueError):
        raise PlannerInputError("not a PCD file: POINTS, SIZE or DATA missing from its header",
                                file=str(path)) from None
    if kind == "ascii":
        found = sum(1 for row in body.splitlines() if row.strip())
    elif kind == "binary":
        found = len(body) // max(size, 1)
    else:  # binary_compressed: Open3D checks the compressed block's own sizes
        return
    if found < n:
        raise PlannerInputError(f"truncated: the header announces {n} points, the file holds {found}",
                                file=str(path))


def read_cloud(path: str | Path, camera_pose: list[float] | np.ndarray | None = None) -> Cloud:
    """Read a `.pcd` or `.ply` file with Open3D (tensor reader: extra fields such as `label`
    kept). `camera_pose` is where the sensor was, in the root frame."""
    from factorgraph_planner.extras import load

    o3d = load("perception", "open3d", "point clouds and their obstacle models")
    path = Path(path)
    if path.suffix.lower() not in SUPPORTED_SUFFIXES:
        raise PlannerInputError(
            f"unsupported point cloud format {path.suffix!r}; use .pcd or .ply", file=str(path)
        )
    if not path.is_file():
        raise PlannerInputError("point cloud file not found", file=str(path))
    if path.suffix.lower() == ".pcd":
        _check_pcd_body(path)
    pcd = o3d.t.io.read_point_cloud(str(path))
    if "positions" not in pcd.point or len(pcd.point.positions) == 0:
        raise PlannerInputError("the point cloud is empty (no points could be read)", file=str(path))
    positions = pcd.point.positions.numpy()
    labels = pcd.point.label.numpy().reshape(-1) if "label" in pcd.point else None
    colors = pcd.point.colors.numpy().astype(float) if "colors" in pcd.point else None
    if colors is not None and colors.max(initial=0.0) > 1.0:
        colors = colors / 255.0
    return Cloud.from_points(positions, camera_pose_matrix(camera_pose), labels, colors, str(path))


def write_cloud(cloud: Cloud, path: str | Path) -> Path:
    """Save the cloud's sensor-frame points (and labels, colours) as `.pcd` or `.ply`; read
    it back with `read_cloud(path, camera_pose_vector(cloud.root_T_camera))`."""
    from factorgraph_planner.extras import load

    o3d = load("perception", "open3d", "point clouds and their obstacle models")
    path = Path(path)
    pcd = o3d.t.geometry.PointCloud(o3d.core.Tensor(cloud.points.astype(np.float32)))
    if cloud.colors is not None:
        pcd.point.colors = o3d.core.Tensor(cloud.colors.astype(np.float32))
    if cloud.labels is not None:
        pcd.point.label = o3d.core.Tensor(cloud.labels.astype(np.int32).reshape(-1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        if not o3d.t.io.write_point_cloud(str(tmp), pcd):
            raise OSError(f"Open3D could not write {path}")
    return path


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a depth image (pixels)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @staticmethod
    def from_fov(width: int, height: int, vertical_fov_deg: float) -> Intrinsics:
        """Square pixels, principal point at the image centre, the given vertical field of view."""
        fy = 0.5 * height / np.tan(np.radians(vertical_fov_deg) / 2)
        return Intrinsics(width, height, fy, fy, (width - 1) / 2, (height - 1) / 2)


def depth_to_cloud(
    depth: np.ndarray, intrinsics: Intrinsics, root_T_camera: np.ndarray, source: str = "<depth image>"
) -> Cloud:
    """Back-project a depth image (H, W; metres along the optical axis; NaN or 0 = no return)
    to a cloud in the optical frame."""
    depth = np.asarray(depth, float)
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise PlannerInputError(
            f"depth image {depth.shape} does not match the intrinsics "
            f"{(intrinsics.height, intrinsics.width)}",
            file=source,
        )
    v, u = np.mgrid[: depth.shape[0], : depth.shape[1]]
    z = np.where(depth > 0, depth, np.nan)
    pts = np.stack(
        [(u - intrinsics.cx) / intrinsics.fx * z, (v - intrinsics.cy) / intrinsics.fy * z, z], axis=-1
    )
    return Cloud.from_points(pts.reshape(-1, 3), root_T_camera, source=source)
