"""Issue 31's hostile-input campaign, rerun as one test: the kinds of bad input its report
lists (non-finite, negative, huge and mistyped scene values; broken, foreign, huge and
deeply nested files; meshes, clouds and URDFs that are not what they claim; options out of
range; outputs that are inputs; markup in names and paths), each fed to the command that
reads it, on the four-joint toy arm (or the iCub where only it has the field).

The promises every case is held to (`_keeps_the_promises`):
- the command ends with exit 0 (verified), 1 (planned or executed, the check failed) or 2
  (refused, the message naming the field, option or file); never another exception, never
  3 (an unexpected error);
- a refusal comes within 10 s;
- no output file is corrupt: every JSON parses strictly (no NaN or Infinity), every .npz
  and .png reads;
- `success: true` only with exit 0, and a plan that says so passes the exact check again
  (the trajectory it wrote, the scene it read).

The report's own list of 169 inputs was not kept; these cases are rebuilt from its classes
and examples (`CASES`, at least 169 of them)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image
from typer.testing import CliRunner

from factorgraph_planner.cli import app
from tests.toy_robot import write_toy_scene

runner = CliRunner()
SCENES = Path(__file__).resolve().parents[1] / "factorgraph_planner" / "scenes"
REFUSAL_SECONDS = 10.0


@dataclass
class Case:
    """One hostile input: the command line (made in the workspace `ws`), the exits it may
    end with and the words one of which a refusal's message must hold."""

    kind: str
    argv: Callable[[Workspace], list[str]]
    codes: frozenset[int] = frozenset({2})
    named: tuple[str, ...] = ()


@dataclass
class Workspace:
    """The toy arm's scene and plan, and a folder for each case's files and outputs."""

    root: Path
    scene: Path
    raw: dict
    plan: Path
    count: list[int] = field(default_factory=lambda: [0])

    def fresh(self, name: str = "case") -> Path:
        """A new folder for one case."""
        self.count[0] += 1
        d = self.root / f"{self.count[0]:03d}_{name}"
        d.mkdir()
        return d

    def scene_with(self, change: Callable[[dict], None], folder: Path | None = None) -> Path:
        """The toy scene changed by `change` (on a copy of its dict), written beside the
        toy URDF's absolute path."""
        raw = json.loads(json.dumps(self.raw))
        change(raw)
        folder = folder or self.fresh("scene")
        path = folder / "scene.yaml"
        path.write_text(yaml.safe_dump(raw, sort_keys=False))
        return path

    def trajectory_with(self, change: Callable[[dict], None]) -> Path:
        """The toy plan's trajectory.npz changed by `change` (on copies of its arrays)."""
        data = {k: v.copy() for k, v in np.load(self.plan / "trajectory.npz").items()}
        change(data)
        path = self.fresh("trajectory") / "trajectory.npz"
        np.savez(path, **data)
        return path


def _set(path: str, value) -> Callable[[dict], None]:
    """A change setting the dotted `path` (list indices as numbers) of a scene dict."""
    keys = [int(k) if k.isdigit() else k for k in path.split(".")]

    def change(raw: dict) -> None:
        node = raw
        for k in keys[:-1]:
            node = node.setdefault(k, {}) if isinstance(k, str) else node[k]
        node[keys[-1]] = value

    return change


def _plan(scene: Callable[[Workspace], Path], *options: str) -> Callable[[Workspace], list[str]]:
    return lambda ws: ["plan", str(scene(ws)), "--out", str(ws.fresh("out")), *options]


# --- the cases -------------------------------------------------------------------------------
BAD_NUMBERS = {"nan": float("nan"), "inf": float("inf"), "-inf": float("-inf"), "negative": -1.0,
               "zero": 0.0, "huge": 1e12, "text": "abc", "list": [1, 2], "null": None}
