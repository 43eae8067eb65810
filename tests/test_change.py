"""What is new in a depth frame (`perception.change`): new points told from the static scene
and the robot, clustered into boxes, tracked from frame to frame; and the reactive run that
sees for itself (`fgplan react --perceive`)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from factorgraph_planner.cli import app
from factorgraph_planner.geometry.distance_field import Primitive, PrimitiveField
from factorgraph_planner.perception.change import ChangeDetector, ChangeParams, ObstacleTracker
from tests.conftest import SCENES

runner = CliRunner()
TABLE = Primitive.from_pose("table", "box", (-0.4, 0.0, 0.075), (0, 0, 0), (0.25, 0.45, 0.015))
PLANE = np.array([0.0, 0.0, 1.0, -0.09])  # the table's top, normal up
WORKSPACE = ((-0.8, -0.6, -0.15), (0.15, 0.6, 0.6))


def _box_surface(centre, size, rng, n=2000):
    """Points on the top face and the +x face (the camera's side) of a box."""
    c, h = np.asarray(centre, float), np.asarray(size, float) / 2
    top = c + np.column_stack([rng.uniform(-h[0], h[0], n), rng.uniform(-h[1], h[1], n), np.full(n, h[2])])
    front = c + np.column_stack([np.full(n, h[0]), rng.uniform(-h[1], h[1], n), rng.uniform(-h[2], h[2], n)])
    return np.vstack([top, front])


def _detector(body_centres=None, body_radii=None):
    field = PrimitiveField([TABLE])
    centres = np.zeros((0, 3)) if body_centres is None else body_centres
    radii = np.zeros(0) if body_radii is None else body_radii
    return ChangeDetector(field.distance, PLANE, WORKSPACE, lambda q: (centres, radii))


def test_a_new_box_is_found_and_the_table_and_the_robot_are_not():
    rng = np.random.default_rng(3)
    table = np.column_stack([rng.uniform(-0.64, -0.16, 20_000), rng.uniform(-0.44, 0.44, 20_000),
                             0.09 + 0.003 * rng.standard_normal(20_000)])
    box = _box_surface((-0.3, 0.1, 0.115), (0.05, 0.05, 0.05), rng)
    arm = np.array([-0.2, -0.2, 0.25]) + 0.03 * rng.standard_normal((3000, 3))  # the robot's own
    outliers = rng.uniform([-0.6, -0.4, 0.1], [-0.2, 0.4, 0.4], (8, 3))  # a few stray returns
    det = _detector(np.array([[-0.2, -0.2, 0.25]]), np.array([0.12]))
    change = det.frame(np.vstack([table, box, arm, outliers]), np.zeros(3))
    assert len(change.boxes) == 1
    centre, size = change.boxes[0]
    # it rests on the table: it reaches down to it; the seen faces give its extent
    assert centre == pytest.approx((-0.3, 0.1, 0.115), abs=0.01)
    assert size == pytest.approx((0.06, 0.06, 0.05), abs=0.012)
    assert not _detector().frame(table, np.zeros(3)).boxes  # the static scene alone: nothing


def test_the_tracker_confirms_moves_and_forgets():
    tr = ObstacleTracker(ChangeParams(confirm=2, forget=3, moved=0.01))
    box = (np.array([-0.3, 0.1, 0.115]), np.full(3, 0.05))
    assert not tr.step([box])  # seen once: not yet an obstacle
    first = tr.step([box])
    assert [o.name for o in first.add] == ["seen1"] and not first.remove
    assert not tr.step([(box[0] + [0.005, 0, 0], box[1])])  # 5 mm: the same place
    moved = tr.step([(box[0] + [0.03, 0, 0], box[1])])
    assert moved.remove == ["seen1"] and moved.add[0].position[0] == pytest.approx(-0.27, abs=1e-4)
    assert not tr.step([]) and not tr.step([])
    gone = tr.step([])
    assert gone.remove == ["seen1"] and not gone.add
    assert not tr.step([])  # forgotten for good


def _perceiving_run(tmp_path, events: list[dict]) -> tuple[dict, object]:
    """`fgplan react --perceive --camera-hz 10` of the react scene with `events` instead of its
    own: the run's report and its output folder."""
    scene = yaml.safe_load((SCENES / "icub_table_react.yaml").read_text())
    scene["events"] = events
    path = tmp_path / "scene.yaml"
    path.write_text(json.dumps(scene))
    out = tmp_path / "react"
    res = runner.invoke(app, ["react", str(path), "--perceive", "--camera-hz", "10", "--out", str(out)])
    assert res.exit_code == 0, res.output
    return json.loads((out / "react_report.json").read_text()), out


@pytest.mark.long(seconds=40)
def test_the_reach_sees_a_box_appear_and_go(tmp_path):
    # the react scene's box appears at 0.5 s and is taken away at 2.5 s; the planner is told
    # neither: the camera (10 Hz) sees both, and the plan is updated for each. The target
    # moves at 3.5 s: that, the user's command, the planner is told
    own = yaml.safe_load((SCENES / "icub_table_react.yaml").read_text())["events"]
    report, out = _perceiving_run(tmp_path, own + [{"t": 2.5, "remove": "falling_box"},
                                                   {"t": 3.5, "target": [-0.36, -0.10, 0.17]}])
    changed = [f for f in report["perception"]["frames"] if f["change"]]
    assert len(changed) == 2 and "box seen1" in changed[0]["change"] and changed[1]["change"] == "seen1 gone"
    assert 0.5 < changed[0]["t"] < 0.9 and 2.5 < changed[1]["t"] < 3.0
    assert all(f["verified"] and f["true_verified"] for f in changed)
    assert [r["change"].split(" ")[0] for r in report["reactions"]] == ["seen:", "seen:", "target"]
    assert report["target"] == [-0.36, -0.10, 0.17]
    assert report["contact_steps"] == 0 and report["final_hand_error_m"] <= 0.02
    assert (out / "latency.png").stat().st_size > 10_000


@pytest.mark.long(seconds=25)
def test_a_static_scene_changes_nothing(tmp_path):
    report, _ = _perceiving_run(tmp_path, [])
    assert report["perception"]["summary"]["updates"] == 0 and report["perception"]["summary"]["frames"] >= 59
