"""Exact geometry: fcl distances against hand-computed values; the trajectory check."""

from __future__ import annotations

import fcl
import numpy as np
import pytest

from factorgraph_planner.geometry.world import World, obstacle_model
from factorgraph_planner.scene import BoxObstacle, SphereObstacle


def _dist(a, b) -> float:
    return fcl.distance(a.obj, b.obj, fcl.DistanceRequest(), fcl.DistanceResult())


def test_fcl_distance_box_and_sphere_hand_computed():
    box = obstacle_model(BoxObstacle(type="box", name="b", size=(0.2, 0.4, 0.1), position=(0, 0, 0)))
    ball = obstacle_model(SphereObstacle(type="sphere", name="s", radius=0.05, position=(0.3, 0, 0)))
    assert _dist(box, ball) == pytest.approx(0.3 - 0.1 - 0.05, abs=1e-6)
    # towards a corner of the box: distance from the corner (0.1, 0.2, 0.05)
    ball2 = obstacle_model(SphereObstacle(type="sphere", name="s2", radius=0.05, position=(0.2, 0.3, 0.15)))
    assert _dist(box, ball2) == pytest.approx(np.linalg.norm([0.1, 0.1, 0.1]) - 0.05, abs=1e-6)
    # a rotated box: 90 degrees about z swaps its x and y extents
    rot = obstacle_model(
        BoxObstacle(type="box", name="r", size=(0.2, 0.4, 0.1), position=(0, 0, 0), rpy=(0, 0, np.pi / 2))
    )
    assert _dist(rot, ball) == pytest.approx(0.3 - 0.2 - 0.05, abs=1e-6)
    # and the factor-side primitive agrees with fcl
    d, _ = rot.primitive.distance_and_gradient(np.array([[0.3, 0.0, 0.0]]))
    assert d[0] - 0.05 == pytest.approx(_dist(rot, ball), abs=1e-9)


def test_seed_start_is_clear_and_hand_under_tabletop(seed_scene, robot, world):
    d, link, obs = world.start_clearance()
    assert d > seed_scene.planning.clearance and obs == "table"
    q = np.asarray(seed_scene.robot.start)
    assert world.self_collisions(q) == []
    hand = robot.frame_position(q)
    table = seed_scene.obstacles[0]
    cx, cy, cz = table.position
    sx, sy, sz = table.size
    assert hand[2] < cz - sz / 2  # below the tabletop's underside
    assert abs(hand[0] - cx) < sx / 2 and abs(hand[1] - cy) < sy / 2  # under its footprint
    # the exact distance is no larger than the vertex-based upper bound of the nearest link
    lk = next(i for i, link_geom in enumerate(world.links) if link_geom.name == link)
    R, p = world.kin.joint_frames(q[None])
    j = world.links[lk].joint_id
    verts = np.asarray(world.links[lk].mesh.vertices) @ R[0, j].T + p[0, j]
    upper = world.obstacles[0].primitive.distance_and_gradient(verts)[0].min()
    assert d <= upper + 1e-9 and upper - d < 0.01


def test_check_flags_each_violation(seed_scene, robot, world):
    q0 = np.asarray(seed_scene.robot.start)
    t = np.linspace(0, 6, 50)
    still = np.tile(q0, (50, 1))
    rep = world.check(t, still)
    assert not rep.success and "final end-effector error" in rep.reasons[0]
    assert rep.min_clearance_m > 0.01 and rep.colliding_steps == 0
    fast = still.copy()
    fast[25:, 3] += 0.5  # a 0.5 rad jump in 0.12 s
    assert any("velocity limit" in r for r in world.check(t, fast).reasons)
    out = still.copy()
    out[10:, 6] = robot.upper[6] + 0.1
    out[10:12, 6] = np.linspace(q0[6], robot.upper[6] + 0.1, 2)
    assert any("joint limits" in r for r in world.check(np.linspace(0, 600, 50), out).reasons)
    shifted = still + 0.01
    assert any("does not begin at the start" in r for r in world.check(t, shifted).reasons)
    bad = still.copy()
    bad[3, 2] = np.nan
    rep = world.check(t, bad)
    assert not rep.success and "NaN" in rep.reasons[0]


def test_check_finds_the_table_through_the_hand(seed_scene, world):
    q0 = np.asarray(seed_scene.robot.start)
    up = q0 + np.array([0.3, 0, 0, -0.5, 0, 0, 0.3, 0, 0, 0])  # lifts the hand through the table
    t = np.linspace(0, 6, 200)
    rep = world.check(t, np.linspace(q0, up, 200))
    assert not rep.success
    assert rep.colliding_obstacles == ["table"] and rep.min_clearance_m < 0
    assert "table" in rep.as_dict()["reason"]