# the scene values each of BAD_NUMBERS goes into: some values are fine for some fields (a
# zero clearance, a negative position), which then plan (exit 0 or 1, with the promises)
SCENE_FIELDS = ["target.tolerance", "target.position.0", "robot.start.1", "robot.velocity_limit",
                "robot.payload_kg", "planning.duration", "planning.steps", "planning.clearance",
                "planning.support_states", "obstacles.0.size.0", "obstacles.0.position.2",
                "simulation.kp", "perception.voxel", "perception.sdf_spacing", "perception.camera.near",
                "perception.noise.seed", "robot.root_height", "target.approach_distance",
                "target.approach_duration", "target.approach_line_tolerance"]


def _value_cases() -> list[Case]:
    out = []
    for fld in SCENE_FIELDS:
        last = [k for k in fld.split(".") if not k.isdigit()][-1]
        for name, value in BAD_NUMBERS.items():
            out.append(Case(f"{fld} = {name}", _plan(lambda ws, f=fld, v=value: ws.scene_with(_set(f, v))),
                            frozenset({0, 1, 2}), (last,)))
    return out


def _text_file(body: str | bytes, name: str = "scene.yaml") -> Callable[[Workspace], Path]:
    def make(ws: Workspace) -> Path:
        path = ws.fresh("file") / name
        (path.write_bytes if isinstance(body, bytes) else path.write_text)(body)
        return path
    return make


def _many_boxes(ws: Workspace) -> Path:
    boxes = "".join(f"  - {{name: b{i}, type: box, size: [0.01, 0.01, 0.01], position: [1, {i}, 1]}}\n"
                    for i in range(80_000))
    text = yaml.safe_dump({k: v for k, v in ws.raw.items() if k != "obstacles"}, sort_keys=False)
    path = ws.fresh("boxes") / "scene.yaml"
    path.write_text(text + "obstacles:\n" + boxes)
    return path


def _utf16(ws: Workspace) -> Path:
    path = ws.fresh("utf16") / "scene.yaml"
    path.write_bytes(yaml.safe_dump(ws.raw).encode("utf-16"))
    return path


def _duplicated_key(ws: Workspace) -> Path:
    path = ws.fresh("dup") / "scene.yaml"
    path.write_text(yaml.safe_dump(ws.raw, sort_keys=False) + "name: again\n")
    return path


def _markup_folder(ws: Workspace) -> Path:
    folder = ws.fresh("markup") / "x[/x]"  # folders "x[" and "x]": the path reads [/x]
    folder.mkdir(parents=True)
    return ws.scene_with(_set("target.tolerance", -1.0), folder)


FILE_CASES = [
    Case("binary scene", _plan(_text_file(bytes(range(256)) * 4)), named=("scene",)),
    Case("UTF-16 scene", _plan(_utf16), named=("scene", "UTF")),
    Case("empty scene", _plan(_text_file("")), named=("scene",)),
    Case("a list, not a mapping", _plan(_text_file("- 1\n- 2\n")), named=("scene",)),
    Case("nested 20,000 deep", _plan(_text_file("name: " + "[" * 20_000 + "]" * 20_000 + "\n")),
         named=("scene", "nest", "deep")),
    Case("a duplicated key", _plan(_duplicated_key), named=("name", "duplicate")),
    Case("an unknown field", _plan(lambda ws: ws.scene_with(_set("planning.speed", 2)))),
    Case("no target", _plan(lambda ws: ws.scene_with(lambda r: r.pop("target"))), named=("target",)),
    Case("80,000 boxes (a 5 MB scene)", _plan(_many_boxes), named=("scene", "bytes", "obstacles")),
    Case("markup in a path", _plan(_markup_folder), named=("x[/x]",)),
    Case("markup in the name", _plan(lambda ws: ws.scene_with(lambda r: (r.update(name="[red]x[/red]"),
                                                                        _set("target.tolerance", 0)(r)))),
         named=("tolerance",)),
    Case("no such scene", lambda ws: ["plan", str(ws.root / "missing.yaml"), "--out", str(ws.fresh())],
         named=("missing.yaml",)),
    Case("a folder as the scene", lambda ws: ["plan", str(ws.fresh("folder")), "--out", str(ws.fresh())],
         named=("scene",)),
    Case("two obstacles of one name", _plan(lambda ws: ws.scene_with(
        lambda r: r["obstacles"].append(dict(r["obstacles"][0])))), named=("unique", "obstacle")),
    Case("a string 1 MB long", _plan(lambda ws: ws.scene_with(_set("description", "x" * 1_000_000))),
         frozenset({0, 1, 2})),
]


