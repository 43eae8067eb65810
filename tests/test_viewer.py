"""The interactive viewer (viser) of a plan: served headless on a free port with the
scene's nodes, moved by its slider, and saved as a recording that decodes the way viser's
static client reads it (zstd around a msgpack header and the binary buffers)."""

from __future__ import annotations

import json

import msgspec
import numpy as np
import pytest
import zstandard
from typer.testing import CliRunner

from factorgraph_planner.cli import app
from tests.conftest import SCENES

runner = CliRunner()


def _decoded(path):
    """The recording's msgpack header (durationSeconds, messages, ...), as the client reads it."""
    raw = path.read_bytes()
    inner_size = int.from_bytes(raw[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[8:], max_output_size=inner_size)
    assert len(inner) == inner_size
    header = int.from_bytes(inner[:8], "little")
    return msgspec.msgpack.decode(inner[8:8 + header])


@pytest.fixture(scope="module")
def viewer(seed_plan):
    v = seed_plan.show()
    yield v
    v.close()


def test_the_viewer_holds_the_scene_and_follows_its_slider(viewer, seed_plan, seed_problem):
    assert viewer.port > 0
    assert set(viewer.obstacle_nodes) == {"table"}
    assert len(viewer.link_frames) == len(seed_problem.robot.links)
    assert np.allclose(viewer.hand_path[-1], seed_problem.target, atol=0.01)  # the plan ends at the target
    viewer.show_time(3.0)
    k = viewer.step
    assert abs(viewer.t[k] - 3.0) <= viewer.t[1] - viewer.t[0]
    lk = seed_problem.robot.links[-1]
    assert np.allclose(viewer.link_frames[-1].position, viewer.frames[1][k][lk.joint_id])
    d, link, obstacle = viewer.closest[k]
    assert obstacle == "table" and f"{link} to table" in viewer.status.content
    viewer.sphere_toggle.value = True
    viewer.show_step(k)
    assert viewer.sphere_nodes is not None and viewer.sphere_nodes.visible
    assert len(viewer.sphere_nodes.batched_positions) == len(seed_problem.spheres.radii)
    assert viewer.clearance.shape == (len(viewer.t), 1) and viewer.clearance.min() >= 0.01 - 1e-6
    assert "PlanResult(verified" in repr(seed_plan) and len(repr(seed_plan)) < 200
    assert len(viewer.sample_nodes) == 20  # hand paths drawn from the plan's posterior


def test_a_saved_recording_replays_the_plan(viewer, tmp_path):
    path = viewer.save(tmp_path / "plan.viser")
    head = _decoded(path)
    assert abs(head["durationSeconds"] - len(viewer.t) * (viewer.t[1] - viewer.t[0])) < 1e-6
    text = json.dumps(head["messages"], default=str)
    for node in ("/target", "/obstacles/table", "/hand_path", f"/robot/{viewer.robot.links[0].name}",
                 "/posterior/hand_19"):
        assert f'"{node}' in text, node
    assert viewer.step == 0  # back at the start after recording


def test_fgplan_view_saves_a_plans_recording(tmp_path):
    out = tmp_path / "plan"
    planned = runner.invoke(app, ["plan", str(SCENES / "icub_table_reach.yaml"), "--out", str(out)])
    assert planned.exit_code == 0
    res = runner.invoke(app, ["view", str(out), "--save", str(out / "plan.viser")])
    assert res.exit_code == 0, res.output
    head = _decoded(out / "plan.viser")
    assert head["durationSeconds"] > 5.9 and '"/posterior/hand_0' in json.dumps(head["messages"], default=str)
    np.savez(out / "posterior_samples.npz", hand=np.zeros((2, 5)))
    res = runner.invoke(app, ["view", str(out), "--save", str(tmp_path / "bad.viser")])
    assert res.exit_code == 2 and "posterior_samples.npz" in res.output
    (out / "report.json").write_text(json.dumps({"scene": "x"}))
    res = runner.invoke(app, ["view", str(out), "--save", str(tmp_path / "again.viser")])
    assert res.exit_code == 2 and "give --scene" in res.output
    res = runner.invoke(app, ["view", str(tmp_path), "--save", str(tmp_path / "x.viser")])
    assert res.exit_code == 2 and "no trajectory.npz" in res.output


def test_a_reactive_runs_moving_box_is_shown_where_it_is_at_each_step(seed_plan, seed_scene, tmp_path):
    # a box added at 1 s slides +y at 5 cm/s from 1.5 s for 2 s: the viewer of the run puts
    # it where it is at the shown step (where it was added before its motion, 7.5 cm on at
    # 3 s, 10 cm on once it stops), as the simulated world had it
    from factorgraph_planner.cli import _viewer

    seed_plan.trajectory.save(tmp_path / "executed.npz")
    box = {"name": "slider", "type": "box", "size": [0.05, 0.05, 0.05], "position": [-0.45, -0.3, 0.115]}
    react = {"reactions": [], "events": [
        {"t": 1.0, "add": box},
        {"t": 1.5, "move": {"obstacle": "slider", "duration": 2.0, "velocity": [0.0, 0.05, 0.0]}},
    ]}
    viewer = _viewer(seed_scene, tmp_path / "executed.npz", react=react)
    try:
        ((t_add, _, node),) = viewer.appearing
        assert t_add == 1.0
        for t, dy in ((1.2, 0.0), (3.0, 0.075), (5.0, 0.1)):
            viewer.show_time(t)
            shown = viewer.t[viewer.step]
            expected = 0.05 * min(max(shown - 1.5, 0.0), 2.0)
            assert abs(expected - dy) < 0.002  # the shown step is within a grid step of t
            assert np.allclose(node.position, [-0.45, -0.3 + expected, 0.115], atol=1e-9)
            assert node.visible
    finally:
        viewer.close()
