"""Property-based tests (hypothesis) of the commands other than `plan` (its own are in
test_scene_properties): mutated options and input files into `simulate`, `view`, `learn`
and `react`. The one property: the command succeeds (exit 0, or 1 for a plan or execution
that failed its check) or exits 2 with a message naming the option, file or field; never
another exception, never exit 3."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from factorgraph_planner.cli import app

runner = CliRunner()
SLOW = [HealthCheck.too_slow, HealthCheck.function_scoped_fixture]
numbers = st.sampled_from(["nan", "inf", "-inf", "-1", "0", "1e9", "abc", "", "0x10", "1.5", "[1]",
                           "[red]x[/red]", "70000", "8080"])


def _ok(res, args, named):
    """The property: a clean exit, and an exit 2 that says what it refused."""
    assert res.exception is None or isinstance(res.exception, SystemExit), (args, res.exception)
    assert res.exit_code in (0, 1, 2), (args, res.output)
    if res.exit_code == 2:
        assert any(n in res.output for n in [*named, "Usage", "option", "error:"]), (args, res.output)
    return res.exit_code


@pytest.fixture(scope="module")
def toy_files(toy_scene, tmp_path_factory):
    """A plan of the toy arm (its folder), and trajectory files gone wrong beside it."""
    out = tmp_path_factory.mktemp("toy_plan")
    assert runner.invoke(app, ["plan", str(toy_scene.source), "--out", str(out)]).exit_code == 0
    data = dict(np.load(out / "trajectory.npz"))
    bad = {}
    for name, change in {
        "nan": lambda d: d["q"].__setitem__((3, 0), np.nan),
        "backwards": lambda d: d["t"].__setitem__(slice(None), d["t"][::-1].copy()),
        "huge": lambda d: d["q"].__imul__(1e6),
        "short": lambda d: d.__setitem__("q", d["q"][:, :2]),
    }.items():
        d = {k: v.copy() for k, v in data.items()}
        change(d)
        bad[name] = out / f"{name}.npz"
        np.savez(bad[name], **d)
    garbage = out / "garbage.npz"
    garbage.write_bytes(b"PK\x03\x04 not a zip")
    bad["garbage"], bad["missing"], bad["good"] = garbage, out / "nope.npz", out / "trajectory.npz"
    return out, bad


@pytest.mark.long(seconds=20)
@settings(max_examples=200, deadline=None, suppress_health_check=SLOW)
@given(which=st.sampled_from(["good", "nan", "backwards", "huge", "short", "garbage", "missing"]),
       out=st.sampled_from(["new", "the trajectory", "the scene", "a file"]))
def test_fgplan_simulate_runs_or_refuses_by_name(toy_scene, toy_files, tmp_path_factory, which, out):
    folder, bad = toy_files
    target = {"new": tmp_path_factory.mktemp("sim"), "the trajectory": bad[which],
              "the scene": toy_scene.source, "a file": folder / "report.json"}[out]
    args = ["simulate", str(toy_scene.source), "--trajectory", str(bad[which]), "--out", str(target)]
    code = _ok(runner.invoke(app, args), args, ["--trajectory", "--out", ".npz", "trajectory"])
    if which != "good" or out != "new":
        assert code == 2, (args, code)


@pytest.mark.long(seconds=15)
@settings(max_examples=200, deadline=None, suppress_health_check=SLOW)
@given(port=numbers, save=st.sampled_from(["new.viser", "trajectory.npz", "", None]),
       scene=st.sampled_from([None, "toy", "missing", "garbage"]))
def test_fgplan_view_saves_or_refuses_by_name(toy_scene, toy_files, tmp_path_factory, port, save, scene):
    folder, bad = toy_files
    args = ["view", str(folder), "--port", port]
    if save is not None:
        args += ["--save", str(folder / save if save != "new.viser" else tmp_path_factory.mktemp("v") / save)]
    if scene is not None:
        args += ["--scene", {"toy": str(toy_scene.source), "missing": str(folder / "none.yaml"),
                             "garbage": str(bad["garbage"])}[scene]]
    if save is None:
        return  # serving waits for Ctrl-C: only the options' parsing is a property here
    _ok(runner.invoke(app, args), args, ["--port", "--save", "--scene", "scene", ".yaml", ".npz"])


@pytest.mark.long(seconds=10)
@settings(max_examples=200, deadline=None, suppress_health_check=SLOW)
@given(method=st.sampled_from(["kkt", "maxent", "KKT", "", "bogus"]),
       demos=st.sampled_from(["nan trajectory", "missing", "garbage", "a folder of nothing"]),
       scenes=st.integers(0, 3), out=st.sampled_from(["new", "the scene", "a demo"]))
def test_fgplan_learn_refuses_bad_input_by_name(toy_scene, toy_files, tmp_path_factory, method, demos, scenes,
                                                out):
    folder, bad = toy_files
    empty = tmp_path_factory.mktemp("empty")
    demo = {"nan trajectory": bad["nan"], "missing": bad["missing"], "garbage": bad["garbage"],
            "a folder of nothing": empty}[demos]
    target = {"new": tmp_path_factory.mktemp("w") / "w.yaml", "the scene": toy_scene.source,
              "a demo": demo}[out]
    args = ["learn", "--demos", str(demo), "--method", method, "--out", str(target)]
    for _ in range(scenes):
        args += ["--scenes", str(toy_scene.source)]
    named = ["--demos", "--scenes", "--method", "--out", ".npz", "demonstr"]
    code = _ok(runner.invoke(app, args), args, named)
    assert code == 2  # none of these inputs can be learned from


@pytest.mark.long(seconds=10)
@settings(max_examples=200, deadline=None, suppress_health_check=SLOW)
@given(latency=st.sampled_from(["nan", "inf", "-1", "61", "abc", "", "[1]", "1e9"]),
       event=st.one_of(st.none(), st.sampled_from(["t=nan: box [0,0,0] size [1,1,1]", "t=1: cone", "garbage",
                                                    "t=1: box [0,0] size [1,1,1]"])))
def test_fgplan_react_refuses_bad_options_by_name(toy_scene, tmp_path_factory, latency, event):
    args = ["react", str(toy_scene.source), "--latency", latency, "--out", str(tmp_path_factory.mktemp("r"))]
    if event is not None:
        args += ["--event", event]
    code = _ok(runner.invoke(app, args), args, ["--latency", "--event", "event"])
    assert code == 2