def _obstacle(kind: str, **fields) -> Callable[[dict], None]:
    def change(raw: dict) -> None:
        raw["obstacles"] = [{"name": "thing", "type": kind, "position": [1.0, 1.0, 1.0], **fields}]
    return change


def _with_file(name: str, body: str, kind: str, **fields) -> Callable[[Workspace], Path]:
    def make(ws: Workspace) -> Path:
        folder = ws.fresh(kind)
        (folder / name).write_text(body)
        return ws.scene_with(_obstacle(kind, file=str(folder / name), **fields), folder)
    return make


CUBE_OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"
PCD_HEADER = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
              "WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA ascii\n")
MESH_AND_CLOUD_CASES = [
    Case("a text .stl that is no mesh", _plan(_with_file("m.stl", "solid x\nnot a facet\n", "mesh")),
         named=("m.stl", "mesh")),
    Case("an empty .obj", _plan(_with_file("m.obj", "", "mesh")), named=("m.obj", "mesh")),
    Case("mesh scale 0", _plan(_with_file("m.obj", CUBE_OBJ, "mesh", scale=0.0)), named=("scale",)),
    Case("mesh scale NaN", _plan(_with_file("m.obj", CUBE_OBJ, "mesh", scale=float("nan"))),
         named=("scale",)),
    Case("a missing mesh file", _plan(lambda ws: ws.scene_with(_obstacle("mesh", file="none.obj"))),
         named=("none.obj",)),
    Case("a truncated ASCII .pcd (2,000 announced, 700 given)",
         _plan(_with_file("c.pcd", PCD_HEADER.format(n=2000) + "0.1 0.2 0.3\n" * 700, "pointcloud")),
         named=("c.pcd",)),
    Case("a .pcd of NaN points", _plan(_with_file("c.pcd", PCD_HEADER.format(n=50) + "nan nan nan\n" * 50,
                                                  "pointcloud")), frozenset({0, 1, 2}), ("c.pcd",)),
    Case("an empty .pcd", _plan(_with_file("c.pcd", "", "pointcloud")), named=("c.pcd",)),
    Case("a .pcd that is YAML", _plan(_with_file("c.pcd", "a: 1\n", "pointcloud")), named=("c.pcd",)),
]

ROBOT_CASES = [
    Case("a URDF that is no URDF", _plan(lambda ws: ws.scene_with(
        _set("robot.urdf", str(ws.scene)))), named=("urdf",)),
    Case("a missing URDF", _plan(lambda ws: ws.scene_with(_set("robot.urdf", "none.urdf"))), named=("urdf",)),
    Case("an unknown description", _plan(lambda ws: ws.scene_with(
        lambda r: (r["robot"].pop("urdf"), _set("robot.description", "hal9000")(r)))),
         named=("description", "hal9000")),
    Case("an unknown joint", _plan(lambda ws: ws.scene_with(_set("robot.joints.1", "l_nose"))),
         named=("l_nose", "joints")),
    Case("an unknown end effector", _plan(lambda ws: ws.scene_with(_set("robot.end_effector", "l_claw"))),
         named=("l_claw", "end_effector")),
    Case("a start of the wrong length", _plan(lambda ws: ws.scene_with(_set("robot.start", [0.0]))),
         named=("start",)),
    Case("an iCub fixed joint at 100 rad", lambda ws: [
        "plan", str(_icub_with(ws, _set("robot.fixed", {"r_elbow": 100.0}))), "--out", str(ws.fresh())],
         named=("r_elbow", "fixed")),
    Case("an iCub fixed joint that is planned", lambda ws: [
        "plan", str(_icub_with(ws, _set("robot.fixed", {"l_elbow": 0.1}))), "--out", str(ws.fresh())],
         named=("l_elbow", "fixed")),
]


