"""The collision geometry of a robot's links: each link's mesh in its joint frame, its
convex hull and its bounding sphere, built once per robot and kept on disk.

Building it means pinocchio parsing every collision mesh of the URDF, trimesh loading them
again, a convex hull and a minimum bounding sphere each: 2 s for the iCub's 39 links
(252,000 triangles), most of a command's start-up. The result depends only on the URDF, the
meshes, the planned joints and the values the others are held at, so it is written to the
cache (`paths.cache_dir`, one .npz per robot fingerprint and package directories) and read
back in milliseconds; a mesh file whose size or modification time changed since, or a file
that does not read, is built again. Frames: each link's vertices are in the frame of the
reduced model's joint that carries it (metres).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    import trimesh

from factorgraph_planner.outputs import atomic_path
from factorgraph_planner.paths import cache_file

_VERSION = 1
_BOX = "BOX"  # pinocchio's meshPath of a primitive box


@dataclass(frozen=True)
class LinkGeometry:
    """A collision mesh of one link, vertices in the frame of its parent joint (metres),
    with its convex hull and its bounding sphere in the same frame. The triangles are plain
    arrays (`vertices`, `faces`: what the collision models and pictures read); `mesh`, a
    trimesh of them, is built on first use (fitting body spheres), so planning with a cached
    robot never imports trimesh."""

    name: str
    joint_id: int  # joint of the reduced model that carries it (0: the fixed root)
    joint_M_geom: pin.SE3
    vertices: np.ndarray  # (V, 3) already in the joint frame (placement and scale applied)
    faces: np.ndarray  # (F, 3) vertex indices
    hull_vertices: np.ndarray  # (V, 3) the mesh's convex hull
    hull_faces: np.ndarray  # (F, 3)
    centre: np.ndarray  # (3,) the mesh's minimum bounding sphere
    radius: float

    @cached_property
    def mesh(self) -> trimesh.Trimesh:
        """The link's triangles as a trimesh (joint frame, metres), made on first use."""
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)


class GeometrySource(Protocol):
    """What the link geometry is built from (a `robot.model.Robot` has it): the full
    pinocchio model, its URDF and package directories, the full model's ids of the held
    joints and the full configuration holding them, and the robot's fingerprint."""

    full_model: pin.Model
    urdf_path: Path
    package_dirs: list[str]
    locked_joints: list[int]
    q_locked: np.ndarray
    fingerprint: str


def robot_links(robot: GeometrySource, use_cache: bool = True) -> list[LinkGeometry]:
    """The robot's link geometry: from the cache when it holds this robot's and none of its
    mesh files changed, else built from the URDF (`build_links`) and cached."""
    path = cache_file("links", [_VERSION, robot.fingerprint, list(robot.package_dirs)], ".npz")
    if use_cache:
        links = _read(path)
        if links is not None:
            return links
    links, files = build_links(robot)
    if use_cache:
        _write(path, links, files)
    return links


def build_links(robot: GeometrySource) -> tuple[list[LinkGeometry], list[str]]:
    """Every collision geometry of the URDF, on the reduced model's joints (pinocchio places
    them through the held joints), and the mesh file each came from ("" for a box)."""
    full_geometry = pin.buildGeomFromUrdf(robot.full_model, str(robot.urdf_path), pin.GeometryType.COLLISION,
                                          package_dirs=robot.package_dirs)
    reduced, geometry = pin.buildReducedModel(robot.full_model, full_geometry, robot.locked_joints,
                                              robot.q_locked)
    objects = list(geometry.geometryObjects)
    files = [go.meshPath if go.meshPath and go.meshPath != _BOX else "" for go in objects]
    links = [_link(go.name.rsplit("_", 1)[0], int(go.parentJoint), go.placement, f, np.asarray(go.meshScale),
                   go.geometry) for go, f in zip(objects, files)]
    if getattr(robot, "hand", None):
        links, files = _with_hand(reduced, links, files)
    return links, files


