"""Perceived models grown for a chance constraint (`planning.collision_risk`): each face of a
convex model moved outward by its margin, as `geometry.risk` grows a scene's primitives; the
face's sigma is the model's position covariance along its normal
(`perception.uncertainty`). Root frame, metres."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from factorgraph_planner.geometry.risk import Inflation, risk_quantile, risk_scene, uncertain_faces
from factorgraph_planner.geometry.world import World, mesh_obstacle_model
from factorgraph_planner.scene import Scene

if TYPE_CHECKING:  # trimesh and scipy load where a perceived model is grown (a box scene plans without)
    import trimesh


def face_sigmas_of_mesh(mesh: trimesh.Trimesh, cov: np.ndarray) -> np.ndarray:
    """The position's standard deviation (F,) along each triangle's outward normal (m)."""
    n = mesh.face_normals
    return np.sqrt(np.clip(np.einsum("fi,ij,fj->f", n, cov, n), 0.0, None))


def planar_faces(mesh: trimesh.Trimesh) -> list[np.ndarray]:
    """The triangles (index arrays) of each planar face of a convex mesh: trimesh's facets,
    then each triangle in none alone."""
    in_facet = np.zeros(len(mesh.faces), bool)
    groups = []
    for facet in mesh.facets:
        in_facet[facet] = True
        groups.append(np.asarray(facet))
    return groups + [np.array([i]) for i in np.flatnonzero(~in_facet)]


def moving_facets(mesh: trimesh.Trimesh, cov: np.ndarray) -> int:
    """How many planar faces (`planar_faces`) of a convex mesh have a standard deviation
    along their normal: its share of the Boole split."""
    sig = face_sigmas_of_mesh(mesh, cov) > 1e-12
    return sum(bool(sig[g].any()) for g in planar_faces(mesh))


def mesh_inflation(name: str, mesh: trimesh.Trimesh, cov: np.ndarray, z: float, clearance: float,
                   scale: float) -> Inflation:
    """The `Inflation` of a mesh grown by `grown_mesh(mesh, cov, z, clearance, scale)`, one
    entry per moving planar face ("face0", ...): its sigma, wanted and granted margins (m)."""
    sig = face_sigmas_of_mesh(mesh, cov)
    wanted = np.maximum(0.0, z * sig - clearance)
    faces = [g for g in planar_faces(mesh) if sig[g].max() > 1e-12]
    keys = [f"face{i}" for i in range(len(faces))]
    return Inflation(name, {k: float(sig[g].max()) for k, g in zip(keys, faces)},
                     {k: float(wanted[g].max()) for k, g in zip(keys, faces)},
                     {k: scale * float(wanted[g].max()) for k, g in zip(keys, faces)}, clearance)


def grown_mesh(mesh: trimesh.Trimesh, cov: np.ndarray, z: float, clearance: float, scale: float = 1.0
               ) -> tuple[trimesh.Trimesh, float]:
    """The convex mesh with each face's plane moved outward by scale * max(0, z sigma_n -
    clearance) (`geometry.risk`'s margin, sigma_n along that face's normal), by intersecting
    the moved half-spaces (scipy's HalfspaceIntersection, then the hull); and the largest
    margin (m). The mesh itself where no face moves."""
    import trimesh
    from scipy.spatial import HalfspaceIntersection

    margins = scale * np.maximum(0.0, z * face_sigmas_of_mesh(mesh, cov) - clearance)
    if not margins.any():
        return mesh, 0.0
    n = mesh.face_normals
    offsets = np.einsum("fi,fi->f", n, mesh.triangles[:, 0]) + margins
    hs = HalfspaceIntersection(np.column_stack([n, -offsets]), np.asarray(mesh.centroid, float))
    return trimesh.convex.convex_hull(hs.intersections), float(margins.max())


def risk_world(scene: Scene, world: World) -> tuple[Scene, World, list[Inflation]]:
    """The scene and world the risk-aware planner plans in (`planning.collision_risk`): the
    scene's uncertain obstacles grown (`geometry.risk.risk_scene`) and, where the world has
    perceived models with covariances, each of their faces grown by its margin too
    (`grown_mesh`; all of a mesh's margins halved until the start keeps the clearance). The
    risk budget is split over every moving face of both. Unchanged without a risk."""
    delta = scene.planning.collision_risk
    perceived = [(k, p.models) for k, p in enumerate(world.perceptions) if p.models.position_covs is not None]
    if delta is None:
        return scene, world, []
    faces = uncertain_faces(scene) + sum(moving_facets(mesh, cov) for _, m in perceived
                                         for mesh, cov in zip(m.meshes, m.position_covs))
    grown_scene, inflations = risk_scene(scene, world, faces)
    grown_world = world.with_scene(grown_scene) if inflations else world
    if not faces or not perceived:
        return grown_scene, grown_world, inflations
    from factorgraph_planner.perception.models import sdf_of

    z, clearance = risk_quantile(delta / faces), scene.planning.clearance
    q0 = np.asarray(scene.robot.start, float)
    models = [p.models for p in grown_world.perceptions]
    for k, m in perceived:
        meshes = []
        for name, mesh, cov in zip(m.names, m.meshes, m.position_covs):
            scale, (g, largest) = 1.0, grown_mesh(mesh, cov, z, clearance)
            if largest:  # grown: no nearer to the start than the clearance (or than it was)
                keep = min(clearance, world.distance_to(mesh_obstacle_model(name, mesh), q0))
                while world.distance_to(mesh_obstacle_model(name, g), q0) < keep:
                    scale /= 2
                    if scale < 1e-3:
                        g, scale = mesh, 0.0
                        break
                    g, _ = grown_mesh(mesh, cov, z, clearance, scale)
            inflations.append(mesh_inflation(name, mesh, cov, z, clearance, scale))
            meshes.append(g)
        if any(g is not mesh for g, mesh in zip(meshes, m.meshes)):
            models[k] = replace(m, meshes=meshes, sdf=sdf_of(meshes, scene.perception.sdf_spacing))
    return grown_scene, grown_world.with_perceived(models), inflations
