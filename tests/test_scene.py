"""Scene files: the seed's values, and every bad field named in the error."""

from __future__ import annotations

import copy
import math

import pytest
import yaml

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.scene import BoxObstacle, Scene

from .conftest import SCENES


def _raw() -> dict:
    return yaml.safe_load((SCENES / "icub_table_reach.yaml").read_text())


def test_seed_scene_has_the_seed_values(seed_scene):
    assert seed_scene.robot.model == "iCubGazeboV2_5"
    assert seed_scene.robot.end_effector == "l_hand"
    assert seed_scene.robot.start == [0, 0, 0, -0.5, 0.25, 0, 0.45, 0, 0, 0]
    assert seed_scene.target.position == (-0.38, -0.14, 0.15)
    table = seed_scene.obstacles[0]
    assert isinstance(table, BoxObstacle) and table.size == (0.50, 0.90, 0.03)
    assert table.position == (-0.40, 0.0, 0.075)
    assert (seed_scene.planning.duration, seed_scene.planning.steps) == (6.0, 600)
    assert seed_scene.planning.clearance == 0.01


def test_board_scene_loads():
    scene = Scene.load(SCENES / "icub_board_reach.yaml")
    assert {o.name for o in scene.obstacles} == {"table", "board"}


def _error(raw: dict) -> PlannerInputError:
    with pytest.raises(PlannerInputError) as info:
        Scene.from_dict(raw)
    return info.value