def _with_hand(reduced: pin.Model, links: list[LinkGeometry], files: list[str]
               ) -> tuple[list[LinkGeometry], list[str]]:
    """The links with the mounted hand's (`robot.hand`: its links in the open pre-shape)
    in place of those of the frame it is mounted on, on that frame's joint."""
    from factorgraph_planner.robot.hand import MOUNT_PARENT, mount_placement, preshape_placements

    frame = reduced.frames[reduced.getFrameId(MOUNT_PARENT)]
    joint_M_palm = frame.placement * mount_placement()
    keep = [i for i, lk in enumerate(links) if lk.name != MOUNT_PARENT]
    links, files = [links[i] for i in keep], [files[i] for i in keep]
    for name, palm_M_geom, mesh_file, scale in preshape_placements():
        links.append(_link(name, int(frame.parentJoint), joint_M_palm * palm_M_geom, mesh_file, scale, None))
        files.append(mesh_file)
    return links, files


def _link(name: str, joint: int, placement: pin.SE3, mesh_file: str, scale: np.ndarray,
          shape) -> LinkGeometry:
    """One geometry's link: its mesh (scaled by `scale`; or, without a file, the box `shape`)
    placed at `placement` in the frame of its joint, with its hull and bounding sphere."""
    import trimesh

    if mesh_file:
        mesh = trimesh.load(mesh_file, force="mesh")
        mesh.apply_scale(scale)
    else:
        mesh = trimesh.creation.box(extents=2 * np.asarray(shape.halfSide))
    mesh.apply_transform(placement.homogeneous)
    hull = mesh.convex_hull
    sphere = mesh.bounding_sphere.primitive
    return LinkGeometry(name, joint, placement,
                        np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64),
                        np.asarray(hull.vertices, float), np.asarray(hull.faces, np.int64),
                        np.asarray(sphere.center, float), float(sphere.radius))


def _stat(path: str) -> list[int]:
    """(size, modification time ns) of a mesh file, (-1, -1) for a box or a missing file."""
    if not path:
        return [-1, -1]
    try:
        st = os.stat(path)
    except OSError:
        return [-1, -1]
    return [st.st_size, st.st_mtime_ns]


def _stats(files: list[str]) -> np.ndarray:
    return np.array([_stat(f) for f in files], np.int64).reshape(-1, 2)


# the arrays of different length per link, stored stacked with their row offsets
_RAGGED = {
    "vertices": lambda lk: lk.vertices,
    "faces": lambda lk: lk.faces,
    "hull_vertices": lambda lk: lk.hull_vertices,
    "hull_faces": lambda lk: lk.hull_faces,
}


def _write(path, links: list[LinkGeometry], files: list[str]) -> None:
    """The links and their mesh files' stats to `path` (atomically: a reader never sees half
    a file, and concurrent writers of the same robot leave one whole)."""
    arrays = {
        "version": _VERSION, "names": np.array([lk.name for lk in links]),
        "joint_ids": np.array([lk.joint_id for lk in links], np.int64),
        "placements": np.array([lk.joint_M_geom.homogeneous for lk in links]),
        "centres": np.array([lk.centre for lk in links]), "radii": np.array([lk.radius for lk in links]),
        "files": np.array(files), "stats": _stats(files),
    }
    for name, part in _RAGGED.items():
        rows = [part(lk) for lk in links]
        arrays[name] = np.concatenate(rows)
        arrays[f"{name}_offsets"] = np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(np.int64)
    try:
        with atomic_path(path) as tmp:
            np.savez(tmp, **arrays)
    except OSError:
        pass  # a cache that cannot be written only costs the next start its time


def _read(path) -> list[LinkGeometry] | None:
    """The cached links, or None when there are none, they do not read (not a cache file of
    this version) or a mesh file changed."""
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
        changed = _stats([str(f) for f in d["files"]]).tolist() != d["stats"].tolist()
        if int(d["version"]) != _VERSION or changed:
            return None
        return [_cached_link(d, i) for i in range(len(d["names"]))]
    except (OSError, ValueError, KeyError, IndexError, EOFError):
        return None


def _cached_link(d: dict[str, np.ndarray], i: int) -> LinkGeometry:
    """Link i of the arrays of a cache file."""

    def ragged(name: str) -> np.ndarray:
        off = d[f"{name}_offsets"]
        return d[name][off[i] : off[i + 1]]

    M = d["placements"][i]
    return LinkGeometry(str(d["names"][i]), int(d["joint_ids"][i]), pin.SE3(M[:3, :3], M[:3, 3]),
                        ragged("vertices"), ragged("faces"),
                        ragged("hull_vertices"), ragged("hull_faces"), d["centres"][i], float(d["radii"][i]))
