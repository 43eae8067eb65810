"""`fgplan`: files written, exit codes 0 / 1 / 2, messages naming the field."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from factorgraph_planner.cli import app
from factorgraph_planner.errors import PlannerInputError

from .conftest import SCENES

runner = CliRunner()


def test_plan_writes_trajectory_and_report(tmp_path):
    out = tmp_path / "plan"
    res = runner.invoke(
        app, ["plan", str(SCENES / "icub_table_reach.yaml"), "--out", str(out), "--steps", "300"]
    )
    assert res.exit_code == 0, res.output
    traj = np.load(out / "trajectory.npz")
    assert traj["q"].shape == (300, 10) and traj["t"].shape == (300,)
    assert list(traj["joint_names"])[:3] == ["torso_pitch", "torso_roll", "torso_yaw"]
    report = json.loads((out / "report.json").read_text())
    assert (out / "limits.png").stat().st_size > 10_000  # velocity, acceleration, torque vs limits
    assert (out / "clearance.png").stat().st_size > 10_000  # each obstacle's distance over time
    for key in (
        "goal_ik_seeds",
        "success",
        "solve_time_s",
        "iterations",
        "final_cost",
        "cost_by_family",
        "min_clearance_m",
        "final_position_error_m",
        "max_joint_velocity",
        "torso_excursion_rad",
        "reason",
    ):
        assert key in report
    assert report["success"] is True and report["reason"] is None


def _strict_json(path):
    """The file parsed as strict JSON: Infinity or NaN, which standard parsers reject, fail."""
    def refuse(constant):
        raise AssertionError(f"{path.name} holds {constant}, which is not JSON")

    return json.loads(path.read_text(), parse_constant=refuse)


def test_a_scene_without_obstacles_writes_strict_json(tmp_path):
    raw = yaml.safe_load((SCENES / "icub_table_reach.yaml").read_text())
    raw["obstacles"] = []
    bare = tmp_path / "bare.yaml"
    bare.write_text(yaml.safe_dump(raw))
    res = runner.invoke(app, ["plan", str(bare), "--out", str(tmp_path / "o"), "--steps", "100"])
    assert res.exit_code == 0, res.output
    report = _strict_json(tmp_path / "o" / "report.json")
    # nothing within reach of the check: the clearance has no finite value, and says so by null
    assert report["success"] is True and report["min_clearance_m"] is None
    assert not [p for p in (tmp_path / "o").iterdir() if p.name.endswith(".tmp")]  # written atomically


def test_an_infinite_tolerance_earns_no_success(seed_scene, robot):
    """A scene built in Python skips the schema (which refuses it): the check refuses the
    verdict itself, so a target 14 cm out of reach is not "reached"."""
    from factorgraph_planner.geometry.world import Failure, World

    far = seed_scene.model_copy(update={"target": seed_scene.target.model_copy(
        update={"position": (-0.9, -0.1, 0.15), "tolerance": float("inf")})})
    q = np.tile(np.asarray(far.robot.start), (5, 1))
    check = World(far, robot).check(np.linspace(0, 1, 5), q)
    assert not check.success and Failure.TARGET in check.failures
    assert "not a finite number" in check.reasons[-1]


def test_no_obstacles_exits_1_naming_the_table(tmp_path):
    res = runner.invoke(
        app,
        [
            "plan",
            str(SCENES / "icub_table_reach.yaml"),
            "--out",
            str(tmp_path),
            "--no-obstacles",
            "--steps",
            "200",
        ],
    )
    assert res.exit_code == 1
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["success"] is False and "table" in report["reason"]


def test_bad_input_exits_2_with_the_field(tmp_path):
    raw = yaml.safe_load((SCENES / "icub_table_reach.yaml").read_text())
    raw["robot"]["start"] = [0, 0, 0]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(raw))
    res = runner.invoke(app, ["plan", str(bad), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert "robot" in res.output and "start has 3 values" in res.output
    raw = yaml.safe_load((SCENES / "icub_table_reach.yaml").read_text())
    raw["obstacles"][0]["position"] = [-0.30, 0.0, -0.04]  # the table through the hand
    coll = tmp_path / "coll.yaml"
    coll.write_text(yaml.safe_dump(raw))
    res = runner.invoke(app, ["plan", str(coll), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "robot.start" in res.output and "in collision" in res.output
    res = runner.invoke(app, ["plan", str(SCENES / "icub_table_reach.yaml"), "--optimizer", "adam"])
    assert res.exit_code == 2 and "optimizer" in res.output
    raw = yaml.safe_load((SCENES / "icub_table_reach.yaml").read_text())
    raw["robot"]["joints"][6] = "l_elbw"
    typo = tmp_path / "typo.yaml"
    typo.write_text(yaml.safe_dump(raw))
    res = runner.invoke(app, ["plan", str(typo), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "typo.yaml" in res.output and "robot.joints.6" in res.output
    assert "unknown joint 'l_elbw'" in res.output
    res = runner.invoke(app, ["plan", str(tmp_path / "missing.yaml")])
    assert res.exit_code == 2 and "no such scene file" in res.output


def test_show_prints_robot_and_start_clearance():
    res = runner.invoke(app, ["show", str(SCENES / "icub_table_reach.yaml")])
    assert res.exit_code == 0
    assert "10 planned joints" in res.output and "clearance" in res.output


def test_plan_with_demos(tmp_path):
    from .conftest import shared_data

    demos = shared_data("icub_reach_demos") / "top"
    res = runner.invoke(
        app, ["plan", str(SCENES / "icub_heights_top.yaml"), "--out", str(tmp_path), "--demos", str(demos)]
    )
    assert res.exit_code == 0, res.output
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["cost_by_family"]["demo_prior"] > 0 and report["demos"] == [str(demos)]
    assert report["initialization"] == "demo prior mean"
    res = runner.invoke(
        app,
        [
            "plan",
            str(SCENES / "icub_heights_top.yaml"),
            "--out",
            str(tmp_path),
            "--demos",
            str(tmp_path / "nowhere"),
        ],
    )
    assert res.exit_code == 2 and "no such demonstration" in res.output


@pytest.mark.long(seconds=17)
def test_perceive_writes_the_cloud_the_scene_and_the_picture(tmp_path):
    from PIL import Image

    out = tmp_path / "perceive"
    res = runner.invoke(app, ["perceive", str(SCENES / "icub_board_reach.yaml"), "--out", str(out)])
    assert res.exit_code == 0, res.output
    report = json.loads((out / "perception.json").read_text())
    assert report["models"] == ["camera/table", "camera/object1"]
    scene = yaml.safe_load((out / "perceived_scene.yaml").read_text())
    assert scene["obstacles"][0]["type"] == "pointcloud" and scene["obstacles"][0]["file"] == "cloud.pcd"
    assert len(scene["obstacles"][0]["camera_pose"]) == 6
    picture = np.asarray(Image.open(out / "perceived.png").convert("L"), float)
    assert picture.std() > 5  # not a blank image
    # the written scene plans again from its files (the cloud is read back with its pose)
    from factorgraph_planner.geometry.world import World
    from factorgraph_planner.perception.pipeline import scene_world
    from factorgraph_planner.scene import Scene

    perceived = Scene.load(out / "perceived_scene.yaml")
    with pytest.raises(PlannerInputError, match="no perception to model it") as err:
        World(perceived, _robot())  # the geometry layer does not perceive by itself
    assert err.value.field == "obstacles.0"
    world = scene_world(perceived, _robot())
    assert [o.name for o in world.obstacles] == ["camera/table", "camera/object1"]


def test_learn_writes_weights_a_scene_can_use(tmp_path):
    from factorgraph_planner.scene import Scene

    plan = tmp_path / "plan"
    assert (
        runner.invoke(app, ["plan", str(SCENES / "icub_heights_middle.yaml"), "--out", str(plan)]).exit_code
        == 0
    )
    out = tmp_path / "weights.yaml"
    res = runner.invoke(
        app,
        [
            "learn",
            "--demos",
            str(plan / "trajectory.npz"),
            "--scenes",
            str(SCENES / "icub_heights_middle.yaml"),
            "--out",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    learned = yaml.safe_load(out.read_text())
    assert learned["method"] == "kkt" and learned["weights"]["gp_prior"] == 1.0
    raw = yaml.safe_load((SCENES / "icub_heights_middle.yaml").read_text()) | {"weights": str(out)}
    scene = Scene.from_dict(raw, source=SCENES / "icub_heights_middle.yaml")
    assert scene.family_weights() == learned["weights"]
    bad = runner.invoke(
        app,
        [
            "learn",
            "--demos",
            str(plan / "trajectory.npz"),
            "--scenes",
            "a.yaml",
            "--scenes",
            "b.yaml",
            "--out",
            str(out),
        ],
    )
    assert bad.exit_code == 2 and "--scenes" in bad.output


def _robot():
    from factorgraph_planner.robot.model import Robot
    from factorgraph_planner.scene import Scene

    return Robot.from_spec(Scene.load(SCENES / "icub_board_reach.yaml").robot)


@pytest.mark.long(seconds=12)
def test_react_switches_to_the_update_after_the_default_latency(tmp_path):
    from factorgraph_planner.sim.react import DEFAULT_LATENCY_S

    assert f"[default: ({DEFAULT_LATENCY_S})]" in runner.invoke(app, ["react", "--help"]).output
    out = tmp_path / "react"
    event = "t=0.5: box [-0.257, -0.265, 0.211] size [0.05, 0.05, 0.05]"  # on the seed plan's path
    # the seed scene with the constant-velocity prior, as the reactive scene has it (the jerk
    # prior's update of this box verifies, in 0.56 s with the check: late for the 0.5 s)
    scene = str(tmp_path / "seed_cv.yaml")
    Path(scene).write_text((SCENES / "icub_table_reach.yaml").read_text().replace(
        "  clearance: 0.01\n", "  clearance: 0.01\n  prior: constant_velocity\n"))
    res = runner.invoke(app, ["react", scene, "--event", event, "--out", str(out)])
    assert res.exit_code == 0, res.output
    report = json.loads((out / "react_report.json").read_text())
    (reaction,) = report["reactions"]
    assert reaction["verified"] and reaction["in_time"] and reaction["method"] == "isam2"
    assert 0 < reaction["update_time_s"] < reaction["wall_time_s"]
    assert "ms with the exact check" in res.output
    assert abs(reaction["t_switch"] - reaction["t_event"] - DEFAULT_LATENCY_S) < 1e-9
    assert report["contact_steps"] == 0 and report["final_hand_error_m"] <= 0.02
    assert all((out / name).is_file() for name in ("overlay.png", "reach.gif", "joints.png", "executed.npz"))
    assert report["events"][0]["add"]["size"] == [0.05, 0.05, 0.05]  # what the viewer shows appear
    # the viewer of the run: its event and switch on the slider, the box from its time on
    from factorgraph_planner.cli import _viewer
    from factorgraph_planner.scene import Scene

    viewer = _viewer(Scene.load(scene), out / "executed.npz", react=report)
    try:
        assert [label.split(":")[0] for _, label in viewer.marks] == ["event", "switch (isam2)"]
        ((_, gone, box),) = viewer.appearing
        assert gone == float("inf")  # no event removes it
        viewer.show_time(0.2)
        assert not box.visible
        viewer.show_time(0.7)  # after the event at 0.5 s, before its switch at 1.0 s
        assert box.visible and "last: event" in viewer.status.content
        viewer.show_time(1.5)
        assert "last: switch (isam2)" in viewer.status.content
    finally:
        viewer.close()
    saved = runner.invoke(app, ["view", str(out), "--save", str(tmp_path / "react.viser")])
    assert saved.exit_code == 0, saved.output
    res = runner.invoke(app, ["react", scene, "--out", str(out)])  # no --event, no `events` in the scene
    assert res.exit_code == 2 and "events" in res.output


SEED = SCENES / "icub_table_reach.yaml"


def _earlier_good_plan(folder):
    """A folder holding an earlier run's outputs, its report saying success."""
    folder.mkdir(parents=True)
    (folder / "report.json").write_text(json.dumps({"success": True}))
    (folder / "trajectory.npz").write_bytes(b"an earlier plan")