@pytest.mark.parametrize(
    ("mutate", "field", "words"),
    [
        (lambda r: r["robot"].update(start=[0.0] * 9), "robot", "start has 9 values"),
        (lambda r: r["robot"].update(velocity_limit=[1.0] * 3), "robot", "velocity_limit has 3"),
        (lambda r: r["robot"].update(velocity_limit=-1.0), "robot.velocity_limit", "positive"),
        (lambda r: r["target"].update(position=[math.nan, 0, 0]), "target.position.0", "finite"),
        (lambda r: r["target"].update(position=[0, 0]), "target.position.2", "Field required"),
        (lambda r: r["obstacles"][0].update(size=[0.5, -0.9, 0.03]), "obstacles.0.box.size", "positive"),
        (lambda r: r["obstacles"][0].update(position=[0, math.inf, 0]), "obstacles.0.box.position.1",
         "finite"),
        (lambda r: r["obstacles"][0].update(type="cone"), "obstacles.0", "type"),
        (lambda r: r.pop("target"), "target", "Field required"),
        (lambda r: r["planning"].update(steps=1), "planning.steps", "greater than or equal to 2"),
        (lambda r: r["planning"].update(duration=0), "planning.duration", "greater than 0"),
        (lambda r: r["robot"].update(colour="red"), "robot.colour", "Extra inputs"),
        (lambda r: r["robot"].update(joints=["torso_pitch"] * 10), "robot", "listed twice"),
        # every number finite, also where no range is given: an infinite tolerance would
        # make any plan "reach" its target
        (lambda r: r["target"].update(tolerance=math.inf), "target.tolerance", "finite"),
        (lambda r: r["robot"].update(root_height=math.nan), "robot.root_height", "finite"),
        (lambda r: r.update(perception={"sdf_spacing": math.inf}), "perception.sdf_spacing", "finite"),
        # bounds on the work a scene may ask for, well above any real use, stated in the message
        (lambda r: r["planning"].update(steps=10_000_000), "planning.steps", "less than or equal to 100000"),
        (lambda r: r["planning"].update(support_states=10_000), "planning.support_states",
         "less than or equal to 1000"),
        (lambda r: r.update(obstacles=r["obstacles"] * 1001), "obstacles", "at most 1000"),
        (lambda r: r.update(perception={"camera": {"near": 2.0, "far": 1.0}}), "perception.camera",
         "must be closer than far"),
        (lambda r: r.update(perception={"noise": {"seed": -1}}), "perception.noise.seed",
         "greater than or equal to 0"),
        (lambda r: r["obstacles"].append({"name": "m", "type": "mesh", "file": "x.stl", "position": [0, 0, 0],
                                          "scale": 0.0}), "obstacles.1.mesh.scale", "positive"),
        # an approach direction needs the end effector's axis, and both must be directions
        (lambda r: r["target"].update(approach=[0, 0, -1]), "robot.approach_axis", "axis to align"),
        (lambda r: (r["target"].update(approach=[0, 0, 0]), r["robot"].update(approach_axis=[0, -1, 0])),
         "target.approach", "nonzero direction"),
        (lambda r: r["robot"].update(approach_axis=[0, 0, 0]), "robot.approach_axis", "nonzero direction"),
        (lambda r: r["target"].update(approach_tolerance_deg=120), "target.approach_tolerance_deg",
         "less than or equal to 90"),
        # a grasp's approach segment needs its direction, and a length and time in range
        (lambda r: r["target"].update(approach_distance=0.05), "target", "needs target.approach"),
        (lambda r: r["target"].update(approach=[0, 0, -1], approach_distance=0.5), "target.approach_distance",
         "less than or equal to 0.3"),
        (lambda r: r["target"].update(approach=[0, 0, -1], approach_distance=0.05, approach_duration=0),
         "target.approach_duration", "greater than 0"),
        (lambda r: r["target"].update(approach_line_tolerance=0.2), "target.approach_line_tolerance",
         "less than or equal to 0.05"),
    ],
)
def test_bad_fields_are_named(mutate, field, words):
    raw = copy.deepcopy(_raw())
    mutate(raw)
    err = _error(raw)
    assert err.field == field
    assert words in err.reason


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(PlannerInputError, match="no such scene file"):
        Scene.load(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: [unclosed")
    with pytest.raises(PlannerInputError, match="not valid YAML") as info:
        Scene.load(bad)
    assert str(bad) in str(info.value)


def test_mesh_path_relative_to_scene(tmp_path):
    raw = _raw()
    raw["obstacles"].append({"name": "cup", "type": "mesh", "file": "cup.stl", "position": [0, 0, 0]})
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(PlannerInputError, match="cup.stl not found") as info:
        Scene.load(path)
    assert info.value.field == "obstacles.1.file"


def test_unknown_joint_and_frame_are_named(seed_scene):
    from factorgraph_planner.robot.model import Robot

    spec = seed_scene.robot.model_copy(update={"joints": ["torso_pitch", "l_elbw"], "start": [0, 0.5]})
    with pytest.raises(PlannerInputError, match="unknown joint 'l_elbw'") as info:
        Robot.from_spec(spec)
    assert info.value.field == "robot.joints.1"
    spec = seed_scene.robot.model_copy(update={"end_effector": "l_palm_nowhere"})
    with pytest.raises(PlannerInputError, match="unknown frame") as info:
        Robot.from_spec(spec)
    assert info.value.field == "robot.end_effector"


def test_start_outside_limits_and_in_collision(seed_scene, robot):
    from factorgraph_planner.geometry.world import World

    start = list(seed_scene.robot.start)
    start[6] = 0.0  # l_elbow lower limit is 0.26 rad
    scene = seed_scene.model_copy(update={"robot": seed_scene.robot.model_copy(update={"start": start})})
    with pytest.raises(PlannerInputError, match="l_elbow = 0.0000 rad is outside its limits") as info:
        World(scene, robot).validate_start()
    assert info.value.field == "robot.start.6"
    # a table lowered onto the hand
    table = seed_scene.obstacles[0].model_copy(update={"position": (-0.30, 0.0, -0.04)})
    scene = seed_scene.model_copy(update={"obstacles": [table]})
    with pytest.raises(PlannerInputError, match="start configuration is in collision") as info:
        World(scene, robot).validate_start()
    assert info.value.field == "robot.start"


SEED_TEXT = (SCENES / "icub_table_reach.yaml").read_text()


@pytest.mark.parametrize(("content", "words"), [
    (SEED_TEXT + "\nname: again\n", "the key 'name' is given twice"),  # YAML would keep the last
    (SEED_TEXT.encode("utf-16"), "not UTF-8 text"),
    ("a: " + "[" * 20_000 + "]" * 20_000 + "\n", "nested too deeply"),
    (SEED_TEXT + "#" * 2_100_000, "may have at most 2 MB"),
])
def test_a_file_that_is_no_scene_is_refused_with_the_reason(tmp_path, content, words):
    path = tmp_path / "scene.yaml"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(PlannerInputError, match=words) as info:
        Scene.load(path)
    assert str(path) in str(info.value)
