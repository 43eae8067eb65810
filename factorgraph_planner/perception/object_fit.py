"""A primitive fitted to a perceived object's points: what the grasp candidates are made on
when the object is seen, not known (`fgplan grasp` without `--known-geometry`).

The object stands on the table plane (a level table: the plane's normal within 10 degrees
of the root's z; its height is the plane's). From the points above the table (root frame,
metres): the top is their 98th height percentile. Three shapes are fitted by least squares
(`scipy.optimize.least_squares`) on the points' distances from their surfaces: a sphere
resting on the table (centre a radius above it), an upright cylinder and an upright box
(centre, yaw and sides free; started from the circle and the minimum-area rectangle of the
points' horizontal hull), the cylinder and the box as tall as the top. The one with the
smallest RMS distance is the object; a box's sides are then the extent of its top face (the
points within `TOP_BAND` of the top, seen whole from above) along its fitted yaw.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial import ConvexHull

from factorgraph_planner.errors import PlannerInputError

TOP_PERCENTILE = 98.0
MIN_POINTS = 20
TOP_BAND = 0.01  # m: the points this far below the top are the top face's


def _min_area_rectangle(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """The minimum-area rectangle of 2-D points (on their hull's edge directions): centre
    (2,), sides (2,) (m) and the angle of the first side's direction (rad)."""
    hull = xy[ConvexHull(xy).vertices]
    best = None
    for k in range(len(hull)):
        e = hull[(k + 1) % len(hull)] - hull[k]
        a = float(np.arctan2(e[1], e[0]))
        R = np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
        local = hull @ R.T
        lo, hi = local.min(axis=0), local.max(axis=0)
        area = float(np.prod(hi - lo))
        if best is None or area < best[0]:
            best = (area, R.T @ ((lo + hi) / 2), hi - lo, a)
    return best[1], best[2], best[3]


def _off_rectangle(xy: np.ndarray, centre: np.ndarray, sides: np.ndarray, angle: float) -> np.ndarray:
    """The distance (N,) of 2-D points from the rectangle's outline (its centre, sides and
    the angle of its first side)."""
    R = np.array([[np.cos(angle), np.sin(angle)], [-np.sin(angle), np.cos(angle)]])
    local = np.abs((xy - centre) @ R.T)
    inside = np.minimum(sides[0] / 2 - local[:, 0], sides[1] / 2 - local[:, 1])
    outside = np.linalg.norm(np.maximum(local - sides / 2, 0.0), axis=1)
    return np.where(inside >= 0, inside, outside)


def _rms(r: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(r))))


def _circle(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """The least-squares circle (Kasa's algebraic fit) of 2-D points: centre, radius."""
    A = np.column_stack([2 * xy, np.ones(len(xy))])
    b = (xy**2).sum(axis=1)
    (cx, cy, c), *_ = np.linalg.lstsq(A, b, rcond=None)
    return np.array([cx, cy]), float(np.sqrt(max(c + cx * cx + cy * cy, 1e-12)))


def fit_primitive(points: np.ndarray, plane: np.ndarray, name: str) -> dict:
    """An obstacle spec (a scene's `obstacles` entry: box, cylinder or sphere, named `name`,
    root frame, metres) fitted to an object's points (N, 3) standing on the table `plane`
    (a, b, c, d; unit normal up): see the module's docstring."""
    points = np.asarray(points, float)
    normal = np.asarray(plane[:3], float)
    if normal[2] < np.cos(np.radians(10)):
        raise PlannerInputError("the perceived table is not level: a grasp needs an object standing on a "
                                "level table", field="perception")
    if len(points) < MIN_POINTS:
        raise PlannerInputError(f"the object's segment has {len(points)} points, fewer than {MIN_POINTS} "
                                "to fit a shape to", field="target.object")
    table_z = -plane[3] / normal[2]  # the plane's height under the object (level table)
    above = points[:, 2] - table_z
    top = float(np.percentile(above, TOP_PERCENTILE))
    xy = points[:, :2]
    c0, r0 = _circle(xy[ConvexHull(xy).vertices])

    def cylinder(p: np.ndarray) -> np.ndarray:  # the signed distance from an upright cylinder's surface
        q = np.column_stack([np.linalg.norm(xy - p[:2], axis=1) - p[2], np.abs(above - top / 2) - top / 2])
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)

    def sphere(p: np.ndarray) -> np.ndarray:  # a sphere resting on the table: centre p[2] above it
        return np.linalg.norm(np.column_stack([xy - p[:2], above - p[2]]), axis=1) - p[2]

    cyl = least_squares(cylinder, [*c0, r0])
    sph = least_squares(sphere, [*c0, max(r0, top / 2)])
    if _rms(sph.fun) < _rms(cyl.fun):
        r = float(sph.x[2])
        return {"name": name, "type": "sphere", "radius": r, "position": [float(sph.x[0]), float(sph.x[1]),
                                                                         table_z + r]}
    # a box against the cylinder: each point's distance from the surface of an upright box
    # (its centre, yaw and sides free; its top the object's) from the footprint's rectangle
    centre, sides, angle = _min_area_rectangle(xy)

    def box(p: np.ndarray) -> np.ndarray:
        c, sn = np.cos(p[2]), np.sin(p[2])
        d = xy - p[:2]
        local = np.column_stack([c * d[:, 0] + sn * d[:, 1], -sn * d[:, 0] + c * d[:, 1], above - top / 2])
        q = np.abs(local) - np.array([p[3] / 2, p[4] / 2, top / 2])
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return outside + np.minimum(q.max(axis=1), 0.0)  # the signed distance: 0 on the surface

    bx = least_squares(box, [*centre, angle, *sides])
    if _rms(bx.fun) < _rms(cyl.fun):
        # the sides and centre from the top face in the fitted yaw (seen whole, it bounds the
        # footprint; the surface fit alone shrinks the sides no point lies on)
        c, sn = np.cos(bx.x[2]), np.sin(bx.x[2])
        face = xy[above >= top - TOP_BAND] - bx.x[:2]
        local = face @ np.array([[c, -sn], [sn, c]])
        lo, hi = np.percentile(local, 1, axis=0), np.percentile(local, 99, axis=0)
        sides = hi - lo
        bx.x[:2] += np.array([[c, -sn], [sn, c]]) @ ((lo + hi) / 2)
        narrow = int(np.argmin(sides))
        yaw = bx.x[2] + (np.pi / 2 if narrow == 1 else 0.0)  # the box's x along its narrow side
        yaw = float((yaw + np.pi / 2) % np.pi - np.pi / 2)
        return {"name": name, "type": "box", "size": [float(sides[narrow]), float(sides[1 - narrow]), top],
                "position": [float(bx.x[0]), float(bx.x[1]), table_z + top / 2], "rpy": [0.0, 0.0, yaw]}
    return {"name": name, "type": "cylinder", "radius": float(cyl.x[2]), "length": top,
            "position": [float(cyl.x[0]), float(cyl.x[1]), table_z + top / 2]}
