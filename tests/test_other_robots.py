"""Robots other than the iCub: a Franka Panda by name from example-robot-data and a KUKA
iiwa from pybullet_data (the packaged scenes), planned, verified and simulated in PyBullet;
robot descriptions by name and their errors."""

from __future__ import annotations

import numpy as np
import pytest

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.extras import MissingExtraError
from factorgraph_planner.paths import SCENES_DIR
from factorgraph_planner.planning.problem import TrajectoryProblem
from factorgraph_planner.robot import descriptions
from factorgraph_planner.scene import Scene
from factorgraph_planner.sim.simulation import Simulation, execution_verdict


@pytest.mark.long(seconds=8)
@pytest.mark.parametrize("name", ["panda_table_reach", "iiwa_shelf_reach"])
def test_another_robot_plans_verifies_and_executes(name):
    scene = Scene.load(SCENES_DIR / f"{name}.yaml")
    problem = TrajectoryProblem.from_scene(scene)
    result = problem.solve()
    assert result.success, result.report.reason
    assert result.report.torso_excursion_rad is None  # no torso on these arms
    assert np.all(problem.robot.velocity_limit < 10.1)  # the URDF's limits, not the default
    with Simulation(scene, problem.robot) as sim:
        record = sim.execute(result.trajectory, n_frames=1)
    report = record.report(np.asarray(scene.target.position))
    assert report["final_hand_error_m"] <= 0.01 and report["contact_steps"] == 0, report
    assert execution_verdict(report, scene.target.tolerance)["success"]
    # the picture camera is framed on this robot: most of the first frame shows it
    assert record.masks[0].mean() > 0.03


@pytest.mark.long(seconds=10)
@pytest.mark.parametrize("name", ["panda_table_reach", "iiwa_shelf_reach"])
def test_another_robot_tracks_a_jerk_prior_plan_under_torque_control_with_small_gains(name):
    # kp 10 N m/rad, kd 1 N m s/rad and the plan's inverse dynamics: the iiwa's wrist
    # (0.001 kg m^2) needs the torque loop at 1 kHz to keep that PD stable (`torque_substeps`)
    raw = Scene.load(SCENES_DIR / f"{name}.yaml").model_dump(mode="json")
    raw["planning"]["prior"] = "constant_acceleration"
    raw["simulation"] = {"control": "torque"}
    scene = Scene.from_dict(raw, source=SCENES_DIR / f"{name}.yaml")
    problem = TrajectoryProblem.from_scene(scene)
    result = problem.solve()
    assert result.success, result.report.reason
    with Simulation(scene, problem.robot) as sim:
        report = sim.execute(result.trajectory, n_frames=0).report(np.asarray(scene.target.position))
    assert report["final_hand_error_m"] <= 0.01 and report["contact_steps"] == 0, report
    assert report["tracking_error_max_rad"] <= 0.01, report
    if name.startswith("iiwa"):
        assert report["physics_hz"] >= 1000


def test_robot_descriptions_by_name_and_their_errors(monkeypatch, tmp_path):
    assert descriptions.description_urdf("panda").name == "panda.urdf"
    with pytest.raises(PlannerInputError, match="unknown robot description 'pandas'; known: .*panda"):
        descriptions.description_urdf("pandas")
    monkeypatch.setattr(descriptions, "_data_dir", lambda package: None)
    with pytest.raises(MissingExtraError, match=r"needs the \[robots\] extra"):
        descriptions.description_urdf("panda")
    raw = Scene.load(SCENES_DIR / "panda_table_reach.yaml").model_dump(mode="json")
    raw["robot"]["urdf"] = "robot.urdf"
    with pytest.raises(PlannerInputError, match="robot.urdf or robot.description, not both"):
        Scene.from_dict(raw, source=tmp_path / "scene.yaml")
