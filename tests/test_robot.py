"""The reduced iCub model: limits, frames, Jacobians, batched kinematics against pinocchio."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from factorgraph_planner.robot.ik import (
    solve_pointing_ik,
    solve_pose_ik_batch,
    solve_position_ik,
    solve_position_ik_batch,
)
from factorgraph_planner.robot.kinematics import BatchedKinematics
from factorgraph_planner.robot.model import Robot
from factors import numerical_jacobian
from tests.jacobians import assert_jacobian
from tests.toy_robot import JOINTS, urdf_text


def test_reduced_model_and_limits(robot, seed_scene):
    assert robot.nq == 10 and robot.joint_names == seed_scene.robot.joints
    # limits from the URDF (l_elbow: 15 to 106 degrees), velocity limits from the scene
    i = robot.joint_names.index("l_elbow")
    assert np.isclose(robot.lower[i], np.deg2rad(15.0), atol=1e-3)
    assert np.isclose(robot.upper[i], np.deg2rad(106.0), atol=1e-2)
    assert np.all(robot.velocity_limit == 1.0)
    assert robot.full_model.velocityLimit.max() >= 50000  # the URDF's placeholder, not used


def test_collision_geometry_of_moving_links(robot):
    names = {lk.name for lk in robot.moving_links}
    assert {"chest", "l_upper_arm", "l_forearm", "l_hand", "torso_1"} <= names
    assert not {"l_upper_leg", "root_link"} & names  # fixed: not moved by planned joints
    hand = next(lk for lk in robot.moving_links if lk.name == "l_hand")
    assert 0.1 < hand.mesh.extents.max() < 0.2  # metres (the STL is in mm, scaled)


def test_frame_jacobian_matches_finite_differences(robot, rng):
    q = rng.uniform(robot.lower, robot.upper)
    assert_jacobian(robot.frame_jacobian(q)[:3], numerical_jacobian(robot.frame_position, q), what="l_hand")


def test_batched_kinematics_matches_pinocchio(robot, rng):
    kin = BatchedKinematics(robot)
    Q = rng.uniform(robot.lower, robot.upper, size=(20, robot.nq))
    jid, pt = kin.frame_point("l_hand")
    c, J = kin.point_jacobians(Q, np.array([jid]), pt[None])
    Rf, Jw = kin.frame_rotation_jacobian(Q, "l_hand")
    for b in range(len(Q)):
        assert np.allclose(c[b, 0], robot.frame_position(Q[b]), atol=1e-12)
        Jp = robot.frame_jacobian(Q[b])
        assert np.allclose(J[b, 0], Jp[:3], atol=1e-12)
        assert np.allclose(Jw[b], Jp[3:], atol=1e-12)
        assert np.allclose(Rf[b], robot.frame_placement(Q[b]).rotation, atol=1e-12)
    # the pair-wise path agrees with the dense one
    pairs = (np.array([0, 5, 7]), np.array([0, 0, 0]))
    cp, Jp2 = kin.point_jacobians(Q, np.array([jid]), pt[None], pairs)
    assert np.allclose(cp, c[pairs[0], 0]) and np.allclose(Jp2, J[pairs[0], 0])


def test_directional_jacobians_contract_the_point_jacobians(robot, rng):
    # the hinge families' gradients u^T dc/dq (of one point, and of the difference of two
    # points: the two hands and the chest, on different branches) against the full Jacobians
    kin = BatchedKinematics(robot)
    Q = rng.uniform(robot.lower, robot.upper, size=(6, robot.nq))
    joints = np.array([kin.frame_point(f)[0] for f in ("l_hand", "r_hand", "chest")])
    local = np.array([kin.frame_point(f)[1] for f in ("l_hand", "r_hand", "chest")]) + 0.01
    b = np.array([0, 1, 2, 3, 4, 5, 5])
    s, t = np.array([0, 1, 2, 0, 1, 0, 2]), np.array([1, 2, 0, 2, 0, 0, 1])
    u = rng.standard_normal((len(b), 3))
    _, J = kin.point_jacobians(Q, joints, local)
    n = robot.nq
    one = kin.directional_jacobians(Q, joints, local, (b, s), u)
    assert one.shape == (len(b), n)
    assert np.allclose(one, np.einsum("mi,mij->mj", u, J[b, s]), atol=1e-13)
    two = kin.directional_jacobians(Q, joints, local, (b, s), u, minus=t, width=2 * n, scale=-2.0)
    assert two.shape == (len(b), 2 * n) and not two[:, n:].any()
    assert np.allclose(two[:, :n], -2.0 * np.einsum("mi,mij->mj", u, J[b, s] - J[b, t]), atol=1e-13)
    assert not two[5].any()  # a point minus itself


def test_compiled_batch_ik_is_the_single_configuration_ik_row_by_row(robot, seed_scene, rng):
    # the batch IK (one compiled loop over rows) against pinocchio's one-configuration IK,
    # the same damped least squares: the same joints and errors to rounding, whether a row
    # converges, stalls at a limit or runs out of iterations
    kin = BatchedKinematics(robot)
    seeds = np.vstack([rng.uniform(robot.lower, robot.upper, size=(12, robot.nq)), seed_scene.robot.start])
    targets = np.vstack([rng.uniform([-0.45, -0.35, -0.05], [-0.1, 0.1, 0.35], size=(12, 3)),
                         seed_scene.target.position])
    for iterations in (5, 60):
        Q, E = solve_position_ik_batch(kin, robot.end_effector, targets, seeds, robot.lower, robot.upper,
                                       iterations=iterations)
        for b in range(len(seeds)):
            q, e = solve_position_ik(robot, targets[b], seeds[b], iterations=iterations)
            np.testing.assert_allclose(Q[b], q, atol=1e-9)
            assert E[b] == pytest.approx(e, abs=1e-9)
        assert np.all(Q >= robot.lower) and np.all(Q <= robot.upper)
    assert (E < 0.01).sum() >= 3  # rows that reach a target (the test is not only of stalled rows)


def test_urdf_path_loading(robot, seed_scene):
    from factorgraph_planner.robot.model import Robot

    r2 = Robot(seed_scene.robot.joints, model=None, urdf=robot.urdf_path)
    q = np.asarray(seed_scene.robot.start)
    assert np.allclose(r2.frame_position(q), robot.frame_position(q))
    assert len(r2.links) == len(robot.links)  # package:// meshes resolved from the URDF's folders


def test_held_joints_stay_within_their_limits(robot, seed_scene):
    """A joint the scene does not set is held at 0 clipped into its limits (the iCub's
    r_elbow at its 0.26 rad stop, where PyBullet holds it too); a value outside them is an
    error naming the field."""
    import pytest

    from factorgraph_planner.errors import PlannerInputError
    from factorgraph_planner.robot.model import Robot

    full = robot.full_model
    k = full.idx_qs[full.getJointId("r_elbow")]
    assert robot.q_locked[k] == full.lowerPositionLimit[k] > 0.2
    lo, hi = full.lowerPositionLimit, full.upperPositionLimit
    assert np.all(robot.q_locked >= lo) and np.all(robot.q_locked <= hi)
    bad = seed_scene.robot.model_copy(update={"fixed": {"r_elbow": 0.0}})
    with pytest.raises(PlannerInputError, match=r"robot\.fixed\.r_elbow.*outside the joint's limits"):
        Robot.from_spec(bad, seed_scene.source)


def test_a_file_that_is_no_urdf_is_refused_naming_the_field(tmp_path):
    import pytest

    from factorgraph_planner.errors import PlannerInputError
    from factorgraph_planner.robot.model import Robot

    bad = tmp_path / "arm.urdf"
    bad.write_text("<robot><link></robot>")
    with pytest.raises(PlannerInputError, match="arm.urdf is not a URDF pinocchio can read") as err:
        Robot(["shoulder"], model=None, urdf=bad)
    assert err.value.field == "robot.urdf"


@pytest.mark.long(seconds=3)
def test_link_geometry_read_from_the_cache_is_the_one_built(robot, tmp_path, monkeypatch):
    from factorgraph_planner.robot.link_geometry import robot_links

    monkeypatch.setenv("FGP_CACHE_DIR", str(tmp_path))
    built = robot_links(robot)  # an empty cache: built from the URDF, then written
    assert len(list(tmp_path.glob("links-*.npz"))) == 1
    cached = robot_links(robot)
    assert len(cached) == len(built) == 39
    for a, b in zip(built, cached):
        assert (a.name, a.joint_id, a.radius) == (b.name, b.joint_id, b.radius)
        assert np.array_equal(a.joint_M_geom.homogeneous, b.joint_M_geom.homogeneous)
        for x, y in ((a.mesh.vertices, b.mesh.vertices), (a.mesh.faces, b.mesh.faces), (a.centre, b.centre),
                     (a.hull_vertices, b.hull_vertices), (a.hull_faces, b.hull_faces)):
            assert np.array_equal(np.asarray(x), np.asarray(y))


def _toy_with_mesh_hand(folder, mesh) -> Robot:
    """The toy arm with its hand's collision box replaced by the mesh file `mesh` (written)."""
    hand = folder / "hand.stl"
    mesh.export(hand)
    urdf = folder / "toy_mesh.urdf"
    urdf.write_text(urdf_text().replace('<box size="0.08 0.04 0.02"/>', f'<mesh filename="{hand}"/>', 1))
    return Robot(JOINTS, model=None, urdf=urdf)


