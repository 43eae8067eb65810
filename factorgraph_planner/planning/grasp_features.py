"""Features of a grasp candidate for the learned scorer (`learning.grasp_scorer`): the local
geometry the issue names (the width between the contacts, the normals' alignment, the height
on the object, the distance to the neighbours and the table) and how the hand comes.

Computed from the scene's known geometry of the object and its neighbours (root frame,
metres, radians); `FEATURE_NAMES` says what each column is.
"""

from __future__ import annotations

import numpy as np

from factorgraph_planner.planning.grasp import MAX_WIDTH, GraspCandidate, shape_of
from factorgraph_planner.scene import BoxObstacle, CylinderObstacle, Scene, SphereObstacle

FEATURE_NAMES = (
    "width_m",  # what the hand closes on
    "width_over_limit",  # width / the shape's analytic limit (`grasp.MAX_WIDTH`)
    "alignment",  # |cos| of the contact normals' angle to the closing axis (1: antipodal faces)
    "tilt_rad",  # the approach from straight down (pi/2: from the side)
    "height_on_object",  # the grasp centre's height above the object's base over its height
    "object_height_m",
    "other_side_m",  # a box's other horizontal side (a round object's diameter)
    "neighbour_m",  # the nearest other object's surface from the grasp centre's vertical line
    "table_m",  # the grasp centre's height above the object's base
    "box",
    "cylinder",
    "sphere",
    "roll_fixed",  # the candidate names the closing direction
)
NEIGHBOUR_CAP = 0.2  # m: a neighbour farther than this counts as this far


def _surface_distance(obs, point: np.ndarray) -> float:
    """Horizontal distance (m) from `point`'s vertical line to an upright primitive's side
    (a box by its footprint, turned by its yaw; 0 inside)."""
    c = np.asarray(obs.position, float)
    d = point[:2] - c[:2]
    if isinstance(obs, (CylinderObstacle, SphereObstacle)):
        return max(0.0, float(np.linalg.norm(d)) - obs.radius)
    if isinstance(obs, BoxObstacle):
        yaw = obs.rpy[2]
        local = np.array([[np.cos(yaw), np.sin(yaw)], [-np.sin(yaw), np.cos(yaw)]]) @ d
        out = np.maximum(np.abs(local) - np.asarray(obs.size[:2]) / 2, 0.0)
        return float(np.linalg.norm(out))
    return NEIGHBOUR_CAP


def candidate_features(scene: Scene, candidate: GraspCandidate) -> np.ndarray:
    """The feature vector (len(FEATURE_NAMES),) of `candidate`, a grasp of one of `scene`'s
    obstacles (`candidate.object`)."""
    obj = next(o for o in scene.obstacles if o.name == candidate.object)
    centre, height, widths = shape_of(obj)
    base = centre[2] - height / 2
    others = [o for o in scene.obstacles if o.name not in (candidate.object, "table") and o.mass is not None]
    neighbour = min([_surface_distance(o, candidate.position) for o in others] + [NEIGHBOUR_CAP])
    tilt = float(np.arccos(np.clip(-candidate.approach[2], -1.0, 1.0)))
    # the side closed across (the nearest width), the other horizontal side (a round object's: itself)
    k = int(np.argmin([abs(w - candidate.width) for w, _ in widths]))
    other = widths[1 - k][0] if len(widths) == 2 else widths[0][0]
    across = widths[k][1]
    # a box's faces against the closing axis; a free roll's unknown: taken as aligned
    alignment = 1.0 if across is None or candidate.closing is None else abs(float(candidate.closing @ across))
    limit = MAX_WIDTH[obj.type]
    return np.array([
        candidate.width, candidate.width / limit, alignment, tilt,
        (candidate.position[2] - base) / height, height, other, neighbour, candidate.position[2] - base,
        float(obj.type == "box"), float(obj.type == "cylinder"), float(obj.type == "sphere"),
        float(candidate.closing is not None),
    ])