def test_fail_fast_check_gives_the_same_verdict(seed_scene, world, seed_plan):
    q0 = np.asarray(seed_scene.robot.start)
    up = q0 + np.array([0.3, 0, 0, -0.5, 0, 0, 0.3, 0, 0, 0])
    t = np.linspace(0, 6, 200)
    q = np.linspace(q0, up, 200)
    full, fast = world.check(t, q), world.check(t, q, fail_fast=True)
    assert not full.success and not fast.success and fast.extra == {"fail_fast": True}
    assert 1 <= fast.colliding_steps <= full.colliding_steps and "table" in fast.reasons[0]
    traj = seed_plan.trajectory
    ok, ok_fast = world.check(traj.t, traj.q), world.check(traj.t, traj.q, fail_fast=True)
    assert ok.success and ok_fast.success and ok_fast.as_dict() == ok.as_dict()


def test_hull_bounds_are_below_the_exact_distances(world, robot, rng):
    # the check skips a link's exact query when its convex hull is far enough: that is only
    # sound if the hull's distance never exceeds the mesh's
    Q = np.vstack([rng.uniform(robot.lower, robot.upper, size=(6, robot.nq)), world.scene.robot.start])
    R, p = world._joint_frames(Q)
    for b in range(len(Q)):
        for i in range(len(world.links)):
            assert world._hull_bound(i, 0, R[b], p[b]) <= world._exact(i, 0, R[b], p[b])


def test_configuration_free_is_the_verdict_of_distance_and_self_collisions(world, robot, seed_plan, rng):
    # the early exits (bounds, the first close pair, the first self-contact) never change
    # the verdict of the full queries, at clearances on both sides of the distances
    Q = np.vstack([rng.uniform(robot.lower, robot.upper, size=(10, robot.nq)), seed_plan.trajectory.q[::60]])
    verdicts = []
    for q in Q:
        d = world.distance(q)[0]
        touching = bool(world.self_collisions(q))
        for clearance in (0.0, 0.01, d - 1e-4, d + 1e-4, 0.1):
            free = world.configuration_free(q, clearance)
            assert free == (d >= clearance and not touching)
            verdicts.append(free)
    assert any(verdicts) and not all(verdicts)


@pytest.mark.long(seconds=9)
def test_check_reports_the_exact_minimum_clearance(world, seed_plan):
    # the bounds only skip queries that cannot lower the minimum: it equals the brute-force
    # minimum over every checked configuration, link and obstacle
    traj = seed_plan.trajectory
    idx = np.linspace(0, len(traj.t) - 1, 20).astype(int)
    report = world.check(traj.t[idx], traj.q[idx])
    Q = world._densify(traj.q[idx], max(world.scene.planning.clearance, 0.005) / 2)
    assert report.checked_configurations == len(Q)
    R, p = world._joint_frames(Q)
    brute = min(world._exact(i, k, R[b], p[b]) for b in range(len(Q)) for i in range(len(world.links))
                for k in range(len(world.obstacles)))
    assert report.min_clearance_m == pytest.approx(brute, abs=1e-12)


def test_self_collision_is_detected(world, robot):
    # left arm swung across the chest
    q = np.zeros(robot.nq)
    names = robot.joint_names
    q[names.index("l_shoulder_pitch")] = -1.2
    q[names.index("l_shoulder_roll")] = 0.0
    q[names.index("l_shoulder_yaw")] = 1.39
    q[names.index("l_elbow")] = 1.85
    q = np.clip(q, robot.lower, robot.upper)
    assert world.self_collisions(q), "arm folded onto the chest must touch it"
    assert ("l_forearm", "l_hand") in world.excluded_pairs or ("l_hand", "l_forearm") in world.excluded_pairs


def _every_mesh_test(world, R, p):
    """Self-contacts by fcl.collide at every configuration where two links' bounding
    spheres overlap: what the check's skipping must reproduce exactly."""
    import fcl

    c = world._link_centres(R, p)
    a, b = world.self_pairs[:, 0], world.self_pairs[:, 1]
    gap = np.linalg.norm(c[:, a] - c[:, b], axis=2) - world._link_radius[a] - world._link_radius[b]
    hits = set()
    for k, m in np.argwhere(gap < 0):
        ia, ib = world.self_pairs[m]
        if fcl.collide(world._link_object(ia, R[k], p[k]), world._link_object(ib, R[k], p[k]),
                       fcl.CollisionRequest(), fcl.CollisionResult()):
            hits.add((int(k), (world.links[ia].name, world.links[ib].name)))
    return hits