def _icub_with(ws: Workspace, change: Callable[[dict], None], scene: str = "icub_table_reach.yaml") -> Path:
    """A packaged iCub `scene` changed by `change`, written to a fresh folder."""
    raw = yaml.safe_load((SCENES / scene).read_text())
    change(raw)
    path = ws.fresh("icub") / "scene.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


SCENE_STRUCTURE_CASES = [
    Case("camera near beyond far", _plan(lambda ws: ws.scene_with(
        lambda r: (_set("perception.camera.near", 5.0)(r), _set("perception.camera.far", 1.0)(r)))),
         named=("near", "far")),
    Case("camera position NaN", _plan(lambda ws: ws.scene_with(
        _set("perception.camera.position", [float("nan"), 0.0, 0.5]))), named=("position",)),
    Case("workspace NaN", _plan(lambda ws: ws.scene_with(
        _set("perception.workspace", [[float("nan"), 0, 0], [1, 1, 1]]))), named=("workspace",)),
    Case("workspace inside out", _plan(lambda ws: ws.scene_with(
        _set("perception.workspace", [[1, 1, 1], [0, 0, 0]]))), named=("workspace",)),
    Case("an event at NaN s", _plan(lambda ws: ws.scene_with(
        _set("events", [{"t": float("nan"), "target": [0.3, 0, 0.3]}]))), named=("t", "events")),
    Case("an event with nothing", _plan(lambda ws: ws.scene_with(_set("events", [{"t": 1.0}]))),
         named=("event",)),
    Case("an event adding garbage", _plan(lambda ws: ws.scene_with(
        _set("events", [{"t": 1.0, "add": {"type": "teapot"}}]))), named=("add", "events")),
    Case("a weight NaN", _plan(lambda ws: ws.scene_with(_set("weights", {"obstacle": float("nan")}))),
         named=("weights", "obstacle")),
    Case("a weight negative", _plan(lambda ws: ws.scene_with(_set("weights", {"reach": -1.0}))),
         named=("weights", "reach")),
    Case("a weight of no family", _plan(lambda ws: ws.scene_with(_set("weights", {"charm": 1.0}))),
         named=("weights", "charm")),
    Case("a weights file that is missing", _plan(lambda ws: ws.scene_with(_set("weights", "none.yaml"))),
         named=("weights", "none.yaml")),
    Case("an elbow-height weight on a robot without the frame", _plan(lambda ws: ws.scene_with(
        lambda r: (_set("weights", {"elbow_height": 1.0})(r), _set("robot.elbow_frame", "l_knee")(r)))),
         named=("elbow",)),
    Case("a target 14 cm out of reach, tolerance infinite", _plan(lambda ws: ws.scene_with(
        lambda r: (_set("target.position", [2.0, 0.0, 0.3])(r), _set("target.tolerance", float("inf"))(r)))),
         frozenset({1, 2}), ("tolerance",)),
    Case("a target out of reach", _plan(lambda ws: ws.scene_with(_set("target.position", [2.0, 0.0, 0.3]))),
         frozenset({1, 2}), ("target", "reach")),
    Case("an approach without the hand's axis", _plan(lambda ws: ws.scene_with(
        _set("target.approach", [0, 0, -1]))), named=("approach_axis",)),
    Case("an approach of zero length", _plan(lambda ws: ws.scene_with(
        lambda r: (_set("target.approach", [0, 0, 0])(r), _set("robot.approach_axis", [1, 0, 0])(r)))),
         named=("approach",)),
    Case("an approach axis NaN", _plan(lambda ws: ws.scene_with(
        lambda r: (_set("target.approach", [0, 0, -1])(r),
                   _set("robot.approach_axis", [float("nan"), 0, 0])(r)))), named=("approach_axis",)),
    Case("an approach tolerance of 0 deg", _plan(lambda ws: ws.scene_with(
        _set("target.approach_tolerance_deg", 0))), named=("approach_tolerance",)),
    Case("an approach tolerance of 100 deg", _plan(lambda ws: ws.scene_with(
        _set("target.approach_tolerance_deg", 100))), named=("approach_tolerance",)),
    Case("an approach no arm can take", _plan(lambda ws: ws.scene_with(
        lambda r: (_set("target.approach", [0, 1, 0])(r), _set("robot.approach_axis", [1, 0, 0])(r)))),
         frozenset({0, 1}), ("approach",)),
]


