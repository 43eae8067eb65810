"""How well a perceived model is placed: covariances from its points and the depth sensor's
noise, and the models grown for a chance constraint.

A point seen at depth z carries the sensor's noise along its viewing ray r (unit, from the
camera centre), sigma(z) = sigma0 + sigma_per_m2 z^2 (`DepthNoiseSpec`), independent from
point to point. An object's position is estimated by its points' mean: covariance
(1 / N^2) sum_i sigma_i^2 r_i r_i^T. The table's plane: its offset along the normal has
variance 1 / sum_i w_i, w_i = 1 / (sigma_i^2 (r_i . n)^2) (the noise across the plane), and
its tilt (the normal's two angles) the inverse of sum_i w_i u_i u_i^T, u_i the point's
in-plane offset from the weighted centre; the height of the plane at an in-plane offset u
then has variance var(offset) + u^T C_tilt u. The table model's position covariance is the
largest of those over its inliers, along the normal. Root frame, metres, radians.

These are the sensor's share only: the unseen back of an object (its hull is the visible
points and their footprint) and the voxel grid's rounding are biases, not in them.
`perception.risk_models` grows the models by them for a chance constraint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from factorgraph_planner.scene import DepthNoiseSpec


def _ray_sigmas(points: np.ndarray, camera_origin: np.ndarray, noise: DepthNoiseSpec
                ) -> tuple[np.ndarray, np.ndarray]:
    """Unit viewing rays (N, 3) of points (N, 3) from `camera_origin` and their noise (N,)
    in metres (depth taken as the distance along the ray: the optical axis's z differs by
    the cosine of the angle off axis, within 20 % over a 60 degree field of view)."""
    v = np.asarray(points, float) - np.asarray(camera_origin, float)
    z = np.linalg.norm(v, axis=1)
    return v / z[:, None], noise.sigma0 + noise.sigma_per_m2 * z**2


def mean_position_covariance(points: np.ndarray, camera_origin: np.ndarray, noise: DepthNoiseSpec
                             ) -> np.ndarray:
    """The covariance (3, 3) of the mean of `points` (N, 3) seen from `camera_origin`."""
    r, s = _ray_sigmas(points, camera_origin, noise)
    return (r * (s**2)[:, None]).T @ r / len(r) ** 2


@dataclass(frozen=True)
class PlaneUncertainty:
    """The table plane's: `offset_std` (m) of its offset along the normal, `tilt_covariance`
    (2, 2) of the normal's angles (rad^2) about two in-plane axes, and `height_std` (m), the
    largest standard deviation of the plane's height over the inliers."""

    offset_std: float
    tilt_covariance: np.ndarray
    height_std: float

    @property
    def tilt_std_rad(self) -> float:
        """The normal's standard deviation along its most uncertain angle (rad)."""
        return float(np.sqrt(np.linalg.eigvalsh(self.tilt_covariance)[-1]))

    def as_dict(self) -> dict:
        """The JSON form (perception.json's `uncertainty.table`)."""
        return {"offset_std_m": self.offset_std, "height_std_m": self.height_std,
                "tilt_std_rad": self.tilt_std_rad}


def plane_uncertainty(points: np.ndarray, plane: np.ndarray, camera_origin: np.ndarray,
                      noise: DepthNoiseSpec) -> PlaneUncertainty:
    """The `PlaneUncertainty` of `plane` (a, b, c, d; unit normal) fitted to `points` (N, 3)."""
    n = np.asarray(plane[:3], float)
    r, s = _ray_sigmas(points, camera_origin, noise)
    w = 1.0 / (s**2 * np.maximum((r @ n) ** 2, 1e-6))  # noise across the plane
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(n, a)
    e1 /= np.linalg.norm(e1)
    E = np.column_stack([e1, np.cross(n, e1)])
    centre = (w[:, None] * points).sum(axis=0) / w.sum()
    u = (points - centre) @ E  # in-plane offsets (N, 2)
    tilt = np.linalg.inv((u * w[:, None]).T @ u)
    offset_var = 1.0 / w.sum()
    height_var = offset_var + np.einsum("ni,ij,nj->n", u, tilt, u).max()
    return PlaneUncertainty(float(np.sqrt(offset_var)), tilt, float(np.sqrt(height_var)))


def model_covariances(seg, names: list[str], camera_origin: np.ndarray, noise: DepthNoiseSpec
                      ) -> tuple[list[np.ndarray], PlaneUncertainty]:
    """The position covariance (3, 3) of each model `names` lists (the table first, then the
    objects of `seg` with at least 4 points, as `models.build_models` makes them) and the
    plane's `PlaneUncertainty`."""
    plane = plane_uncertainty(seg.table_points, seg.plane, camera_origin, noise)
    n = np.asarray(seg.plane[:3], float)
    covs = [plane.height_std**2 * np.outer(n, n)]
    covs += [mean_position_covariance(pts, camera_origin, noise) for pts in seg.objects if len(pts) >= 4]
    if len(covs) != len(names):
        raise ValueError(f"{len(names)} models but {len(covs)} covariances")
    return covs, plane

