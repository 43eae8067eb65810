"""Properties (hypothesis): a mutated scene is either loaded (and its World built) or refused
with the project's input error, naming a field; a mutated `fgplan react --event` text and
mutated `fgplan plan` options are used or refused by name; never another exception."""

from __future__ import annotations

import copy
import math

import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.geometry.world import World
from factorgraph_planner.scene import Scene
from tests.conftest import SCENES

SEEDS = ("icub_table_reach.yaml", "icub_board_reach.yaml")
RAW = {name: yaml.safe_load((SCENES / name).read_text()) for name in SEEDS}

weird = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e308, -1e-308, 10**12, math.nan, math.inf, -math.inf]),
    st.integers(min_value=-(10**6), max_value=10**6),
    st.text(max_size=12),
    st.none(),
    st.booleans(),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=7),
    st.dictionaries(st.text(max_size=6), st.integers(), max_size=3),
)


def _paths(node, prefix=()):
    """Every path (keys and indices) to a node of the raw scene."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


PATHS = {name: [p for p in _paths(raw) if p] for name, raw in RAW.items()}


@st.composite
def mutated_scenes(draw):
    """A seed scene with one node replaced by a weird value, or deleted."""
    name = draw(st.sampled_from(SEEDS))
    raw = copy.deepcopy(RAW[name])
    path = draw(st.sampled_from(PATHS[name]))
    parent = raw
    for key in path[:-1]:
        parent = parent[key]
    if draw(st.booleans()) and isinstance(parent, dict):
        del parent[path[-1]]
    else:
        parent[path[-1]] = draw(weird)
    return name, path, raw


@pytest.fixture(scope="module")
def seed_worlds(robot):
    """The seed scenes' robot (the same spec in both): mutations of other sections are built
    into a World with it."""
    return {name: Scene.from_dict(raw, source=SCENES / name) for name, raw in RAW.items()}


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=mutated_scenes())
def test_a_mutated_scene_loads_or_is_refused_by_name(case, robot, seed_worlds):
    name, path, raw = case
    try:
        scene = Scene.from_dict(raw, source=SCENES / name)
    except PlannerInputError as exc:
        assert exc.field or exc.file, exc  # the message says where
        return
    if scene.robot != seed_worlds[name].robot:
        return  # a changed robot section: its model is loaded by `Robot.from_spec` (test_robot)
    try:
        World(scene, robot)
    except PlannerInputError as exc:
        assert exc.field or exc.file, exc


numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-(10**9), 10**9)).map(str)
vectors = st.lists(numbers, min_size=0, max_size=4).map(lambda v: "[" + ",".join(v) + "]")
event_texts = st.one_of(
    st.text(max_size=40),
    st.builds(lambda t, kind, p, rest: f"t={t}: {kind} {p} {rest}", numbers,
              st.sampled_from(["box", "sphere", "target", "cone", ""]), vectors,
              st.one_of(st.just(""), vectors.map(lambda v: f"size {v}"), numbers.map(lambda r: f"radius {r}"),
                        st.text(max_size=10))),
)


@settings(max_examples=300, deadline=None)
@given(text=event_texts)
def test_an_event_on_the_command_line_is_read_or_refused_by_name(text):
    """`fgplan react --event TEXT`'s parser: an event, or the input error naming --event."""
    from factorgraph_planner.scene import EventSpec
    from factorgraph_planner.sim.react import parse_event

    try:
        event = parse_event(text, 0)
    except PlannerInputError as exc:
        assert exc.field == "--event 1", exc
        return
    assert isinstance(event, EventSpec) and math.isfinite(event.t)


option_values = st.one_of(
    st.integers(-5, 40).map(str),
    st.sampled_from(["nan", "inf", "-inf", "1e9", "100001", "1001", "abc", "", "0x10", "1.5", "[1]",
                     "[red]x[/red]"]),
    st.text(max_size=8),
)
plan_options = st.lists(
    st.one_of(
        st.tuples(st.sampled_from(["--steps", "--support-states", "--demo-weight", "--optimizer"]),
                  option_values),
        st.tuples(st.sampled_from(["--optimizer"]), st.sampled_from(["lm", "dogleg", "gn", "adam"])),
        st.tuples(st.sampled_from(["--no-obstacles", "--bogus-flag"])),
    ),
    max_size=3,
)


@pytest.mark.long(seconds=45)
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(options=plan_options)
# found by CI: the jerk prior over 29 short intervals, which GTSAM's Cholesky called indeterminate
@example(options=[("--support-states", "29"), ("--optimizer", "dogleg")])
@example(options=[("--support-states", "40"), ("--optimizer", "gn")])
def test_fgplan_plan_options_are_used_or_refused_by_name(toy_scene, tmp_path_factory, options):
    """`fgplan plan` on the toy arm with mutated options: a plan (exit 0 or 1), or exit 2 with
    one line naming the option or field; never another exception (the runner's exit 1 for
    an uncaught one) nor exit 3."""
    from typer.testing import CliRunner

    from factorgraph_planner.cli import app

    args = ["plan", str(toy_scene.source), "--out", str(tmp_path_factory.mktemp("plan"))]
    for option in options:
        args += list(option)
    res = CliRunner().invoke(app, args)
    assert res.exception is None or isinstance(res.exception, SystemExit), (args, res.exception)
    assert res.exit_code in (0, 1, 2), (args, res.output)
    if res.exit_code == 2:
        named = [o[0] for o in options] + ["planning.", "Usage", "option"]
        assert any(n in res.output for n in named), (args, res.output)
