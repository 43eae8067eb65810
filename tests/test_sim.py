"""PyBullet executes plans: contacts, tracking, pictures that are not blank."""

from __future__ import annotations

import json

import imageio.v2 as imageio
import numpy as np
import pytest
from typer.testing import CliRunner

from factorgraph_planner.cli import app, simulate_trajectory
from factorgraph_planner.planning.problem import TrajectoryProblem
from factorgraph_planner.sim.simulation import Simulation

from .conftest import SCENES


@pytest.fixture(scope="module")
def sim(seed_scene, robot):
    with Simulation(seed_scene, robot) as s:
        yield s


def test_pybullet_model_matches_pinocchio(sim, seed_scene, robot):
    q = np.asarray(seed_scene.robot.start)
    sim.set_configuration(q)
    assert np.allclose(sim.hand_position(), robot.frame_position(q), atol=1e-6)
    assert sim.contacts() == []


def test_planned_reach_runs_without_contact(sim, seed_plan, seed_scene):
    rec = sim.execute(seed_plan.trajectory, n_frames=4)
    rep = rec.report(np.asarray(seed_scene.target.position))
    assert rep["contact_steps"] == 0, rep["contact_bodies"]
    assert rep["final_hand_error_m"] <= 0.02
    assert rep["tracking_error_max_rad"] < 0.05  # position control follows, not teleports
    assert rep["tracking_error_max_rad"] > 0.0


def test_no_obstacle_plan_runs_into_the_table(sim, seed_scene, robot, world):
    problem = TrajectoryProblem.from_scene(seed_scene, robot=robot, world=world, obstacles=False)
    result = problem.solve(max_attempts=1)
    rec = sim.execute(result.trajectory, n_frames=0)
    rep = rec.report(np.asarray(seed_scene.target.position))
    assert rep["contact_steps"] > 0 and "table" in rep["contact_bodies"]


def _not_blank(path):
    img = imageio.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert img[..., :3].std() > 20  # not a flat image
    return img


@pytest.mark.long(seconds=10)
def test_simulate_writes_pictures(seed_scene, seed_plan, tmp_path):
    seed_plan.trajectory.save(tmp_path / "trajectory.npz")
    rep = simulate_trajectory(seed_scene, tmp_path / "trajectory.npz", tmp_path)
    for name in ("overlay", "joints"):
        _not_blank(rep["files"][name])
    frames = imageio.mimread(rep["files"]["gif"])
    assert len(frames) > 10
    assert np.abs(frames[0].astype(float) - frames[-1].astype(float)).mean() > 1.0  # it moves
    saved = json.loads((tmp_path / "sim_report.json").read_text())
    assert saved["contact_steps"] == 0 and saved["success"] is True and saved["reason"] is None


def test_simulate_cli_bad_trajectory(tmp_path):
    res = CliRunner().invoke(
        app,
        [
            "simulate",
            str(SCENES / "icub_table_reach.yaml"),
            "--trajectory",
            str(tmp_path / "none.npz"),
            "--out",
            str(tmp_path),
        ],
    )
    assert res.exit_code == 2 and "no such trajectory file" in res.output


def test_pybullet_bodies_have_pinocchios_inertia(sim, robot):
    """Every simulated body has the mass and centre of mass pinocchio's model has (PyBullet's
    own merging of fixed links dropped their inertial origins: the chest was 8 cm off)."""
    import pinocchio as pin
    import pybullet as pb

    full = robot.full_model
    data = full.createData()
    rng = np.random.default_rng(3)
    q = pin.neutral(full)
    for name, j in sim.joint_index.items():
        v = rng.uniform(-0.4, 0.4)
        pb.resetJointState(sim.body, j, v, physicsClientId=sim.client)
        q[full.idx_qs[full.getJointId(name)]] = v
    pin.forwardKinematics(full, data, q)
    for name, j in sim.joint_index.items():
        i = full.getJointId(name)
        mass = pb.getDynamicsInfo(sim.body, j, physicsClientId=sim.client)[0]
        com = np.array(pb.getLinkState(sim.body, j, computeForwardKinematics=True,
                                       physicsClientId=sim.client)[0]) - sim.offset
        assert mass == pytest.approx(full.inertias[i].mass, rel=1e-6), name
        assert np.allclose(com, data.oMi[i].act(full.inertias[i].lever), atol=1e-6), name
    sim.set_configuration(np.asarray(sim.scene.robot.start))


def test_torque_control_with_small_gains_tracks_the_plan(sim, seed_plan, seed_scene):
    """tau = inverse dynamics + 10 (q_ref - q) + 1 (qd_ref - qd) follows the seed plan without
    contact; without the feedforward the same gains cannot hold the arm up."""
    from factorgraph_planner.scene import SimulationSpec

    target = np.asarray(seed_scene.target.position)
    torque = SimulationSpec(control="torque")
    rep = sim.execute(seed_plan.trajectory, n_frames=0, control=torque).report(target)
    bare = sim.execute(seed_plan.trajectory, n_frames=0,
                       control=SimulationSpec(control="torque", feedforward=False)).report(target)
    assert rep["contact_steps"] == 0, rep["contact_bodies"]
    assert rep["tracking_error_max_rad"] < 0.05
    assert rep["final_hand_error_m"] < 0.01
    assert bare["tracking_error_max_rad"] > 5 * rep["tracking_error_max_rad"]


def test_the_torque_loop_runs_fast_enough_for_its_lightest_joint():
    """The explicit PD is stable for steps below 2 I / kd and 2 sqrt(I / kp); the loop runs
    at half of that: the iiwa's wrist (0.001 kg m^2) with kd 1 at 150 Hz control needs 7 steps
    (1 kHz), the iCub's lightest joint (0.011 kg m^2) none beyond one."""
    from factorgraph_planner.sim.simulation import torque_substeps

    dt = 4.0 / 600
    assert torque_substeps(dt, 10.0, 1.0, 0.001) == 7
    assert torque_substeps(dt, 10.0, 1.0, 0.011) == 1
    assert torque_substeps(dt, 0.0, 0.0, 0.001) == 1  # no gains: nothing to keep stable
    assert torque_substeps(dt, 1e4, 0.0, 0.001) == 22  # a stiff kp alone: 2 sqrt(I / kp) = 0.63 ms


def test_the_picture_camera_is_framed_and_projects_points(sim, seed_scene):
    """The framed camera looks at the scene's centre (it lands mid-image), a point behind it
    projects to nothing, and the target lands inside the image (the overlay rings it)."""
    w, h = sim.image_size
    assert np.allclose(sim.project((sim.view_centre - sim.offset)[None])[0], (w / 2, h / 2), atol=0.5)
    behind = sim.view_eye + (sim.view_eye - sim.view_centre) - sim.offset
    assert np.isnan(sim.project(behind[None])).all()
    x, y = sim.project(np.asarray(seed_scene.target.position)[None])[0]
    assert 0 < x < w and 0 < y < h