def _touching_motions(world, robot) -> list[np.ndarray]:
    """Two straight motions from the start that touch the robot itself: the left arm folding
    onto the chest, the torso swinging the idle right arm into the hip (150 steps each)."""
    names = robot.joint_names
    folded = np.zeros(robot.nq)
    for joint, value in (("l_shoulder_pitch", -1.2), ("l_shoulder_yaw", 1.39), ("l_elbow", 1.85)):
        folded[names.index(joint)] = value
    twisted = np.asarray(world.scene.robot.start, float).copy()
    twisted[names.index("torso_roll")], twisted[names.index("torso_yaw")] = -0.4, 0.6
    s = np.linspace(0.0, 1.0, 150)[:, None]
    start = np.asarray(world.scene.robot.start, float)
    return [np.clip(start + s * (goal - start), robot.lower, robot.upper) for goal in (folded, twisted)]


def test_self_collision_skips_only_what_cannot_touch(world, robot, seed_plan):
    # the seed plan (no contact) and the two touching motions: the hull bounds and
    # relative-motion skipping find every contact that testing every candidate
    # configuration finds, and nothing else
    contacts = 0
    for q in [seed_plan.trajectory.q] + _touching_motions(world, robot):
        R, p = world._joint_frames(world._densify(q, 0.005))
        brute = _every_mesh_test(world, R, p)
        assert set(world._self_collisions(R, p)) == brute
        contacts += len(brute)
        if brute:
            assert world._self_collisions(R, p, first_only=True)[0] in brute
    assert contacts > 20


def test_at_the_checks_resolution_every_touching_pair_is_still_found(world, robot, seed_plan):
    # with a resolution a pair is tested on its meshes only every `resolution` m of relative
    # motion: the contacts found are true ones, and every pair that touches on a motion is
    # found touching on it; the seed plan stays free of contact
    for motion in _touching_motions(world, robot):
        R, p = world._joint_frames(world._densify(motion, 0.005))
        brute = _every_mesh_test(world, R, p)
        hits = set(world._self_collisions(R, p, resolution=0.005))
        assert brute and hits <= brute and {pair for _, pair in hits} == {pair for _, pair in brute}
    R, p = world._joint_frames(world._densify(seed_plan.trajectory.q, 0.005))
    assert world._self_collisions(R, p, resolution=0.005) == []


def test_slab_spheres_hold_each_hull_and_bound_the_distances(world, robot, rng):
    from factorgraph_planner.geometry.world import slab_spheres

    tighter = 0
    for lk in robot.links:
        centres, radii = slab_spheres(lk.hull_vertices, lk.hull_faces)
        v = lk.hull_vertices
        w = rng.dirichlet(np.full(len(v), 0.05), size=2000)  # points inside the hull, many near its faces
        inside = np.vstack([v, w @ v])
        covered = (np.linalg.norm(inside[:, None] - centres[None], axis=2) <= radii[None] + 1e-12).any(axis=1)
        assert covered.all(), lk.name
        tighter += bool(radii.max() < 0.8 * lk.radius)
    assert tighter >= 10  # the long links' spheres are far smaller than their bounding sphere
    # the tightened bounds stay below the exact distances
    Q = np.vstack([rng.uniform(robot.lower, robot.upper, size=(6, robot.nq)), world.scene.robot.start])
    R, p = world._joint_frames(Q)
    bounds = world._bounds(R, p)
    flat = bounds.ravel().copy()
    world._tighten(flat, R, p, np.inf)
    tight = flat.reshape(bounds.shape)
    assert (tight >= bounds).all() and (tight > bounds + 0.01).any()
    for b in range(len(Q)):
        for i in range(len(world.links)):
            assert tight[b, i, 0] <= world._exact(i, 0, R[b], p[b]) + 1e-9


def test_the_distance_within_a_limit_is_the_distance_below_it(world, robot, rng):
    Q = np.vstack([rng.uniform(robot.lower, robot.upper, size=(12, robot.nq)), world.scene.robot.start])
    below = 0
    for q in Q:
        d = world.distance(q)[0]
        for limit in (0.01, 0.05, 0.2):
            got = world.distance_within(q, limit)
            if d < limit:
                assert got == pytest.approx(d, abs=1e-12)
                below += 1
            else:
                assert got == limit
    assert below >= 3  # configurations near or in the table, not only far ones


