"""Analytic signed distance fields: values and gradients."""

from __future__ import annotations

import numpy as np
import pytest

from factorgraph_planner.geometry.distance_field import Primitive, PrimitiveField
from tests.jacobians import assert_jacobian


@pytest.mark.parametrize(
    "kind,half", [("box", (0.2, 0.1, 0.05)), ("sphere", (0.1, 0.1, 0.1)), ("cylinder", (0.08, 0.08, 0.15))]
)
def test_gradient_matches_finite_differences(kind, half, rng):
    prim = Primitive.from_pose("p", kind, (0.1, -0.2, 0.3), (0.3, -0.2, 0.5), half)
    pts = prim.p + rng.normal(scale=0.25, size=(200, 3))
    d, g = prim.distance_and_gradient(pts)
    eps = 1e-6
    num = np.stack(
        [
            (prim.distance_and_gradient(pts + eps * e)[0] - prim.distance_and_gradient(pts - eps * e)[0])
            / (2 * eps)
            for e in np.eye(3)
        ],
        axis=1,
    )
    ok = np.abs(np.linalg.norm(num, axis=1) - 1) < 1e-3  # away from the medial axis / edges
    assert ok.mean() > 0.9
    assert_jacobian(g[ok], num[ok], atol=1e-4, what=f"{kind} distance gradient")


def test_box_values():
    box = Primitive.from_pose("b", "box", (0, 0, 0), (0, 0, 0), (0.1, 0.2, 0.3))
    d, g = box.distance_and_gradient(np.array([[0.3, 0, 0], [0, 0, 0], [0.2, 0.3, 0.0], [0.05, 0, 0]]))
    assert d == pytest.approx([0.2, -0.1, np.hypot(0.1, 0.1), -0.05])
    assert np.allclose(g[0], [1, 0, 0]) and np.allclose(g[3], [1, 0, 0])


def test_union_takes_the_nearest():
    a = Primitive.from_pose("a", "sphere", (0, 0, 0), (0, 0, 0), (0.1,) * 3)
    b = Primitive.from_pose("b", "sphere", (1, 0, 0), (0, 0, 0), (0.1,) * 3)
    field = PrimitiveField([a, b])
    d, g = field.distance_and_gradient(np.array([[0.8, 0, 0]]))
    assert d[0] == pytest.approx(0.1) and np.allclose(g[0], [-1, 0, 0])
    assert field.nearest(np.array([[0.8, 0, 0]]))[1] == ["b"]


def test_sphere_and_cylinder_values():
    ball = Primitive.from_pose("s", "sphere", (1, 0, 0), (0, 0, 0), (0.1,) * 3)
    d, g = ball.distance_and_gradient(np.array([[1.5, 0, 0], [1, 0, 0.05]]))
    assert d == pytest.approx([0.4, -0.05]) and np.allclose(g, [[1, 0, 0], [0, 0, 1]])
    # a cylinder along z (radius 0.1, length 0.4): beside, above, inside nearer the side / the cap
    cyl = Primitive.from_pose("c", "cylinder", (0, 0, 0), (0, 0, 0), (0.1, 0.1, 0.2))
    pts = np.array([[0.3, 0, 0], [0, 0, 0.5], [0.08, 0, 0], [0, 0, 0.19], [0.2, 0, 0.3]])
    d, g = cyl.distance_and_gradient(pts)
    assert d == pytest.approx([0.2, 0.3, -0.02, -0.01, np.hypot(0.1, 0.1)])
    assert np.allclose(g[:4], [[1, 0, 0], [0, 0, 1], [1, 0, 0], [0, 0, 1]])
    with pytest.raises(ValueError, match="unknown kind 'cone'"):
        Primitive.from_pose("x", "cone", (0, 0, 0), (0, 0, 0), (0.1,) * 3)
