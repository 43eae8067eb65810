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
    """Named closed convex meshes (root frame) and the grid SDF over them."""

    names: list[str]
    meshes: list[trimesh.Trimesh]
    sdf: GridSDF
    plane: np.ndarray