def test_link_geometry_is_built_again_when_a_mesh_changes_or_the_cache_is_bad(tmp_path, monkeypatch):
    monkeypatch.setenv("FGP_CACHE_DIR", str(tmp_path / "cache"))

    def hand_faces(robot):
        return len(next(lk for lk in robot.links if lk.name == "l_hand").mesh.faces)

    assert hand_faces(_toy_with_mesh_hand(tmp_path, trimesh.creation.box((0.08, 0.04, 0.02)))) == 12
    # the same URDF, the mesh file rewritten: the cache's record of it no longer holds
    assert hand_faces(_toy_with_mesh_hand(tmp_path, trimesh.creation.icosphere(1, 0.03))) == 80
    (cache,) = (tmp_path / "cache").glob("links-*.npz")
    cache.write_bytes(b"not a cache")
    assert hand_faces(Robot(JOINTS, model=None, urdf=tmp_path / "toy_mesh.urdf")) == 80


def test_velocity_limits_come_from_the_urdf_unless_the_scene_gives_them(tmp_path, seed_scene):
    from factorgraph_planner.scene import DEFAULT_VELOCITY_LIMIT

    urdf = tmp_path / "toy.urdf"
    urdf.write_text(urdf_text().replace('velocity="2.0"', 'velocity="2.5"', 1))
    toy = Robot(JOINTS, model=None, urdf=urdf)
    assert toy.velocity_limit.tolist() == [2.5, 2.0, 2.0, 2.0]  # the URDF's, joint by joint
    given = Robot(JOINTS, model=None, urdf=urdf, velocity_limits=[0.5] * 4)  # a scene's value wins
    assert given.velocity_limit.tolist() == [0.5] * 4
    # the iCub's URDF says 1e4 rad/s and more (placeholders): the default then
    spec = seed_scene.robot.model_copy(update={"velocity_limit": None})
    assert np.all(Robot.from_spec(spec).velocity_limit == DEFAULT_VELOCITY_LIMIT)


