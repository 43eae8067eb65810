"""Uncertain obstacles and risk-aware clearance (`geometry.risk`, `planning.collision_risk`,
`fgplan risk`): the grown geometry, the sampled worlds against a closed form, the seed scene
with its table's height uncertain."""

from __future__ import annotations

import json
from statistics import NormalDist

import numpy as np
import pytest
from typer.testing import CliRunner

from factorgraph_planner.cli import app
from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.geometry.risk import face_sigmas, grown, risk_quantile, risk_scene, sample_contacts
from factorgraph_planner.geometry.world import World
from factorgraph_planner.planning.problem import TrajectoryProblem
from factorgraph_planner.scene import BoxObstacle, CylinderObstacle, Scene, SphereObstacle
from tests.conftest import SCENES

runner = CliRunner()


def test_faces_grow_by_the_sigma_along_their_normals():
    # a box turned 90 degrees about z: its own x axis is the root's y, so a root-x sigma is
    # its y faces'
    box = BoxObstacle(type="box", name="b", size=(0.2, 0.4, 0.1), position=(0.0, 0.0, 0.0),
                      rpy=(0.0, 0.0, np.pi / 2), position_std=(0.01, 0.0, 0.002))
    sigma = face_sigmas(box)
    assert sigma["x-"] == pytest.approx(0.0, abs=1e-12) and sigma["y+"] == pytest.approx(0.01)
    assert sigma["z-"] == pytest.approx(0.002)
    g = grown(box, {"y+": 0.03, "z-": 0.01})
    assert g.size == pytest.approx((0.2, 0.43, 0.11))
    # its +y face (the root's -x) moved out by 0.03, its bottom down by 0.01
    assert g.position == pytest.approx((-0.015, 0.0, -0.005), abs=1e-12)
    cyl = CylinderObstacle(type="cylinder", name="c", radius=0.03, length=0.1, position=(0.0, 0.0, 0.5),
                           position_std=(0.004, 0.003, 0.002))
    assert face_sigmas(cyl) == pytest.approx({"side": 0.004, "bottom": 0.002, "top": 0.002})
    gc = grown(cyl, {"side": 0.01, "top": 0.02})
    assert (gc.radius, gc.length) == pytest.approx((0.04, 0.12)) and gc.position[2] == pytest.approx(0.51)
    ball = SphereObstacle(type="sphere", name="s", radius=0.05, position=(0, 0, 0),
                          position_std=(0.001, 0.02, 0))
    assert face_sigmas(ball) == {"surface": pytest.approx(0.02)}


def test_risk_settings_are_checked():
    with pytest.raises(ValueError, match="risk"):
        risk_quantile(0.7)
    base = Scene.load(SCENES / "icub_table_uncertain.yaml").model_dump(exclude={"source"})
    for field, value, where in (("planning", {"collision_risk": 0.6}, "planning.collision_risk"),
                                ("obstacles", [{**base["obstacles"][0], "position_std": [0, -0.01, 0]}],
                                 "obstacles.0.box.position_std")):
        with pytest.raises(PlannerInputError) as err:
            Scene.from_dict({**base, field: {**base[field], **value} if isinstance(value, dict) else value})
        assert err.value.field == where


@pytest.fixture(scope="module")
def uncertain_scene():
    return Scene.load(SCENES / "icub_table_uncertain.yaml")


def test_a_face_grows_only_as_far_as_the_start_allows(uncertain_scene, robot):
    world = World(uncertain_scene, robot)
    scene, (table,) = risk_scene(uncertain_scene, world)
    z = risk_quantile(0.01 / 2)  # two faces share the budget
    clearance = uncertain_scene.planning.clearance
    assert table.wanted["z+"] == pytest.approx(z * 0.01 - clearance)
    assert table.granted["z+"] == pytest.approx(table.wanted["z+"])
    # the forearm starts under the table: its bottom face is grown less, to the clearance
    assert 0 < table.granted["z-"] < table.wanted["z-"]
    start = np.asarray(uncertain_scene.robot.start)
    assert World(scene, robot).distance(start)[0] >= clearance - 1e-6
    assert table.bound > 0.01 / 2  # the bottom face keeps less than its share: said, not hidden
    assert risk_scene(uncertain_scene.model_copy(update={"planning": uncertain_scene.planning.model_copy(
        update={"collision_risk": None})}), world) == (uncertain_scene.model_copy(update={
            "planning": uncertain_scene.planning.model_copy(update={"collision_risk": None})}), [])


