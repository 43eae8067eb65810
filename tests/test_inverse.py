"""Inverse planning: the weights behind plans (synthetic) and behind people's reaches (real)."""

from __future__ import annotations

import numpy as np
import pytest

from factorgraph_planner.evaluation.inverse import (
    TRUE_WEIGHTS,
    learn_from_subjects,
    synthetic_recovery,
    synthetic_scenes,
)
from factorgraph_planner.learning.inverse import DemonstratedPlan, dense_jacobian, learn_weights
from factorgraph_planner.planning.problem import TrajectoryProblem
from factorgraph_planner.scene import BoxObstacle, Scene
from tests.conftest import SCENES, shared_data


@pytest.fixture(scope="module")
def middle():
    return Scene.load(SCENES / "icub_heights_middle.yaml")


@pytest.fixture(scope="module")
def middle_problem(middle):
    return TrajectoryProblem.from_scene(middle, weights=TRUE_WEIGHTS)


def test_dense_jacobian_gives_each_familys_gradient(middle_problem):
    p = middle_problem
    X = p.straight_line(p.goal_configuration()[0])
    for fam in p.families:
        r, J = dense_jacobian(fam, X)
        assert np.allclose((J.T @ r).reshape(X.shape), fam.gradient(X), atol=1e-9), fam.name


@pytest.mark.long(seconds=35)
def test_synthetic_recovery_of_hidden_weights(middle):
    """Hidden weights -> expert plans on 10 scenes -> learned weights -> plans on 5 new
    scenes, as close to the experts' as the bars ask. `make bench` runs the same on 10 new
    scenes (`tests/test_bench_inverse.py`: the figures in BENCHMARKS.md)."""
    rows = {r.method: r for r in synthetic_recovery(middle, n_train=10, n_test=5)}
    for method, row in rows.items():
        print(method, row.as_dict())
    kkt, maxent = rows["kkt"], rows["maxent"]
    assert kkt.cosine >= 0.95 and maxent.cosine >= 0.95
    # experts and learned plans alike: the planner's cheapest verified plan of its four
    # attempts; both methods' plans within 1 cm RMS of the expert's and 5 % of its cost
    for row in (kkt, maxent):
        assert row.test_verified == row.test_scenes == 5
        assert all(r <= 0.01 for r in row.rms_m) and all(c <= 1.05 for c in row.cost_ratios), row.method


def test_a_demonstration_through_an_obstacle_is_left_out_and_one_is_enough(middle, middle_problem):
    robot, spheres = middle_problem.robot, middle_problem.spheres
    scenes = synthetic_scenes(middle, robot, 2, seed=5)
    good = TrajectoryProblem.from_scene(scenes[0], weights=TRUE_WEIGHTS, robot=robot, spheres=spheres)
    X_good = good.solve().support_states
    # the second: a plan made without the box, checked in the scene that has it
    sc = scenes[1]
    free = TrajectoryProblem.from_scene(
        sc.without_obstacles(), weights=TRUE_WEIGHTS, robot=robot, spheres=spheres
    )
    X_free = free.solve().support_states
    # a 2.5 cm cube where the plan's hand is halfway (in distance) to the target
    q = free.dense(X_free).q
    hands = np.array([robot.frame_position(qi) for qi in q])
    halfway = np.linalg.norm(hands - hands[0], axis=1) >= 0.5 * np.linalg.norm(hands[-1] - hands[0])
    hand = hands[int(np.argmax(halfway))]
    cube = BoxObstacle(type="box", name="box", size=(0.025,) * 3, position=tuple(hand.tolist()))
    blocked = sc.model_copy(update={"obstacles": [cube]})
    bad = TrajectoryProblem.from_scene(blocked, weights=TRUE_WEIGHTS, robot=robot, spheres=spheres)
    learned = learn_weights(
        [DemonstratedPlan(good, X_good, "good"), DemonstratedPlan(bad, X_free, "through the box")]
    )
    assert learned.used == ["good"]
    assert "through the box" in learned.excluded and "box" in learned.excluded["through the box"]
    assert all(v >= 0 for v in learned.weights.values()) and learned.weights["gp_prior"] == 1.0
    with pytest.raises(ValueError, match="every demonstration violates"):
        learn_weights([DemonstratedPlan(bad, X_free, "through the box")])


def test_a_feature_the_data_cannot_determine_is_reported(middle, middle_problem):
    # no obstacle anywhere near: the preferred clearance never acts on the demonstration
    far = middle.model_copy(
        update={
            "obstacles": [
                BoxObstacle(type="box", name="far", size=(0.05, 0.05, 0.05), position=(-0.3, 0.45, 0.4))
            ]
        }
    )
    p = TrajectoryProblem.from_scene(
        far, weights=TRUE_WEIGHTS, robot=middle_problem.robot, spheres=middle_problem.spheres
    )
    learned = learn_weights([DemonstratedPlan(p, p.solve().support_states, "far")])
    assert "preferred_clearance" in learned.undetermined
    assert "inactive" in learned.undetermined["preferred_clearance"]


@pytest.mark.long(seconds=20)
def test_weights_learned_from_two_subjects_plan_closer_to_the_third():
    data = shared_data("icub_reach_demos").parent
    rows, learned = learn_from_subjects(data, SCENES)
    for r in rows:
        print(r.as_dict())
    for subject, info in learned.items():
        print("without", subject, {k: round(v, 3) for k, v in info["weights"].items()})
    assert len(rows) == 9 and len(learned) == 3
    default = np.array([r.rms_default_m for r in rows])
    fitted = np.array([r.rms_learned_m for r in rows])
    assert all(r.success_learned for r in rows)
    assert fitted.mean() < default.mean()
    # each subject held out in turn: closer on average over that subject's three heights
    for subject in sorted({r.subject for r in rows}):
        mine = [r for r in rows if r.subject == subject]
        assert np.mean([r.rms_learned_m for r in mine]) < np.mean([r.rms_default_m for r in mine]), subject
