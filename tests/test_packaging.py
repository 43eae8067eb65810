"""The package as a user installs it: the wheel built from this checkout, installed in a
fresh venv outside it, first with the core only (plans a packaged scene; the commands
that need an extra name it and exit 2), then with [all] (`fgplan demo`). And, in this
environment, packaged scenes by name and the missing-extra message."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest
from typer.testing import CliRunner

from factorgraph_planner import extras
from factorgraph_planner.cli import app
from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.paths import REPO_ROOT, SCENES_DIR, packaged_scenes, scene_path

runner = CliRunner()


def test_packaged_scenes_resolve_by_name(tmp_path):
    assert "icub_table_reach" in packaged_scenes()
    assert scene_path("icub_table_reach") == SCENES_DIR / "icub_table_reach.yaml"
    assert scene_path("icub_table_reach.yaml") == SCENES_DIR / "icub_table_reach.yaml"
    here = tmp_path / "mine.yaml"
    here.write_text("name: mine\n")
    assert scene_path(here) == here  # a file that exists is itself
    with pytest.raises(PlannerInputError, match="packaged: .*icub_table_reach"):
        scene_path("no_such_scene")
    with pytest.raises(PlannerInputError, match="no such scene file"):
        scene_path(tmp_path / "sub" / "icub_table_reach.yaml")  # a path is never a name


def test_a_missing_extra_is_named(monkeypatch, tmp_path):
    """With pybullet reported absent, `fgplan simulate` exits 2 naming the [sim] extra and
    writes nothing; `load` of an absent module raises the same error."""
    real = extras.find_spec
    monkeypatch.setattr(extras, "find_spec", lambda m: None if m == "pybullet" else real(m))
    res = runner.invoke(app, ["simulate", "icub_table_reach", "--trajectory", str(tmp_path / "t.npz"),
                              "--out", str(tmp_path / "sim")])
    assert res.exit_code == 2, res.output
    assert "[sim] extra" in res.output and "pip install 'factorgraph-planner[sim]'" in res.output
    assert not (tmp_path / "sim").exists()
    with pytest.raises(extras.MissingExtraError, match=r"needs the \[perception\] extra"):
        extras.load("perception", "no_such_module_of_open3d", "a test")


def _run(args: list, cwd: Path, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([str(a) for a in args], cwd=cwd, capture_output=True, text=True, timeout=900, **kw)


@pytest.fixture
def fresh_venv(tmp_path):
    """A new virtual environment under tmp_path, removed when the test ends: with [all] installed it
    holds 2.5 GB, and pytest keeps the temporary folders of its last runs."""
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    yield env_dir
    shutil.rmtree(env_dir, ignore_errors=True)


@pytest.mark.long(seconds=140)
def test_wheel_in_a_fresh_venv(tmp_path, fresh_venv):
    # built from a copy of the sources: setuptools writes build/ beside what it builds
    src = tmp_path / "src"
    shutil.copytree(REPO_ROOT, src, symlinks=True, ignore=shutil.ignore_patterns(
        ".git", ".venv", "out", "build", "*.egg-info", "__pycache__", ".pytest_cache", ".benchmarks"))
    dist = tmp_path / "dist"
    built = _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", dist, src], tmp_path)
    assert built.returncode == 0, built.stderr
    (wheel,) = dist.glob("factorgraph_planner-*.whl")
    env_dir = fresh_venv
    pip, fgplan = env_dir / "bin" / "pip", env_dir / "bin" / "fgplan"
    core = _run([pip, "install", "-q", wheel], tmp_path)
    assert core.returncode == 0, core.stderr
    work = tmp_path / "elsewhere"  # outside the checkout: nothing of it on the path
    work.mkdir()

    planned = _run([fgplan, "plan", "icub_table_reach", "--out", "plan"], work)
    assert planned.returncode == 0, planned.stderr
    report = json.loads((work / "plan" / "report.json").read_text())
    assert report["success"] and set(report["files"]) == {"trajectory"}
    assert "[viz] extra" in planned.stderr  # the figures it skipped, said why
    assert planned.stdout == ""

    sim = _run([fgplan, "simulate", "icub_table_reach", "--trajectory", "plan/trajectory.npz"], work)
    assert sim.returncode == 2 and "[sim] extra" in sim.stderr, sim.stderr
    imported = _run([env_dir / "bin" / "python", "-c", "import factorgraph_planner.sim.simulation"], work)
    assert imported.returncode == 1 and "MissingExtraError" in imported.stderr
    assert "pip install 'factorgraph-planner[sim]'" in imported.stderr

    panda = _run([fgplan, "plan", "panda_table_reach", "--out", "panda"], work)
    assert panda.returncode == 2 and "[robots] extra" in panda.stderr, panda.stderr

    full = _run([pip, "install", "-q", f"{wheel}[all]"], tmp_path)
    assert full.returncode == 0, full.stderr
    demo = _run([fgplan, "demo", "--out", "demo"], work)
    assert demo.returncode == 0, demo.stderr[-2000:]
    sim_report = json.loads((work / "demo" / "sim_report.json").read_text())
    assert sim_report["success"] and (work / "demo" / "overlay.png").stat().st_size > 10_000
    assert (work / "demo" / "plan.viser").stat().st_size > 10_000  # the viewer's recording
    panda = _run([fgplan, "plan", "panda_table_reach", "--out", "panda", "--simulate"], work)
    assert panda.returncode == 0, panda.stderr[-2000:]


def test_figures_need_matplotlib_not_the_viewer(monkeypatch, toy_scene, tmp_path):
    """Without viser (the viewer's part of [viz]) `fgplan plan` still draws its figures; without
    matplotlib it writes none and says which extra to install."""
    real = extras.find_spec
    for absent, drawn in (("viser", True), ("matplotlib", False)):
        monkeypatch.setattr(extras, "find_spec", lambda m, absent=absent: None if m == absent else real(m))
        out = tmp_path / absent
        res = runner.invoke(app, ["plan", str(toy_scene.source), "--out", str(out)])
        assert res.exit_code == 0, res.output
        assert (out / "limits.png").is_file() == drawn and ("[viz] extra" in res.output) != drawn