def test_an_interrupted_run_leaves_no_report_and_no_partial_file(tmp_path, monkeypatch):
    from factorgraph_planner.trajectory import Trajectory

    out = tmp_path / "plan"
    _earlier_good_plan(out)
    real_save = Trajectory.save

    def interrupted(self, path):  # Ctrl-C halfway through writing the trajectory
        real_save(self, path)
        raise KeyboardInterrupt

    monkeypatch.setattr(Trajectory, "save", interrupted)
    res = runner.invoke(app, ["plan", str(SEED), "--out", str(out), "--steps", "50"])
    assert res.exit_code == 130 and "interrupted" in res.output
    assert not (out / "report.json").exists()  # the earlier report does not vouch for this run
    assert not [p for p in out.iterdir() if p.name.endswith((".tmp.npz", ".tmp.json"))]
    assert not (out / "trajectory.npz").exists()  # the run's own file, written whole, is taken away too


@pytest.mark.long(seconds=15)
@pytest.mark.parametrize("after_s", [0.3, 0.8, 1.6, 2.6])
def test_ctrl_c_at_any_moment_exits_130_with_one_line_or_finishes(tmp_path, after_s):
    # a real SIGINT to the installed command, while it imports, plans or draws: exit 130,
    # one line and none of its outputs, or (when the run was done) exit 0 and all of them.
    # From 0.3 s on, and once the command has had 0.15 s of CPU: in Python's own first tens
    # of milliseconds of CPU (its site module, before any of this package runs) an interrupt
    # ends in Python's traceback whatever a program does, and on a loaded machine those can
    # take longer than 0.3 s of wall time
    import os
    import signal
    import subprocess
    import sys
    import time

    def cpu_seconds(pid: int) -> float:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime

    out = tmp_path / "plan"
    fgplan = Path(sys.executable).parent / "fgplan"
    proc = subprocess.Popen([str(fgplan), "plan", str(SEED), "--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    time.sleep(after_s)
    while proc.poll() is None and cpu_seconds(proc.pid) < 0.15:
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert "Traceback" not in err, err
    written = sorted(p.name for p in out.iterdir()) if out.exists() else []
    if proc.returncode == 130:
        assert err.strip().splitlines()[-1].startswith("interrupted"), err
        assert written == [], written
    else:
        assert proc.returncode == 0 and "report.json" in written, (proc.returncode, err)


def test_a_crash_exits_3_with_the_log_and_leaves_no_stale_report(tmp_path, monkeypatch):
    from factorgraph_planner.sim import figures

    out = tmp_path / "plan"
    _earlier_good_plan(out)

    def broken(*args, **kwargs):
        raise RuntimeError("the plotting library broke")

    monkeypatch.setattr(figures, "draw_limits", broken)
    res = runner.invoke(app, ["plan", str(SEED), "--out", str(out), "--steps", "50"])
    assert res.exit_code == 3 and "RuntimeError: the plotting library broke" in res.output
    log = res.output.split("traceback in ")[1].split(")")[0].strip()
    assert "Traceback" in Path(log).read_text()
    # no report vouches for the folder; the trajectory there, if any, is this run's own
    assert not (out / "report.json").exists()
    assert (out / "trajectory.npz").read_bytes() != b"an earlier plan"


def test_outputs_that_are_inputs_or_files_are_refused_before_any_work(tmp_path):
    scene = tmp_path / "scene.yaml"
    scene.write_text((SCENES / "icub_heights_middle.yaml").read_text())
    before = scene.read_text()
    res = runner.invoke(app, ["learn", "--demos", str(tmp_path), "--scenes", str(scene), "--out", str(scene)])
    assert res.exit_code == 2 and "--out" in res.output and "also an input" in res.output
    assert scene.read_text() == before
    a_file = tmp_path / "taken"
    a_file.write_text("not a folder")
    res = runner.invoke(app, ["plan", str(SCENES / "icub_table_reach.yaml"), "--out", str(a_file)])
    assert res.exit_code == 2 and "is a file, not a folder" in res.output


def test_messages_are_printed_as_they_are_not_as_markup(tmp_path):
    odd = tmp_path / "a[/x]b" / "[bold]scene.yaml"
    res = runner.invoke(app, ["plan", str(odd)])
    assert res.exit_code == 2 and "a[/x]b" in res.output and "[bold]scene.yaml" in res.output


def _joint_trajectory(path, spoil):
    """A 20-sample trajectory of the seed scene's joints, spoiled by `spoil`."""
    from factorgraph_planner.scene import Scene
    from factorgraph_planner.trajectory import Trajectory

    scene = Scene.load(SEED)
    t = np.linspace(0.0, 1.0, 20)
    q = np.tile(np.asarray(scene.robot.start), (20, 1))
    traj = Trajectory(t, q, np.zeros_like(q), tuple(scene.robot.joints))
    spoil(traj)
    traj.save(path)
    return path


@pytest.mark.parametrize("spoil, words", [
    (lambda tr: tr.q.__setitem__((5, 2), np.nan), "q: non-finite values at 1 samples, the first at sample 5"),
    (lambda tr: tr.t.__setitem__(7, 0.1), "t: time does not increase at sample 7"),
])
def test_a_broken_trajectory_is_refused_by_simulate_and_learn(tmp_path, spoil, words):
    bad = _joint_trajectory(tmp_path / "bad.npz", spoil)
    res = runner.invoke(app, ["simulate", str(SEED), "--trajectory", str(bad), "--out", str(tmp_path / "s")])
    assert res.exit_code == 2 and words in res.output, res.output
    res = runner.invoke(app, ["learn", "--demos", str(bad), "--scenes", str(SEED), "--out",
                              str(tmp_path / "w.yaml")])
    assert res.exit_code == 2 and words in res.output, res.output
    renamed = tmp_path / "array.npz"  # a .npy renamed .npz
    np.save(tmp_path / "array.npy", np.zeros(3))
    (tmp_path / "array.npy").rename(renamed)
    res = runner.invoke(app, ["simulate", str(SEED), "--trajectory", str(renamed), "--out",
                              str(tmp_path / "s")])
    assert res.exit_code == 2 and "not a trajectory file" in res.output


@pytest.mark.parametrize("args, field", [
    (["plan", str(SEED), "--demo-weight", "-1"], "--demo-weight"),
    (["plan", str(SEED), "--demo-weight", "nan"], "--demo-weight"),
    (["react", str(SEED), "--latency", "-1"], "--latency"),
    (["react", str(SEED), "--latency", "nan"], "--latency"),
])
def test_option_values_out_of_range_exit_2_naming_the_option(tmp_path, args, field):
    res = runner.invoke(app, [*args, "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and field in res.output, res.output


def _armless_of_torso(folder: Path) -> Path:
    """The toy arm's scene with its torso joint renamed (base_yaw): a robot with no torso."""
    from tests.toy_robot import urdf_text, write_toy_scene

    scene = write_toy_scene(folder)
    (folder / "toy_arm.urdf").write_text(urdf_text().replace("torso_yaw", "base_yaw"))
    raw = yaml.safe_load(scene.read_text())
    raw["robot"]["joints"][0] = "base_yaw"
    scene.write_text(yaml.safe_dump(raw))
    return scene


def test_features_that_do_not_fit_the_robot_exit_2_naming_the_field(tmp_path):
    scene = _armless_of_torso(tmp_path)
    ok = runner.invoke(app, ["plan", str(scene), "--out", str(tmp_path / "o")])
    assert ok.exit_code in (0, 1) and "torso excursion" not in ok.output
    assert json.loads((tmp_path / "o" / "report.json").read_text())["torso_excursion_rad"] is None
    raw = yaml.safe_load(scene.read_text())
    for weights, robot, field, says in (
        ({"torso_velocity": 1.0}, {}, "weights.torso_velocity", "robot.torso_joints"),
        ({"elbow_height": 1.0}, {"elbow_frame": "l_elbow_link"}, "weights.elbow_height", "robot.elbow_frame"),
        ({}, {"torso_joints": ["waist"]}, "robot", "not planned joints"),
    ):
        bad = tmp_path / f"{field}.yaml"
        bad.write_text(yaml.safe_dump(raw | {"weights": weights, "robot": raw["robot"] | robot}))
        res = runner.invoke(app, ["plan", str(bad), "--out", str(tmp_path / "bad")])
        assert res.exit_code == 2 and field in res.output and says in res.output and bad.name in res.output
    # the torso named by hand: the feature prices it
    named = tmp_path / "named.yaml"
    named.write_text(yaml.safe_dump(raw | {"weights": {"torso_velocity": 1.0},
                                           "robot": raw["robot"] | {"torso_joints": ["base_yaw"]}}))
    res = runner.invoke(app, ["plan", str(named), "--out", str(tmp_path / "named")])
    report = json.loads((tmp_path / "named" / "report.json").read_text())
    assert res.exit_code in (0, 1) and "torso_velocity" in report["cost_by_family"]
    assert report["torso_excursion_rad"] >= 0.0


def test_version_is_the_installed_one():
    from importlib.metadata import version

    import factorgraph_planner

    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0 and res.output.strip() == f"fgplan {version('factorgraph-planner')}"
    assert factorgraph_planner.__version__ == version("factorgraph-planner")


def test_simulate_refuses_a_trajectory_the_robot_cannot_be_commanded_to(tmp_path, seed_scene, robot):
    from factorgraph_planner.trajectory import Trajectory

    t = np.linspace(0.0, 1.0, 20)
    q = np.tile(np.asarray(seed_scene.robot.start), (len(t), 1))
    elbow = robot.joint_names.index("l_elbow")
    for name, value, says in ((
        "far", 1e6, "joint l_elbow at 1e+06 rad at sample 5, outside its limits"), (
        "past", robot.upper[elbow] + 0.01, "outside its limits")):
        bad = q.copy()
        bad[5:, elbow] = value
        path = tmp_path / f"{name}.npz"
        Trajectory(t, bad, np.gradient(bad, t, axis=0), tuple(robot.joint_names)).save(path)
        res = runner.invoke(app, ["simulate", str(SCENES / "icub_table_reach.yaml"),
                                  "--trajectory", str(path), "--out", str(tmp_path / name)])
        assert res.exit_code == 2 and f"{name}.npz: q: " in res.output and says in res.output
    # within the tolerance of a limit (interpolation, rounding) it runs
    edge = q.copy()
    edge[:, elbow] = robot.upper[elbow] + 0.5e-3
    robot.check_executable(robot.joint_names, edge)
    other = tmp_path / "other.npz"
    Trajectory(t, q[:, :3], q[:, :3], tuple(robot.joint_names[:3])).save(other)
    res = runner.invoke(app, ["simulate", str(SCENES / "icub_table_reach.yaml"), "--trajectory", str(other),
                              "--out", str(tmp_path / "other")])
    assert res.exit_code == 2 and "other.npz: joint_names: " in res.output


def test_simulate_exits_1_when_the_execution_fails_and_says_why(tmp_path, seed_scene, robot):
    from factorgraph_planner.sim.simulation import execution_verdict
    from factorgraph_planner.trajectory import Trajectory

    # holding the start: no contact, but the hand ends where it started, 30 cm from the target
    t = np.linspace(0.0, 0.5, 20)
    q = np.tile(np.asarray(seed_scene.robot.start), (len(t), 1))
    path = tmp_path / "still.npz"
    Trajectory(t, q, np.zeros_like(q), tuple(robot.joint_names)).save(path)
    res = runner.invoke(app, ["simulate", str(SEED), "--trajectory", str(path), "--out", str(tmp_path / "s")])
    report = json.loads((tmp_path / "s" / "sim_report.json").read_text())
    assert res.exit_code == 1 and report["success"] is False and "execution FAILED" in res.output
    reason = report["reason"]
    assert reason.startswith("final hand error") and "exceeds the tolerance 1.00 cm" in reason
    ok = {"contact_steps": 0, "contact_bodies": {}, "final_hand_error_m": 0.004}
    assert execution_verdict(ok, 0.01) == {"success": True, "reason": None}
    touched = ok | {"contact_steps": 3, "contact_bodies": {"table": 3}, "final_hand_error_m": float("nan")}
    verdict = execution_verdict(touched, 0.01)
    assert not verdict["success"]
    assert verdict["reason"].startswith("contact at 3 steps (table: 3); final hand error nan cm")


def test_a_ctrl_c_inside_a_c_callback_still_ends_the_run(tmp_path):
    # numba compiles through llvmlite, which calls back into Python: a Ctrl-C landing there
    # cannot propagate, and Python would print "Exception ignored" with a traceback and go on
    # (it failed a clean-clone CI run of the test above); here a libc qsort's comparator
    # stands in for llvmlite's callback
    import subprocess
    import sys

    script = tmp_path / "callback.py"
    script.write_text(
        "import ctypes, sys\n"
        "from factorgraph_planner.entry import _interrupt_again\n"
        "sys.unraisablehook = _interrupt_again\n"
        "CMP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int))\n"
        "calls = []\n"
        "def compare(a, b):\n"
        "    calls.append(1)\n"
        "    if len(calls) == 1:\n"
        "        raise KeyboardInterrupt\n"
        "    return a[0] - b[0]\n"
        "values = (ctypes.c_int * 3)(3, 1, 2)\n"
        "try:\n"
        "    ctypes.CDLL(None).qsort(values, 3, ctypes.sizeof(ctypes.c_int), CMP(compare))\n"
        "    for _ in range(200):\n"
        "        __import__('time').sleep(0.01)\n"
        "    print('carried on')\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted')\n")
    res = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert res.stdout.strip() == "interrupted", res.stdout + res.stderr
    assert "Traceback" not in res.stderr and "Exception ignored" not in res.stderr, res.stderr