def test_sampled_worlds_match_the_normal_tail(seed_scene, robot, seed_plan):
    # a box just under the hand at the seed plan's end, uncertain in height only: its top face
    # reaches the hand in the worlds that raise it by more than the gap, Phi(-gap / sigma)
    q_end = seed_plan.trajectory.q[-1]
    hand = robot.frame_position(q_end)
    box = BoxObstacle(type="box", name="block", size=(0.3, 0.3, 0.05),
                      position=(hand[0], hand[1], hand[2] - 0.2))
    scene = seed_scene.model_copy(update={"obstacles": [box]})
    gap = World(scene, robot).distance(q_end)[0]
    assert 0.05 < gap < 0.2
    sigma = gap / 1.5
    uncertain = box.model_copy(update={"position_std": (0.0, 0.0, sigma)})
    scene = scene.model_copy(update={"obstacles": [uncertain]})
    est = sample_contacts(World(scene, robot), q_end[None], 4000, seed=3)
    expected = NormalDist().cdf(-1.5)  # 6.7 %
    assert abs(est.start_contacts / 4000 - expected) < 4 * np.sqrt(expected * (1 - expected) / 4000)
    assert est.contacts == 0  # a trajectory of its start alone has nothing after it


@pytest.mark.long(seconds=30)
def test_the_risk_aware_seed_plan_keeps_its_contact_risk(uncertain_scene, robot, tmp_path):
    # the seed scene, the table's height uncertain (1 cm): planned with collision_risk 0.01,
    # 1000 worlds sampled by `fgplan risk`; the deterministic plan beside it
    out = tmp_path / "risk"
    res = runner.invoke(app, ["plan", str(SCENES / "icub_table_uncertain.yaml"), "--out", str(out)])
    assert res.exit_code == 0, res.output
    report = json.loads((out / "report.json").read_text())
    risk_plan = report["collision_risk"]
    assert risk_plan["delta"] == 0.01 and risk_plan["obstacles"][0]["name"] == "table"
    res = runner.invoke(app, ["risk", str(SCENES / "icub_table_uncertain.yaml"), "--trajectory",
                              str(out / "trajectory.npz"), "--out", str(out), "--worlds", "1000"])
    assert res.exit_code == 0, res.output
    risk = json.loads((out / "risk.json").read_text())
    assert risk["worlds"] == 1000 and risk["contact_fraction"] <= 0.01 and risk["within_risk"]
    assert risk["start_contacts"] > 0  # the start is 2.3 cm under the table: some worlds touch it there
    deterministic = uncertain_scene.model_copy(update={"planning": uncertain_scene.planning.model_copy(
        update={"collision_risk": None})})
    plan = TrajectoryProblem.from_scene(deterministic, robot=robot).solve()
    assert plan.success and plan.report["collision_risk"] is None
    est = sample_contacts(World(deterministic, robot), plan.trajectory.q, 1000, seed=0)
    print("risk-aware", risk["contact_fraction"], risk["interval_95"], "deterministic", est.fraction,
          est.interval())


def test_risk_needs_an_uncertain_obstacle(seed_plan, tmp_path):
    traj = tmp_path / "trajectory.npz"
    seed_plan.trajectory.save(traj)
    res = runner.invoke(app, ["risk", str(SCENES / "icub_table_reach.yaml"), "--trajectory", str(traj),
                              "--out", str(tmp_path / "out")])
    assert res.exit_code == 2 and "position_std" in res.output and "obstacles" in res.output