def _garbage(ws: Workspace, name: str = "garbage.npz") -> Path:
    path = ws.fresh("garbage") / name
    path.write_bytes(b"PK\x03\x04 not a zip")
    return path


def _npy_as_npz(ws: Workspace) -> Path:
    path = ws.fresh("npy") / "trajectory.npz"
    with open(path, "wb") as f:
        np.save(f, np.zeros((10, 4)))
    return path


PLAN_OPTION_CASES = [
    Case(f"--steps {v}", lambda ws, v=v: ["plan", str(ws.scene), "--out", str(ws.fresh()), "--steps", v],
         named=("--steps", "steps"))
    for v in ("-1", "0", "1", "1000000000", "abc", "nan")
] + [
    Case(f"--support-states {v}", lambda ws, v=v: ["plan", str(ws.scene), "--out", str(ws.fresh()),
                                                   "--support-states", v], named=("support",))
    for v in ("10000", "2", "-3", "abc")
] + [
    Case(f"--optimizer {v!r}", lambda ws, v=v: ["plan", str(ws.scene), "--out", str(ws.fresh()),
                                                "--optimizer", v], named=("optimizer",))
    for v in ("bogus", "")
] + [
    Case(f"--demo-weight {v}", lambda ws, v=v: ["plan", str(ws.scene), "--out", str(ws.fresh()), "--demos",
                                                str(ws.plan / "trajectory.npz"), "--demo-weight", v],
         named=("demo",))
    for v in ("-1", "nan", "inf")
] + [
    Case("--demos missing", lambda ws: ["plan", str(ws.scene), "--out", str(ws.fresh()), "--demos",
                                        str(ws.root / "none.npz")], named=("none.npz", "--demos")),
    Case("--demos garbage", lambda ws: ["plan", str(ws.scene), "--out", str(ws.fresh()), "--demos",
                                        str(_garbage(ws))], named=("garbage.npz", "--demos")),
    Case("--out an existing file", lambda ws: ["plan", str(ws.scene), "--out", str(ws.plan / "report.json")],
         named=("--out", "report.json")),
    Case("--out the scene itself", lambda ws: ["plan", str(ws.scene), "--out", str(ws.scene)],
         named=("--out",)),
    Case("--out where nothing can be written", lambda ws: ["plan", str(ws.scene), "--out", "/proc/fgp_out"],
         named=("--out", "/proc")),
]


def _simulate(trajectory: Callable[[Workspace], Path], out: Callable[[Workspace, Path], Path] | None = None):
    def argv(ws: Workspace) -> list[str]:
        t = trajectory(ws)
        return ["simulate", str(ws.scene), "--trajectory", str(t), "--out",
                str(out(ws, t) if out else ws.fresh("sim"))]
    return argv


def _nan_rows(d: dict) -> None:
    d["q"][3, 0] = np.nan


SIMULATE_CASES = [
    Case("simulate: NaN in q", _simulate(lambda ws: ws.trajectory_with(_nan_rows)), named=("trajectory",)),
    Case("simulate: time backwards", _simulate(lambda ws: ws.trajectory_with(
        lambda d: d.__setitem__("t", d["t"][::-1].copy()))), named=("trajectory", "time")),
    Case("simulate: 1e6 times the limits", _simulate(lambda ws: ws.trajectory_with(
        lambda d: d.__setitem__("q", d["q"] * 1e6))), named=("trajectory", "limit")),
    Case("simulate: two joints of four", _simulate(lambda ws: ws.trajectory_with(
        lambda d: d.__setitem__("q", d["q"][:, :2]))), named=("trajectory", "joint")),
    Case("simulate: a .npy renamed .npz", _simulate(_npy_as_npz), named=("trajectory",)),
    Case("simulate: garbage", _simulate(_garbage), named=("garbage.npz",)),
    Case("simulate: no such trajectory", _simulate(lambda ws: ws.root / "none.npz"), named=("none.npz",)),
    Case("simulate: --out the trajectory", _simulate(lambda ws: ws.trajectory_with(lambda d: None),
                                                     lambda ws, t: t), named=("--out",)),
]


