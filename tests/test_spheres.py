"""The body-sphere approximation is conservative and cached."""

from __future__ import annotations

import numpy as np

from factorgraph_planner.robot.spheres import fit_body_spheres


def test_spheres_cover_every_vertex_of_left_arm_and_torso(robot, tmp_path, monkeypatch):
    monkeypatch.setenv("FGP_CACHE_DIR", str(tmp_path))
    links = [lk for lk in robot.moving_links if lk.name.startswith(("l_", "torso", "chest"))]
    assert {"l_hand", "l_forearm", "l_upper_arm", "torso_1", "torso_2", "chest"} <= {lk.name for lk in links}
    spheres = fit_body_spheres(robot, links, use_cache=False)
    assert spheres.coverage == 1.0
    # independent check: every vertex of every link inside one of its link's spheres
    for lk in links:
        m = np.array([name == lk.name for name in spheres.links])
        v = np.asarray(lk.mesh.vertices)
        d = np.linalg.norm(v[:, None] - spheres.centres[m][None], axis=2) - spheres.radii[m][None]
        assert d.min(axis=1).max() <= 1e-9, lk.name
    assert 0.0 < spheres.max_overshoot_m < 0.05
    print(
        f"{len(spheres)} spheres, coverage {spheres.coverage:.3f}, "
        f"largest overshoot {spheres.max_overshoot_m * 100:.1f} cm"
    )


def test_spheres_are_cached_on_disk(robot, tmp_path, monkeypatch):
    monkeypatch.setenv("FGP_CACHE_DIR", str(tmp_path))
    links = [lk for lk in robot.moving_links if lk.name == "l_hand"]
    first = fit_body_spheres(robot, links)
    files = list(tmp_path.glob("spheres-*.json"))
    assert len(files) == 1
    second = fit_body_spheres(robot, links)
    assert np.array_equal(first.centres, second.centres) and np.array_equal(first.radii, second.radii)