def test_pointing_ik_places_the_hand_and_points_its_axis(robot, seed_scene, rng):
    # a pose the arm can take (a configuration's own hand position and palm normal) from a
    # start 0.2 rad away in every joint: met to 0.1 mm and 0.1 deg; damping the torso's
    # steps makes the arm do more of the same task
    axis = np.array([0.0, -1.0, 0.0])
    q_goal = np.clip(np.asarray(seed_scene.robot.start) + rng.uniform(-0.3, 0.3, robot.nq),
                     robot.lower + 0.2, robot.upper - 0.2)
    M = robot.frame_placement(q_goal)
    p, v = M.translation.copy(), M.rotation @ axis
    q0 = np.clip(q_goal + 0.2 * rng.choice([-1.0, 1.0], robot.nq), robot.lower, robot.upper)
    q, err, angle = solve_pointing_ik(robot, p, axis, v, q0, stall=1e-10)
    assert err <= 1e-4 and angle <= 0.1
    assert np.all(q >= robot.lower - 1e-12) and np.all(q <= robot.upper + 1e-12)
    torso = [robot.joint_names.index(j) for j in ("torso_pitch", "torso_roll", "torso_yaw")]
    damping = np.zeros(robot.nq)
    damping[torso] = 1.0
    q_held, err_held, _ = solve_pointing_ik(robot, p, axis, v, q0, stall=1e-10, joint_damping=damping)
    assert err_held <= 1e-3
    assert np.abs(q_held - q0)[torso].max() < np.abs(q - q0)[torso].max()


def test_batched_pose_ik_meets_a_reachable_pose_with_its_roll_in_either_sense(robot, seed_scene, rng):
    # poses the arm can take (configurations' own hand positions, palm normals and the axis
    # across the palm), from starts 0.2 rad away: met to 0.1 mm and 0.1 deg like the
    # single-configuration pointing IK, the closing axis's sense left free
    axis, across = np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 0.0])
    kin = BatchedKinematics(robot)
    goals = np.clip(np.asarray(seed_scene.robot.start) + rng.uniform(-0.3, 0.3, (6, robot.nq)),
                    robot.lower + 0.2, robot.upper - 0.2)
    placements = [robot.frame_placement(q).copy() for q in goals]
    p = np.array([M.translation for M in placements])
    v = np.array([M.rotation @ axis for M in placements])
    c = np.array([M.rotation @ across for M in placements]) * rng.choice([-1.0, 1.0], (6, 1))
    q0 = np.clip(goals + 0.2 * rng.choice([-1.0, 1.0], goals.shape), robot.lower, robot.upper)
    Q, E, A = solve_pose_ik_batch(kin, robot.end_effector, p, axis, v, q0, robot.lower, robot.upper,
                                  closing_axis=across, closings=c, iterations=200, tol=1e-5)
    assert np.all(E <= 1e-4) and np.all(A <= 0.1)
    for b in range(len(goals)):
        R = robot.frame_placement(Q[b]).rotation
        assert abs((R @ across) @ c[b]) >= np.cos(np.radians(0.1))
        q1, e1, a1 = solve_pointing_ik(robot, p[b], axis, v[b], q0[b], closing_axis=across, closing=c[b])
        assert e1 <= 1e-4 and a1 <= 0.1
    # without the roll, only the axis is held
    _, E2, A2 = solve_pose_ik_batch(kin, robot.end_effector, p, axis, v, q0, robot.lower, robot.upper)
    assert np.all(E2 <= 1e-4) and np.all(A2[:, 0] <= 0.1) and np.all(A2[:, 1] == 0.0)