def test_the_compiled_slab_test_is_the_sphere_pairs_distance_test(world, robot, rng):
    # `check_kernels.slabs_meet` against the sphere pairs' distances written out in numpy,
    # for every moving link pair of the self-collision test at random configurations
    from factorgraph_planner.geometry.check_kernels import slabs_meet

    Q = rng.uniform(robot.lower, robot.upper, size=(40, robot.nq))
    R, p = world._joint_frames(Q)
    S, ks = world._shapes, np.arange(len(Q))
    met_somewhere = 0
    for ia, ib in world.self_pairs:
        ja, jb = world._link_joint[ia], world._link_joint[ib]
        ca = np.einsum("kab,sb->ksa", R[:, ja], S.slab_centres[ia]) + p[:, ja][:, None]
        cb = np.einsum("kab,sb->ksa", R[:, jb], S.slab_centres[ib]) + p[:, jb][:, None]
        gap = (np.linalg.norm(ca[:, :, None] - cb[:, None], axis=3) - S.slab_radii[ia][:, None]
               - S.slab_radii[ib])
        expected = gap.reshape(len(ks), -1).min(axis=1) <= 0
        got = slabs_meet(R, p, int(ja), int(jb), S.slab_centres[ia], S.slab_radii[ia], S.slab_centres[ib],
                         S.slab_radii[ib], ks)
        np.testing.assert_array_equal(got, expected)
        met_somewhere += bool(expected.any())
    assert met_somewhere >= 5  # the test holds pairs that meet, not only apart ones


def test_with_scene_keeps_the_models_of_unchanged_obstacles(seed_scene, world):
    # an update's new world rebuilds only what changed: the table keeps its model, a new box
    # gets one, and a moved box gets a new one at its new place
    box = BoxObstacle(type="box", name="box", position=(0.3, 0.1, 0.1), size=(0.06, 0.06, 0.06))
    with_box = world.with_scene(seed_scene.model_copy(update={"obstacles": [*seed_scene.obstacles, box]}))
    assert all(a is b for a, b in zip(with_box.obstacles, world.obstacles))
    assert with_box.obstacles[-1].name == "box"
    moved = box.model_copy(update={"position": (0.3, 0.2, 0.1)})
    later = with_box.with_scene(
        seed_scene.model_copy(update={"obstacles": [*seed_scene.obstacles, moved]}))
    assert later.obstacles[0] is world.obstacles[0]
    assert later.obstacles[-1] is not with_box.obstacles[-1]
    assert np.allclose(later.obstacles[-1].primitive.p, (0.3, 0.2, 0.1))
    # and the factors' field sees the moved box
    here = np.array([[0.3, 0.2, 0.1]])
    inside, outside = (w.field.distance_and_gradient(here)[0][0] for w in (later, with_box))
    assert inside < 0 < outside


