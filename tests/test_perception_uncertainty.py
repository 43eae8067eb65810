"""Perceived models' uncertainty (`perception.uncertainty`): the covariances from the sensor's
noise against Monte Carlo refits, and convex models grown for a chance constraint
(`perception.risk_models`)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from factorgraph_planner.perception.risk_models import grown_mesh, moving_facets
from factorgraph_planner.perception.segmentation import _refit_plane
from factorgraph_planner.perception.uncertainty import mean_position_covariance, plane_uncertainty
from factorgraph_planner.scene import DepthNoiseSpec

NOISE = DepthNoiseSpec(sigma0=0.004, sigma_per_m2=0.003)
CAMERA = np.array([-1.0, 0.0, 0.55])


def _seen(points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The points as the camera measures them: each moved along its ray by the depth noise."""
    v = points - CAMERA
    z = np.linalg.norm(v, axis=1)
    sigma = NOISE.sigma0 + NOISE.sigma_per_m2 * z**2
    return points + (v / z[:, None]) * (rng.standard_normal(len(z)) * sigma)[:, None]


def test_an_objects_mean_position_has_the_predicted_covariance():
    rng = np.random.default_rng(5)
    true = rng.uniform([-0.45, -0.1, 0.1], [-0.35, 0.0, 0.2], (60, 3))
    predicted = mean_position_covariance(true, CAMERA, NOISE)
    means = np.array([_seen(true, rng).mean(axis=0) for _ in range(4000)])
    assert np.allclose(np.cov(means.T), predicted, atol=0.1 * np.abs(predicted).max())


def test_a_tables_plane_has_the_predicted_height_spread():
    # a 0.5 x 0.9 m table top seen from the default camera: the TLS plane refitted to noisy
    # points, its offset's and its height's spread at the worst inlier against the prediction
    rng = np.random.default_rng(6)
    true = np.column_stack([rng.uniform(-0.65, -0.15, 400), rng.uniform(-0.45, 0.45, 400),
                            np.full(400, 0.09)])
    plane = np.array([0.0, 0.0, 1.0, -0.09])
    unc = plane_uncertainty(true, plane, CAMERA, NOISE)
    fits = np.array([_refit_plane(_seen(true, rng)) for _ in range(2000)])
    fits *= np.sign(fits[:, 2])[:, None]
    heights = -(true @ fits[:, :3].T + fits[:, 3]) / fits[:, 2]  # (N, fits): each inlier's height error
    worst = heights.std(axis=1).max()
    assert worst == pytest.approx(unc.height_std, rel=0.15)
    assert unc.offset_std < unc.height_std < 1e-3  # sub-millimetre: the sensor's share is small


def test_a_convex_model_grows_by_its_faces_margins():
    box = trimesh.creation.box(extents=(0.1, 0.2, 0.3))
    cov = np.diag([0.01**2, 0.0, 0.0])
    g, largest = grown_mesh(box, cov, z=2.5, clearance=0.01)
    assert largest == pytest.approx(0.015)
    assert g.extents == pytest.approx((0.13, 0.2, 0.3), abs=1e-9)
    assert moving_facets(box, cov) == 2
    same, none = grown_mesh(box, np.diag([0.001**2] * 3), z=2.5, clearance=0.01)  # covered by the clearance
    assert same is box and none == 0.0


def test_a_grown_models_inflation_names_its_moving_faces():
    from factorgraph_planner.perception.risk_models import mesh_inflation

    box = trimesh.creation.box(extents=(0.1, 0.2, 0.3))
    inf = mesh_inflation("m", box, np.diag([0.01**2, 0.0, 0.0]), z=2.5, clearance=0.01, scale=0.5)
    assert sorted(inf.sigma.values()) == pytest.approx([0.01, 0.01])  # the two x faces
    assert sorted(inf.granted.values()) == pytest.approx([0.0075, 0.0075])
    # each face keeps Phi(-(clearance + granted) / sigma) = Phi(-1.75); the two together twice that
    from statistics import NormalDist

    assert inf.bound == pytest.approx(2 * NormalDist().cdf(-1.75))
