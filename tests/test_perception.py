"""Perception: point clouds in, Open3D segmentation, grid SDF and hulls, planning on them."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.geometry.distance_field import Primitive
from factorgraph_planner.geometry.grid_field import ConvexPolytope, GridSDF
from factorgraph_planner.perception.pointcloud import Cloud, read_cloud
from tests.conftest import SCENES, shared_data


def test_grid_sdf_is_close_to_the_exact_box_distance_and_its_gradient_is_exact():
    box = trimesh.creation.box(extents=[0.3, 0.2, 0.1])
    sdf = GridSDF.from_meshes([box], [-0.3, -0.3, -0.25], [0.3, 0.3, 0.25], spacing=0.01)
    exact = Primitive.from_pose("b", "box", [0, 0, 0], [0, 0, 0], [0.15, 0.1, 0.05])
    rng = np.random.default_rng(0)
    X = rng.uniform([-0.28, -0.28, -0.23], [0.28, 0.28, 0.23], (3000, 3))
    d, g = sdf.distance_and_gradient(X)
    # trilinear interpolation of exact node values: off only where the distance bends
    assert np.abs(d - exact.distance(X)).max() < 0.01 * np.sqrt(3) / 2
    h = 1e-6
    numeric = np.stack([(sdf.distance(X + h * e) - sdf.distance(X - h * e)) / (2 * h) for e in np.eye(3)], 1)
    assert np.abs(numeric - g).max() < 1e-5
    # every node's sign is right (the ray-parity sign of Open3D's signed distance is not)
    shape = np.array(sdf.values.shape)
    nodes = sdf.origin + sdf.spacing * np.stack(np.indices(shape), -1).reshape(-1, 3)
    truth = exact.distance(nodes)
    clear = np.abs(truth) > 1e-6
    assert np.all(np.sign(sdf.values.reshape(-1)[clear]) == np.sign(truth[clear]))
    # beyond the grid the value keeps growing (a lower bound of the true distance)
    far = np.array([[1.0, 0.0, 0.0]])
    assert 0.5 < sdf.distance(far)[0] <= exact.distance(far)[0] + 1e-6  # float32 node values


def test_convex_polytope_is_exact_inside_and_a_lower_bound_outside():
    box = trimesh.creation.box(extents=[0.2, 0.2, 0.2])
    poly = ConvexPolytope.from_mesh("b", box)
    exact = Primitive.from_pose("b", "box", [0, 0, 0], [0, 0, 0], [0.1, 0.1, 0.1])
    X = np.random.default_rng(1).uniform(-0.3, 0.3, (2000, 3))
    d, d_exact = poly.distance(X), exact.distance(X)
    inside = d_exact < 0
    assert np.allclose(d[inside], d_exact[inside])
    assert np.all(d[~inside] <= d_exact[~inside] + 1e-12)


def test_real_kinect_scans_table_and_objects():
    from factorgraph_planner.evaluation.perception import evaluate_folder, markdown_table

    rows = evaluate_folder(shared_data("pointclouds/mosd_learn"))
    print("\n" + markdown_table(rows))
    assert len(rows) == 10
    assert min(r.table_iou for r in rows) >= 0.95
    # the dataset's model-free ground truth: disjoint parts counted apart (see evaluation/perception.py)
    assert sum(r.found == r.segments for r in rows) >= 9
    # stacked boxes (learn17, learn21) are split at their concave crease, not merged
    by_scan = {r.scan: r for r in rows}
    assert by_scan["learn17"].found == 2 and by_scan["learn21"].found == 3
    # the dataset's overlap protocol (segments matched to the object they overlap most)
    assert min(r.f_measure for r in rows) >= 0.9


def test_the_overlap_f_measure_rewards_one_segment_per_object():
    from factorgraph_planner.evaluation.perception import overlap_f_measure, part_f_measure

    rng = np.random.default_rng(3)
    a, b = rng.uniform(0, 0.05, (200, 3)), rng.uniform(0, 0.05, (200, 3)) + [0.3, 0, 0]
    table = rng.uniform(0, 0.3, (300, 3)) - [0, 0, 0.5]  # far below: no point within the match radius
    points, labels = np.vstack([a, b, table]), np.r_[np.full(200, 20), np.full(200, 30), np.full(300, 1)]
    assert overlap_f_measure(points, labels, [a, b]) == {2: 1.0, 3: 1.0}
    merged = overlap_f_measure(points, labels, [np.vstack([a, b])])
    assert sorted(merged.values()) == [0.0, pytest.approx(2 * 0.5 / 1.5)]  # one object unmatched
    split = [a[a[:, 0] < 0.025], a[a[:, 0] >= 0.025], b]
    assert overlap_f_measure(points, labels, split)[2] == 1.0  # the protocol joins a split object
    assert part_f_measure(points, labels, split)[20] < 0.8  # the part measure does not
    with_table = overlap_f_measure(points, labels, [np.vstack([a, table]), b])
    assert with_table[2] == pytest.approx(2 * (200 / 500) / (1 + 200 / 500))  # precision 0.4


@pytest.fixture(scope="module")
def seen_seed(seed_scene, robot):
    from factorgraph_planner.sim.camera import perceive_scene

    return perceive_scene(seed_scene, robot)


def test_the_depth_camera_sees_the_table_and_not_the_robot(seen_seed, seed_scene):
    seen, _, report = seen_seed
    assert report["dropped_invalid_points"] > 0  # the noise model's dropouts, counted
    assert report["counts"]["without_robot"] < report["counts"]["downsampled"]  # robot points removed
    assert report["objects"] == 0  # nothing but the table: no robot part, no target marker
    table = seed_scene.obstacles[0]
    top = table.position[2] + table.size[2] / 2
    assert abs(-seen.segmentation.plane[3] - top) < 0.005  # plane offset = tabletop height
    assert report["sdf_error"]["points"] > 10_000
    assert report["sdf_error"]["max_m"] <= 0.01


def test_plan_against_the_perceived_table_is_verified_on_the_true_table(seen_seed, seed_scene, robot, world):
    from factorgraph_planner.planning.problem import TrajectoryProblem

    _, perceived_scene, _ = seen_seed
    problem = TrajectoryProblem.from_scene(perceived_scene, robot=robot)
    assert [o.name for o in problem.world.obstacles] == ["camera/table"]
    result = problem.solve()
    truth = world.check(result.trajectory.t, result.trajectory.q)
    assert truth.success, truth.reasons
    assert truth.min_clearance_m >= seed_scene.planning.clearance


def test_the_same_cloud_is_segmented_alike_every_time(seen_seed, seed_scene):
    # RANSAC's samples are drawn with a fixed seed: a benchmark on perceived scenes repeats
    from factorgraph_planner.perception.segmentation import segment_tabletop

    seen = seen_seed[0]
    points = seen.cloud.in_root()
    camera = seed_scene.perception.camera.position
    first, again = (segment_tabletop(points, camera) for _ in range(2))
    assert np.array_equal(first.plane, again.plane)
    assert np.array_equal(first.table_points, again.table_points)


def test_a_cloud_written_without_an_output_folder_goes_when_the_process_ends(seen_seed):
    import subprocess
    import sys
    from pathlib import Path

    cloud = Path(seen_seed[1].obstacles[0].file)
    assert cloud.is_file()  # the perceived scene names it, and it is there while the process runs
    scene = SCENES / "icub_table_reach.yaml"
    script = ("from factorgraph_planner.scene import Scene; from factorgraph_planner.sim.camera import "
              f"perceive_scene; print(perceive_scene(Scene.load({str(scene)!r}))[1].obstacles[0].file)")
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    written = Path(run.stdout.strip().splitlines()[-1])
    assert written.name == "cloud.pcd" and not written.exists() and not written.parent.parent.exists()


def test_board_scene_object_is_found_and_enclosed(robot):
    from factorgraph_planner.scene import Scene
    from factorgraph_planner.sim.camera import perceive_scene

    scene = Scene.load(SCENES / "icub_board_reach.yaml")
    seen, _, report = perceive_scene(scene, robot)
    assert report["objects"] == 1
    board = next(o for o in scene.obstacles if o.name != "table")
    hull = ConvexPolytope.from_mesh("hull", seen.models.meshes[1])
    assert hull.distance(np.array([board.position]))[0] < 0  # the board's centre is inside
    # one view cannot see the board's far edge: the hull cuts that corner (up to ~1.6 cm
    # too far behind the board, 0.7 % of the points); everywhere else within 1 cm
    assert report["sdf_error"]["p95_m"] <= 0.01


def _ascii_pcd(path, points):
    header = (
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {len(points)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(points)}\nDATA ascii\n"
    )
    path.write_text(header + "".join(" ".join(str(v) for v in p) + "\n" for p in points))
    return path


def test_bad_clouds_give_clear_messages(tmp_path):
    with pytest.raises(PlannerInputError, match="empty"):
        read_cloud(_ascii_pcd(tmp_path / "empty.pcd", []))
    with pytest.raises(PlannerInputError, match="no valid point") as err:
        read_cloud(_ascii_pcd(tmp_path / "nan.pcd", [[np.nan, np.nan, np.nan]] * 5))
    assert "nan.pcd" in str(err.value)
    some_nan = read_cloud(_ascii_pcd(tmp_path / "some.pcd", [[0, 0, 1], [np.nan, 0, 1], [0.1, 0, 1]]))
    assert len(some_nan) == 2 and some_nan.dropped_invalid == 1
    with pytest.raises(PlannerInputError, match="unsupported"):
        read_cloud(tmp_path / "cloud.xyz")
    with pytest.raises(PlannerInputError, match="not found"):
        read_cloud(tmp_path / "missing.ply")


def test_a_camera_pose_that_sees_nothing_of_the_workspace_is_reported(tmp_path, seed_scene, robot):
    from factorgraph_planner.perception.pipeline import perceive, scene_world
    from factorgraph_planner.perception.pointcloud import write_cloud
    from factorgraph_planner.scene import Scene

    plane = np.stack(np.meshgrid(np.linspace(-0.3, 0.3, 40), np.linspace(-0.3, 0.3, 40)), -1).reshape(-1, 2)
    cloud = Cloud.from_points(np.column_stack([plane, np.full(len(plane), 1.0)]))
    # a camera 5 m above the robot looking up: every point is far outside the workspace
    up = np.eye(4)
    up[:3, 3] = [0, 0, 5.0]
    with pytest.raises(PlannerInputError, match="workspace"):
        perceive(Cloud(cloud.points, up), seed_scene.perception)
    file = write_cloud(cloud, tmp_path / "wall.pcd")
    raw = seed_scene.model_dump(mode="json", exclude={"source"})
    raw["obstacles"] = [
        {"name": "cam", "type": "pointcloud", "file": str(file), "camera_pose": [0, 0, 5, 0, 0, 0]}
    ]
    scene = Scene.from_dict(raw, source=tmp_path / "scene.yaml")
    with pytest.raises(PlannerInputError, match="workspace") as err:
        scene_world(scene, robot)
    assert "obstacles.0" in str(err.value)
    raw["obstacles"][0]["camera_pose"] = [0, 0, 5]
    with pytest.raises(PlannerInputError, match="camera_pose"):
        Scene.from_dict(raw, source=tmp_path / "scene.yaml")


def test_a_truncated_pcd_is_refused(tmp_path, rng):
    """Open3D reads a .pcd whose body holds fewer points than its header announces and fills
    the rest with whatever memory held; the reader refuses it, naming both counts."""
    header = ["VERSION 0.7", "FIELDS x y z", "SIZE 4 4 4", "TYPE F F F", "COUNT 1 1 1", "WIDTH 2000",
              "HEIGHT 1", "VIEWPOINT 0 0 0 1 0 0 0", "POINTS 2000", "DATA ascii"]
    rows = [f"{x:.5f} {y:.5f} {z:.5f}" for x, y, z in rng.normal(size=(2000, 3))]
    full, cut = tmp_path / "full.pcd", tmp_path / "cut.pcd"
    full.write_text("\n".join(header + rows) + "\n")
    cut.write_text("\n".join(header + rows[:700]) + "\n")
    assert len(read_cloud(full).points) == 2000
    with pytest.raises(PlannerInputError, match="announces 2000 points, the file holds 700") as err:
        read_cloud(cut)
    assert str(cut) in str(err.value)