def test_check_prefilters_match_their_numpy_forms(world, robot, rng):
    # the compiled bounding-sphere overlaps and relative-motion bounds of the self-collision
    # check: the same as the numpy expressions they replace, and the bound holds for every
    # mesh vertex of the moving link
    from factorgraph_planner.geometry.check_kernels import overlapping_pairs

    walk = np.cumsum(0.03 * rng.standard_normal((60, robot.nq)), axis=0)
    Q = np.clip(np.asarray(world.scene.robot.start) + walk, robot.lower, robot.upper)
    R, p = world._joint_frames(Q)
    c = world._link_centres(R, p)
    a, b = world.self_pairs[:, 0], world.self_pairs[:, 1]
    reach = world._link_radius[a] + world._link_radius[b]
    d = c[:, a] - c[:, b]
    near = np.einsum("bmi,bmi->bm", d, d) < reach[None] ** 2
    assert np.array_equal(overlapping_pairs(c, a, b, reach), near)
    for ia, ib in world.self_pairs[:: max(len(world.self_pairs) // 12, 1)]:
        ja, jb = world._link_joint[ia], world._link_joint[ib]
        moved = world._relative_motion(R, p, ia, ib)
        b_R_a = np.einsum("bki,bkj->bij", R[:, jb], R[:, ja])
        centre = p[:, ja] + R[:, ja] @ world._link_centre[ia]
        b_c = np.einsum("bki,bk->bi", R[:, jb], centre - p[:, jb])
        cos = (np.einsum("bij,bij->b", b_R_a[:-1], b_R_a[1:]) - 1.0) / 2.0
        turn = np.arccos(np.clip(cos, -1, 1)) * world._link_radius[ia]
        step = np.linalg.norm(np.diff(b_c, axis=0), axis=1) + turn
        assert moved == pytest.approx(np.concatenate([[0.0], np.cumsum(step)]), rel=1e-12, abs=1e-15)
        verts = np.asarray(world.links[ia].mesh.vertices)  # in ja's frame -> jb's frame at each configuration
        root = np.einsum("bij,vj->bvi", R[:, ja], verts) + (p[:, ja] - p[:, jb])[:, None]
        in_b = np.einsum("bki,bvk->bvi", R[:, jb], root)
        assert (np.linalg.norm(in_b - in_b[:1], axis=2).max(axis=1) <= moved + 1e-9).all()


def test_ascending_gives_what_a_sorted_loop_reads(rng):
    from factorgraph_planner.geometry.world import _ascending

    values = rng.uniform(-0.1, 1.0, 500)
    for cut, limit in ((0.05, 0.2), (0.05, 0.01), (0.3, np.inf), (-1.0, 0.5)):
        got = list(_ascending(values, cut, lambda limit=limit: limit))
        order = np.argsort(values, kind="stable")
        assert got == [int(i) for i in order if values[i] < max(cut, limit)]


@pytest.mark.parametrize("content, words", [
    ("this is not a mesh\n", "the mesh has no triangles"),  # a text .stl trimesh reads as nothing
    ("", "the mesh has no triangles"),
])
def test_a_mesh_file_that_holds_no_mesh_is_refused_naming_the_obstacle(tmp_path, seed_scene, robot, content,
                                                                         words):
    from factorgraph_planner.errors import PlannerInputError
    from factorgraph_planner.scene import MeshObstacle

    bad = tmp_path / "part.stl"
    bad.write_text(content)
    mesh = MeshObstacle(type="mesh", name="part", file=bad, position=(-0.3, 0.2, 0.3))
    scene = seed_scene.model_copy(update={"obstacles": [*seed_scene.obstacles, mesh]})
    with pytest.raises(PlannerInputError, match=words) as err:
        World(scene, robot)
    assert err.value.field == "obstacles.1" and str(bad) in str(err.value)


def test_the_link_pair_classification_read_from_the_cache_is_the_one_computed(seed_scene, robot, world,
                                                                               tmp_path, monkeypatch):
    from factorgraph_planner.geometry.world import World

    monkeypatch.setenv("FGP_CACHE_DIR", str(tmp_path))
    computed = World(seed_scene, robot)  # an empty cache: classified, then written
    assert len(list(tmp_path.glob("linkpairs-*.json"))) == 1

    def no_classifying(self):
        raise AssertionError("classified again")

    monkeypatch.setattr(World, "_classify_link_pairs", no_classifying)
    cached = World(seed_scene, robot)
    assert np.array_equal(cached.self_pairs, computed.self_pairs)
    assert cached.excluded_pairs == computed.excluded_pairs
    assert np.array_equal(cached.self_pairs, world.self_pairs) and len(cached.self_pairs) > 100
    # another start is another classification
    moved = seed_scene.model_copy(update={"robot": seed_scene.robot.model_copy(
        update={"start": [v + 0.05 for v in seed_scene.robot.start]})})
    with pytest.raises(AssertionError, match="classified again"):
        World(moved, robot)


def test_per_obstacle_distances_and_the_clearance_profile(robot, seed_scene):
    from factorgraph_planner.planning.problem import TrajectoryProblem
    from factorgraph_planner.robot.ik import solve_position_ik
    from factorgraph_planner.scene import Scene
    from tests.conftest import SCENES

    board = Scene.load(SCENES / "icub_board_reach.yaml")
    world = World(board, robot)
    rng = np.random.default_rng(3)
    Q = rng.uniform(robot.lower, robot.upper, (6, robot.nq))
    for q in Q:  # per obstacle, and their least is `distance`'s
        d = world.obstacle_distances(q)
        assert d.shape == (2,) and d.min() == pytest.approx(world.distance(q)[0], abs=1e-9)
        R, p = world._joint_frames(q)
        for k in range(2):  # each the least over every link, exactly
            exact = min(world._exact(i, k, R[0], p[0]) for i in range(len(world.links)))
            assert d[k] == pytest.approx(exact, abs=1e-9)
    # the start's IK of the seed target puts the held right hand into the hip
    problem = TrajectoryProblem.from_scene(seed_scene, robot=robot, support_states=4)
    q_bad, _ = solve_position_ik(robot, problem.target, problem.q_start)
    distances, self_contact = problem.world.clearance_profile(np.stack([problem.q_start, q_bad]))
    assert distances.shape == (2, 1) and self_contact.tolist() == [False, True]
    assert distances[1, 0] < 0 < distances[0, 0]  # and into the table
