"""Perceived obstacle models as the world holds them: named closed convex meshes and the grid
SDF over them, with the table plane they stand on (`perception.models` builds them from a
segmentation). Root frame, metres."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import trimesh

from factorgraph_planner.geometry.grid_field import GridSDF


@dataclass
class PerceivedModels:
    """Named closed convex meshes (root frame) and the grid SDF over them; with the sensor's
    noise known, each mesh's position covariance (3, 3) in m^2 (`position_covs`, the table's
    first) and the plane's uncertainty (`plane_uncertainty`: offset, height and tilt
    standard deviations; `perception.uncertainty`)."""

    names: list[str]
    meshes: list[trimesh.Trimesh]
    sdf: GridSDF
    plane: np.ndarray
    position_covs: list[np.ndarray] | None = None
    plane_uncertainty: dict | None = None