def _learn(demos: Callable[[Workspace], Path], *extra: str, out=None) -> Callable[[Workspace], list[str]]:
    def argv(ws: Workspace) -> list[str]:
        return ["learn", "--demos", str(demos(ws)), "--scenes", str(ws.scene), "--out",
                str(out(ws) if out else ws.fresh("learn") / "w.yaml"), *extra]
    return argv


LEARN_CASES = [
    Case("learn: --out the scene it reads",
         _learn(lambda ws: ws.plan / "trajectory.npz", out=lambda ws: ws.scene), named=("--out",)),
    Case("learn: demos missing", _learn(lambda ws: ws.root / "none.npz"), named=("none.npz", "--demos")),
    Case("learn: demos garbage", _learn(_garbage), named=("garbage.npz", "--demos")),
    Case("learn: NaN rows", _learn(lambda ws: ws.trajectory_with(_nan_rows)),
         named=("--demos", "trajectory")),
    Case("learn: a 7-joint trajectory", _learn(lambda ws: ws.trajectory_with(
        lambda d: d.__setitem__("q", np.hstack([d["q"], d["q"][:, :3]])))), named=("--demos", "joint")),
    Case("learn: --method bogus", _learn(lambda ws: ws.plan / "trajectory.npz", "--method", "bogus"),
         named=("--method",)),
]


def _react(*options: str) -> Callable[[Workspace], list[str]]:
    return lambda ws: ["react", str(ws.scene), "--out", str(ws.fresh("react")), *options]


REACT_CASES = [Case(f"react: --latency {v}", _react("--latency", v), named=("--latency", "latency"))
               for v in ("-1", "nan", "inf", "abc")] + [
    Case(f"react: --event {e!r}", _react("--event", e), named=("--event", "event"))
    for e in ("t=1.5: box", "t=nan: box [0,0,0] size [1,1,1]", "t=1.5: sphere [0,0,0] radius -1",
              "t=99: target [0.3,0,0.3]", "garbage", "t=1.5: box [0,0] size [1,1,1]",
              "t=1.5: box [0,0,0] size [0,1,1]")
] + [
    # a reach ending in a grasp's approach: the replanner would not keep the approach
    Case("react: a reach ending in an approach segment", lambda ws: [
        "react", str(ws.scene_with(lambda r: (_set("target.approach", [0, 0, -1])(r),
                                              _set("robot.approach_axis", [1, 0, 0])(r),
                                              _set("target.approach_distance", 0.05)(r)))),
        "--out", str(ws.fresh("react")), "--event", "t=1.0: box [0.3,0,0.3] size [0.05,0.05,0.05]"],
         named=("approach_distance",)),
]

VIEW_AND_PERCEIVE_CASES = [
    Case(f"view: --port {v}", lambda ws, v=v: ["view", str(ws.plan), "--port", v, "--save",
                                               str(ws.fresh("view") / "p.viser")],
         named=("--port", "port"))
    for v in ("-1", "70000", "abc")
] + [
    Case("view: --save onto the trajectory", lambda ws: ["view", str(ws.plan), "--save",
                                                         str(ws.plan / "trajectory.npz")], named=("--save",)),
    Case("view: no such plan", lambda ws: ["view", str(ws.root / "none")], named=("none",)),
    Case("perceive: --out an existing file", lambda ws: ["perceive", str(ws.scene), "--out",
                                                         str(ws.plan / "report.json")], named=("--out",)),
    Case("perceive: a scene that is no scene", lambda ws: ["perceive", str(_garbage(ws, "s.yaml")), "--out",
                                                           str(ws.fresh())], named=("s.yaml",)),
]

