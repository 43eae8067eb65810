"""The package's layers: imports run from a stage to the stages below it, never up, and no
module imports itself back through others.

The order is the data flow's: the shared types (`errors`, `extras`, `outputs`, `paths`, `scene`,
`trajectory`), then `robot`, `geometry`, `perception`, `planning`, `learning`, `sim`,
`evaluation`, and `cli` with the package's `__init__` on top; `factors` (the factor library)
imports nothing of `factorgraph_planner`. Every import counts, also one inside a function: a lazy import
hides a cycle from Python, not from this test. `test_a_planted_cycle_is_found` and
`test_a_planted_upward_import_is_found` check that the checker itself fails when it should.
"""

from __future__ import annotations

import ast
from pathlib import Path

from factorgraph_planner.paths import REPO_ROOT

PACKAGE = "factorgraph_planner"
LAYERS = ("base", "robot", "geometry", "perception", "planning", "learning", "sim", "evaluation", "top")
BASE_MODULES = {"errors", "extras", "outputs", "paths", "scene", "trajectory"}
TOP_MODULES = {"cli", "entry", "__init__"}


def module_imports(root: Path, package: str) -> dict[str, set[str]]:
    """For each module of `package` under `root` (dotted name), the modules of the same
    package it imports anywhere in its body (a `from package.x import name` that names a
    submodule counts as that submodule)."""
    pkg_dir = root / package
    modules = {}
    for path in sorted(pkg_dir.rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        modules[".".join(parts)] = path
    out: dict[str, set[str]] = {}
    for name, path in modules.items():
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in modules else node.module
                           for a in node.names]
            else:
                continue
            for t in targets:
                if t == package or t.startswith(package + "."):
                    while t not in modules and "." in t:
                        t = t.rsplit(".", 1)[0]
                    if t in modules and t != name:
                        deps.add(t)
        out[name] = deps
    return out


def layer_of(module: str) -> tuple[int, str]:
    """(layer index, group) of a dotted module of the package: its stage and, for the
    stages, the subpackage (imports within a group are free)."""
    parts = module.split(".")[1:] or ["__init__"]
    head = parts[0] if len(parts) > 1 else parts[0]
    if len(parts) == 1:
        if head in BASE_MODULES:
            return 0, "base"
        if head in TOP_MODULES:
            return len(LAYERS) - 1, "top"
        raise AssertionError(f"{module}: a top-level module outside the layers; put it in a stage")
    if head == "__init__":
        return len(LAYERS) - 1, "top"
    if head not in LAYERS:
        raise AssertionError(f"{module}: subpackage {head!r} is not one of the layers {LAYERS}")
    return LAYERS.index(head), head


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """'a -> b' for each import of a module b in a later layer than a's, or in another
    subpackage of the same layer."""
    bad = []
    for a, deps in graph.items():
        la, ga = layer_of(a)
        for b in sorted(deps):
            lb, gb = layer_of(b)
            if lb > la or (lb == la and gb != ga and ga != "top"):
                bad.append(f"{a} -> {b}")
    return bad


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import cycles of `graph` (one path per strongly connected set of modules)."""
    index, low, stack, on, found = {}, {}, [], set(), []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_runs_against_the_layers():
    graph = module_imports(REPO_ROOT, PACKAGE)
    assert len(graph) > 30
    assert upward_imports(graph) == []


def test_no_import_cycles():
    assert cycles(module_imports(REPO_ROOT, PACKAGE)) == []


def test_factors_import_nothing_of_the_framework():
    for path in sorted((REPO_ROOT / "factors").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            assert not any(n.split(".")[0] == PACKAGE for n in names), path.name


def _plant(tmp_path: Path, files: dict[str, str]) -> dict[str, set[str]]:
    for rel, text in files.items():
        path = tmp_path / PACKAGE / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return module_imports(tmp_path, PACKAGE)


def test_a_planted_cycle_is_found(tmp_path):
    graph = _plant(tmp_path, {
        "__init__.py": "",
        "geometry/__init__.py": "",
        "geometry/world.py": "def f():\n    from factorgraph_planner.geometry import field\n",
        "geometry/field.py": "from factorgraph_planner.geometry.world import f\n",
    })
    assert cycles(graph) == [[f"{PACKAGE}.geometry.field", f"{PACKAGE}.geometry.world"]]
    assert upward_imports(graph) == []


def test_a_planted_upward_import_is_found(tmp_path):
    graph = _plant(tmp_path, {
        "__init__.py": "",
        "geometry/__init__.py": "",
        "perception/__init__.py": "",
        "perception/pipeline.py": "",
        "geometry/world.py": "def f():\n    from factorgraph_planner.perception.pipeline import g\n",
    })
    assert upward_imports(graph) == [f"{PACKAGE}.geometry.world -> {PACKAGE}.perception.pipeline"]
    assert cycles(graph) == []


def _modules_after(code: str) -> set[str]:
    """The heavy third-party packages loaded after running `code` in a fresh interpreter."""
    import subprocess
    import sys

    heavy = ("open3d", "matplotlib", "pybullet", "gtsam", "numba", "pinocchio", "trimesh",
             "scipy.spatial", "scipy.optimize")  # numba itself needs scipy.linalg (its BLAS)
    probe = f"{code}\nimport sys\nprint(' '.join(m for m in {heavy!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True,
                         cwd=REPO_ROOT)
    return set(out.stdout.split())


def test_importing_the_package_or_the_command_line_loads_no_heavy_library():
    # the package's names load on first use; `fgplan --help` needs typer and rich only
    assert _modules_after("import factorgraph_planner") == set()
    assert _modules_after("import factorgraph_planner.cli") == set()
    assert _modules_after("from factorgraph_planner import Scene") == set()


def test_the_command_line_loads_numpy_only_for_a_command_that_needs_it():
    # `fgplan --help` and the commands' argument parsing need typer and rich; numpy (a
    # third of the help's 0.3 s) loads with the first command that computes
    import subprocess
    import sys

    probe = ("import sys\nfrom typer.testing import CliRunner\nfrom factorgraph_planner.cli import app\n"
             "assert CliRunner().invoke(app, ['--help']).exit_code == 0\nprint('numpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True,
                         cwd=REPO_ROOT)
    assert out.stdout.split() == ["False"]


def test_planning_a_box_scene_loads_no_library_it_does_not_use():
    # trimesh and scipy only build what the cache keeps (the links' hulls, the body
    # spheres): the first run may fill the cache, the second plans from it
    plan = ("from factorgraph_planner import Scene, TrajectoryProblem\n"
            "from factorgraph_planner.paths import REPO_ROOT\n"
            "scene = Scene.load(REPO_ROOT / 'scenes' / 'icub_table_reach.yaml')\n"
            "plan = TrajectoryProblem.from_scene(scene, support_states=4).solve(max_attempts=1)\n"
            "assert plan.trajectory is not None")
    _modules_after(plan)
    loaded = _modules_after(plan)
    assert {"gtsam", "pinocchio", "numba"} <= loaded
    unneeded = {"open3d", "pybullet", "matplotlib", "trimesh", "scipy.spatial", "scipy.optimize"}
    assert not unneeded & loaded


def test_the_package_exports_what_it_says():
    # __all__, the lazy table and the modules agree (the names are written apart in each)
    import importlib

    import factorgraph_planner

    assert sorted(factorgraph_planner.__all__) == sorted(factorgraph_planner._WHERE)
    for name, module in factorgraph_planner._WHERE.items():
        assert getattr(factorgraph_planner, name) is getattr(importlib.import_module(module), name)
