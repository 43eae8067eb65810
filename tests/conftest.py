"""Shared fixtures: the seed scene, its robot, world and default problem (built once), and
the toy arm's scene for the factor and graph tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from factorgraph_planner.paths import REPO_ROOT, data_dir

SCENES = REPO_ROOT / "scenes"


def pytest_collection_modifyitems(config, items):
    """Tests marked `long(seconds=...)` run first, longest first, the others after them in
    their usual order: `make test`'s workers (pytest-xdist, one test at a time) then end
    about together instead of one of them starting a long test last."""

    def expected(item) -> float:
        mark = item.get_closest_marker("long")
        return mark.kwargs.get("seconds", 1.0) if mark else 0.0

    items.sort(key=lambda item: -expected(item))


@pytest.fixture(scope="session")
def seed_scene():
    from factorgraph_planner.scene import Scene

    return Scene.load(SCENES / "icub_table_reach.yaml")


@pytest.fixture(scope="session")
def robot(seed_scene):
    from factorgraph_planner.robot.model import Robot

    return Robot.from_spec(seed_scene.robot)


@pytest.fixture(scope="session")
def world(seed_scene, robot):
    from factorgraph_planner.geometry.world import World

    return World(seed_scene, robot)


@pytest.fixture(scope="session")
def seed_problem(seed_scene, robot, world):
    from factorgraph_planner.planning.problem import TrajectoryProblem

    return TrajectoryProblem.from_scene(seed_scene, robot=robot, world=world)


@pytest.fixture(scope="session")
def seed_plan(seed_problem):
    return seed_problem.solve()


@pytest.fixture(scope="session")
def cv_scene(seed_scene):
    """The seed scene with the constant-velocity prior (the default is the jerk prior): the
    replanner's mechanisms and its benchmark's constant-velocity figures are pinned on it."""
    return seed_scene.with_updates(prior="constant_velocity")


@pytest.fixture(scope="session")
def cv_problem(cv_scene, robot, world):
    from factorgraph_planner.planning.problem import TrajectoryProblem

    return TrajectoryProblem.from_scene(cv_scene, robot=robot, world=world.with_scene(cv_scene))


@pytest.fixture(scope="session")
def cv_plan(cv_problem):
    return cv_problem.solve()


@pytest.fixture(scope="session")
def toy_scene(tmp_path_factory):
    """The four-joint toy arm's scene (`tests/toy_robot.py`): a box on its straight path."""
    from factorgraph_planner.scene import Scene
    from tests.toy_robot import write_toy_scene

    return Scene.load(write_toy_scene(tmp_path_factory.mktemp("toy_arm")))


# the behaviour features of inverse planning switched on, so the factor tests cover them too
FEATURES = {"torso_velocity": 1.0, "hand_path": 1.0, "preferred_clearance": 1.0, "elbow_height": 1.0}


def four_state_problem(scene, **kw):
    """The factor and Jacobian tests' problem of `scene`: four support states, four
    interpolated points per interval, every behaviour feature on (`kw` to from_scene)."""
    from factorgraph_planner.planning.problem import TrajectoryProblem

    return TrajectoryProblem.from_scene(scene, support_states=4, interp_per_interval=4, weights=FEATURES,
                                        **kw)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def shared_data(sub: str) -> Path:
    """A folder of the shared datasets, or skip with the reason."""
    path = data_dir() / sub
    if not path.exists():
        pytest.skip(f"dataset {sub} not found under {data_dir()} (set FGP_DATA_DIR)")
    return path