def _can_with(ws: Workspace, change: Callable[[dict], None]) -> Path:
    return _icub_with(ws, change, "icub_grasp_can.yaml")


def _grasp(change: Callable[[dict], None], *options: str) -> Callable[[Workspace], list[str]]:
    return lambda ws: ["grasp", str(_can_with(ws, change)), "--out", str(ws.fresh("out")), *options]


def _closing_only(raw: dict) -> None:
    raw["robot"]["approach_axis"] = [0, -1, 0]
    raw["target"].update(approach=[0, 0, -1], closing=[1, 0, 0])


def _train(option: str, value: str) -> Callable[[Workspace], list[str]]:
    return lambda ws: ["grasp-train", option, value, "--out", str(ws.fresh() / "m.npz")]


# the grasp's inputs: every case is refused before any planning (a valid grasp takes 30 s)
GRASP_CASES = [
    Case(f"grasp: obstacles.1.{fld} = {name}", _grasp(_set(f"obstacles.1.{fld}", value)), named=(fld,))
    for fld in ("mass", "friction") for name, value in BAD_NUMBERS.items() if name != "null"
] + [
    Case("grasp: no such object", _grasp(_set("target.object", "cup")), named=("target.object", "cup")),
    Case("grasp: a massless object", _grasp(lambda r: r["obstacles"][1].pop("mass")),
         named=("target.object",)),
    Case("grasp: the table", _grasp(_set("target.object", "table")), named=("target.object", "table")),
    Case("grasp: neither a position nor an object", _grasp(_set("target", {"tolerance": 0.01})),
         named=("target",)),
    Case("grasp: a scene without target.object",
         lambda ws: ["grasp", str(ws.scene), "--out", str(ws.fresh())], named=("target.object",)),
    Case("grasp: an unknown hand", _grasp(_set("robot.hand", "mk9")), named=("hand",)),
    Case("plan: a grasp target",
         lambda ws: ["plan", str(_can_with(ws, lambda r: None)), "--out", str(ws.fresh())],
         named=("target.object",)),
] + [Case(f"grasp: --candidates {v}", _grasp(lambda r: None, "--candidates", v), named=("--candidates",))
     for v in ("0", "-1", "51", "abc")] + [
    Case("grasp: --scorer best", _grasp(lambda r: None, "--scorer", "best"), named=("--scorer",)),
    Case("grasp: --model that is no model",
         lambda ws: [*_grasp(lambda r: None)(ws), "--model", str(_garbage(ws, "m.npz"))], named=("m.npz",)),
    Case("grasp: --demos missing",
         lambda ws: [*_grasp(lambda r: None)(ws), "--demos", str(ws.root / "no_demos")], named=("no_demos",)),
    Case("grasp: --model missing",
         lambda ws: [*_grasp(lambda r: None)(ws), "--model", str(ws.root / "no.npz")], named=("no.npz",)),
    Case("plan: target.closing without target.approach",
         lambda ws: ["plan", str(_icub_with(ws, _set("target.closing", [1, 0, 0]))), "--out",
                     str(ws.fresh())], named=("closing",)),
    Case("plan: target.closing without robot.closing_axis",
         lambda ws: ["plan", str(_icub_with(ws, _closing_only)), "--out", str(ws.fresh())],
         named=("robot.closing_axis",)),
] + [Case(f"grasp-train: {opt} {v}", _train(opt, v), named=(opt,))
     for opt, v in (("--trials", "0"), ("--trials", "abc"), ("--workers", "0"), ("--workers", "-2"))] + [
    Case("grasp-train: --out a folder", lambda ws: ["grasp-train", "--trials", "1", "--out", str(ws.fresh())],
         named=("--out",)),
]


CASES = (_value_cases() + FILE_CASES + MESH_AND_CLOUD_CASES + ROBOT_CASES + SCENE_STRUCTURE_CASES
         + PLAN_OPTION_CASES + SIMULATE_CASES + LEARN_CASES + REACT_CASES + VIEW_AND_PERCEIVE_CASES
         + GRASP_CASES)


# --- the promises ----------------------------------------------------------------------------
def _strict_json(path: Path):
    def refuse(token: str):
        raise ValueError(f"{path}: {token} is not JSON")
    return json.loads(path.read_text(), parse_constant=refuse)


def _outputs_are_whole(folder: Path) -> dict | None:
    """Every file in `folder` reads; the report (report.json, or the commands' own) if any."""
    report = None
    for f in sorted(folder.rglob("*")):
        if f.suffix == ".json":
            data = _strict_json(f)
            if f.name.endswith("report.json"):
                report = data if report is None or f.name == "report.json" else report
        elif f.suffix == ".npz":
            with np.load(f) as z:
                for k in z.files:
                    z[k]
        elif f.suffix == ".png":
            with Image.open(f) as im:
                im.verify()
    return report


def _earned(scene_file: Path, folder: Path) -> bool:
    """The exact check of the plan `folder` holds, against the scene it was planned for."""
    from factorgraph_planner.geometry.world import World
    from factorgraph_planner.robot.model import Robot
    from factorgraph_planner.scene import Scene

    scene = Scene.load(scene_file)
    robot = Robot.from_spec(scene.robot, scene.source)
    with np.load(folder / "trajectory.npz") as z:
        t, q = z["t"], z["q"]
    return World(scene, robot).check(t, q, start=np.asarray(scene.robot.start, float)).success


def _keeps_the_promises(case: Case, argv: list[str], res, started: float, seconds: float) -> list[str]:
    broken = []
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        broken.append(f"raised {type(res.exception).__name__}: {res.exception}")
    if res.exit_code not in case.codes:
        broken.append(f"exit {res.exit_code}, expected one of {sorted(case.codes)}: {res.output[-300:]}")
    if res.exit_code == 2:
        if seconds > REFUSAL_SECONDS:
            broken.append(f"refused after {seconds:.1f} s")
        if case.named and not any(n.lower() in res.output.lower() for n in case.named):
            broken.append(f"refusal names none of {case.named}: {res.output[-300:]}")
    outs = [Path(argv[i + 1]) for i, a in enumerate(argv[:-1]) if a in ("--out", "--save")]
    for out in outs:
        # the run's folder, or the folder of a file it wrote (not one it refused to write)
        if out.is_dir():
            folder = out
        elif out.is_file() and out.stat().st_mtime >= started:
            folder = out.parent
        else:
            continue
        try:
            report = _outputs_are_whole(folder)
        except Exception as exc:  # a corrupt file
            broken.append(f"corrupt output: {exc}")
            continue
        if report and report.get("success") is True:
            if res.exit_code != 0:
                broken.append(f"report says success with exit {res.exit_code}")
            elif argv[0] == "plan" and not _earned(Path(argv[1]), folder):
                broken.append("report says success, the exact check does not")
    return broken


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Workspace:
    root = tmp_path_factory.mktemp("hostile")
    (root / "toy").mkdir()
    scene = write_toy_scene(root / "toy")
    plan = root / "toy_plan"
    res = runner.invoke(app, ["plan", str(scene), "--out", str(plan)])
    assert res.exit_code == 0, res.output
    return Workspace(root, scene, yaml.safe_load(scene.read_text()), plan)


@pytest.mark.long(seconds=90)
def test_every_hostile_input_gets_a_clean_answer(workspace):
    assert len(CASES) >= 169
    failures, codes = [], {0: 0, 1: 0, 2: 0}
    for case in CASES:
        argv = case.argv(workspace)
        started, t0 = time.time(), time.perf_counter()
        res = runner.invoke(app, argv)
        seconds = time.perf_counter() - t0
        codes[res.exit_code] = codes.get(res.exit_code, 0) + 1
        failures += [f"{case.kind}: {b}" for b in _keeps_the_promises(case, argv, res, started, seconds)]
    print(f"{len(CASES)} hostile inputs, exits {codes}")
    assert not failures, "\n".join(failures)
    assert codes[2] >= 120  # most are refusals; the rest plan and keep the promises
