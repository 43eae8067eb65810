"""The learned grasp scorer: candidates' features, trials with the hand alone in PyBullet,
the trials as Ray tasks, the k-nearest-neighbour regression and its model file."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from factorgraph_planner.cli import app
from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.learning.grasp_scorer import SHIPPED_MODEL, GraspScorer, fit_scorer, held_out_auc
from factorgraph_planner.planning.grasp import grasp_candidates, plan_grasp
from factorgraph_planner.planning.grasp_features import FEATURE_NAMES, candidate_features
from factorgraph_planner.scene import Scene

from .conftest import SCENES

runner = CliRunner()
CAN_SCENE = SCENES / "icub_grasp_can.yaml"


def _with_object(obj: dict, *others: dict) -> Scene:
    raw = yaml.safe_load(CAN_SCENE.read_text())
    raw["obstacles"] = [raw["obstacles"][0], {"name": "can", "mass": 0.1, **obj}, *others]
    return Scene.from_dict(raw, source=CAN_SCENE)


def test_features_describe_the_grasp_and_its_neighbours():
    scene = Scene.load(CAN_SCENE)
    values = candidate_features(scene, grasp_candidates(scene)[0])
    f = dict(zip(FEATURE_NAMES, values, strict=True))
    assert f["width_m"] == pytest.approx(0.06) and f["cylinder"] == 1.0 and f["roll_fixed"] == 0.0
    assert f["tilt_rad"] == pytest.approx(0.0)
    assert f["neighbour_m"] == pytest.approx(0.2)  # alone: the cap
    assert f["height_on_object"] == pytest.approx((0.10 - 0.024) / 0.10)
    can = {"type": "cylinder", "radius": 0.03, "length": 0.10, "position": [-0.35, -0.12, 0.14]}
    near = _with_object(can,
                        {"name": "cup", "type": "sphere", "radius": 0.03, "position": [-0.35, -0.02, 0.12],
                         "mass": 0.1})
    g = grasp_candidates(near)[0]
    assert candidate_features(near, g)[FEATURE_NAMES.index("neighbour_m")] == pytest.approx(0.07)
    box = _with_object({"type": "box", "size": [0.04, 0.10, 0.10], "position": [-0.35, -0.12, 0.14]})
    rolled = [g for g in grasp_candidates(box) if g.closing is not None and g.score > 0]
    for g in rolled:
        f = candidate_features(box, g)
        assert f[FEATURE_NAMES.index("alignment")] == pytest.approx(1.0)  # across the faces
        assert f[FEATURE_NAMES.index("other_side_m")] == pytest.approx(0.10)


@pytest.mark.long(seconds=8)
def test_a_trial_holds_the_can_and_drops_a_ball_too_big_for_the_hand():
    from factorgraph_planner.sim.grasp_trials import HandTrials

    big = _with_object({"type": "sphere", "radius": 0.055, "position": [-0.35, -0.12, 0.146]})
    with HandTrials() as trials:
        can = Scene.load(CAN_SCENE)
        held = trials.run(can, grasp_candidates(can)[0])
        dropped = trials.run(big, grasp_candidates(big)[0])
    assert held.held and held.lift_m > 0.08 and held.touching
    assert not dropped.held and dropped.lift_m < 0.05


@pytest.mark.long(seconds=45)
def test_trials_run_as_ray_tasks_and_fit_a_scorer_that_round_trips(tmp_path):
    from factorgraph_planner.evaluation.grasp_training import run_trials, train_scorer, trial_jobs

    jobs = trial_jobs(6, seed=7)
    assert len(jobs) == 6 and all(s.target.object == "object" for _, s, _ in jobs)
    scorer, figures = train_scorer(12, workers=2, seed=7, command="test")
    assert figures["trials"] == 12 and 0 <= figures["held"] <= 12 and figures["trials_per_s"] > 0
    assert scorer.meta["command"] == "test" and scorer.meta["seed"] == 7
    # the same jobs give the same outcomes (PyBullet is deterministic)
    again, _ = run_trials(trial_jobs(12, seed=7)[:4], workers=1)
    first, _ = run_trials(trial_jobs(12, seed=7)[:4], workers=2)
    assert np.array_equal(again, first)
    path = scorer.save(tmp_path / "m.npz")
    back = GraspScorer.load(path)
    X = np.stack([candidate_features(s, g) for _, s, g in trial_jobs(12, seed=7)])
    assert np.allclose(back.probability(X), scorer.probability(X))


@pytest.mark.long(seconds=320)
def test_a_few_hundred_trials_fit_a_scorer_that_ranks_held_out_scenes_better_than_chance():
    # the offline training's small case (the issue: a few hundred trials in make test):
    # 240 trials on 20 scenes, a cylinder, a box and a sphere in turn, on Ray's two workers;
    # fit on the first 16 scenes, the area under the ROC curve on the last 4
    from factorgraph_planner.evaluation.grasp_training import train_scorer

    scorer, figures = train_scorer(240, workers=2, seed=20261230, command="test")
    assert figures["trials"] == 240 and figures["scenes"] == 20 and figures["held_out_trials"] == 48
    assert 0 < figures["held"] < 240  # both outcomes occur
    assert figures["held_out_auc"] > 0.6, figures  # clearly better than chance (0.79 measured)


def test_the_training_trials_cover_every_kind_of_object_with_a_few_candidates_each():
    from collections import Counter

    from factorgraph_planner.evaluation.grasp_training import CANDIDATES_PER_SCENE, trial_jobs

    jobs = trial_jobs(150, seed=5)
    kinds = {i: next(o.type for o in s.obstacles if o.name == s.target.object) for i, s, _ in jobs}
    assert set(kinds.values()) == {"cylinder", "box", "sphere"}  # not the first kind only
    per_scene = Counter(i for i, _, _ in jobs)
    assert max(per_scene.values()) <= CANDIDATES_PER_SCENE and len(per_scene) >= 150 // CANDIDATES_PER_SCENE


def test_the_regression_learns_a_width_limit_and_its_auc_is_measured():
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 1, (400, len(FEATURE_NAMES)))
    held = (X[:, 0] < 0.6).astype(float)  # wider than 0.6 (in this toy unit) falls
    scorer = fit_scorer(X[:300], held[:300])
    assert held_out_auc(scorer, X[300:], held[300:]) > 0.9
    assert scorer.meta["trials"] == 300 and scorer.meta["fit_time_s"] >= 0
    assert held_out_auc(scorer, X[:5], np.ones(5)) is None  # one outcome only: no AUC


def test_a_bad_model_file_is_refused_naming_it(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_text("not a pickle")
    with pytest.raises(PlannerInputError, match="not a grasp scorer model") as err:
        GraspScorer.load(bad)
    assert str(bad) in str(err.value)
    with pytest.raises(PlannerInputError, match="no grasp scorer model"):
        GraspScorer.load(tmp_path / "missing.npz")
    res = runner.invoke(app, ["grasp", str(CAN_SCENE), "--scorer", "best", "--out", str(tmp_path / "g")])
    assert res.exit_code == 2 and "--scorer" in res.output


def test_the_shipped_scorer_says_how_it_was_made_and_ranks_the_can():
    scorer = GraspScorer.load()
    assert SHIPPED_MODEL.is_file() and scorer.meta["trials"] >= 1000
    assert "grasp-train" in scorer.meta["command"]
    assert scorer.meta["held_out_auc"] is not None
    scene = Scene.load(CAN_SCENE)
    ranked = scorer.rank(scene, grasp_candidates(scene))
    assert [g.score for g in ranked] == sorted((g.score for g in ranked), reverse=True)
    assert ranked[0].score > 0.5
    plan = plan_grasp(scene, scorer=scorer)
    assert plan.grasp is not None and plan.result.success


def test_a_grasp_reach_imitates_demonstrations():
    from factorgraph_planner.learning.demos import load_demos
    from factorgraph_planner.learning.imitation import learn_reach_primitive

    from .conftest import shared_data

    primitive = learn_reach_primitive(load_demos(shared_data("icub_reach_demos") / "top"))
    scene = Scene.load(CAN_SCENE)
    plan = plan_grasp(scene, primitive=primitive)
    assert plan.grasp is not None and plan.result.success, plan.reason()
    assert plan.result.report.cost_by_family["demo_prior"] > 0
    assert plan.result.report.initialization == "demo prior mean"


def _visible(shape: str, rng: np.random.Generator, n: int = 600) -> np.ndarray:
    """Points of a shape standing on a table at z = 0.09, as a camera in front (-x) and
    above sees them: the top and the sides facing -x, with 2 mm noise."""
    top_z = 0.09 + 0.10
    if shape == "sphere":
        d = rng.normal(size=(n, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        d = d[(d[:, 0] < 0.2) & (d[:, 2] > -0.5)]
        p = np.array([-0.35, -0.1, 0.09 + 0.03]) + 0.03 * d
    elif shape == "cylinder":
        a = rng.uniform(np.pi / 2, 3 * np.pi / 2, n // 2)
        side = np.column_stack([0.025 * np.cos(a), 0.025 * np.sin(a), rng.uniform(0.09, top_z, n // 2)])
        r, b = 0.025 * np.sqrt(rng.uniform(0, 1, n // 2)), rng.uniform(0, 2 * np.pi, n // 2)
        top = np.column_stack([r * np.cos(b), r * np.sin(b), np.full(n // 2, top_z)])
        p = np.vstack([side, top]) + [-0.35, -0.1, 0.0]
    else:  # a box 4 x 8 cm turned 0.4 rad about z
        u = rng.uniform(-1, 1, (n, 2)) * [0.02, 0.04]
        top = np.column_stack([u, np.full(n, top_z)])
        front = np.column_stack([np.full(n // 2, -0.02), rng.uniform(-0.04, 0.04, n // 2),
                                 rng.uniform(0.09, top_z, n // 2)])
        c, s = np.cos(0.4), np.sin(0.4)
        local = np.vstack([top, front])
        p = np.column_stack([c * local[:, 0] - s * local[:, 1], s * local[:, 0] + c * local[:, 1],
                             local[:, 2]])
        p += [-0.35, -0.1, 0.0]
    return p + rng.normal(0, 0.002, p.shape)


@pytest.mark.parametrize("shape", ["sphere", "cylinder", "box"])
def test_a_primitive_fitted_to_an_objects_visible_points(shape):
    from factorgraph_planner.perception.object_fit import fit_primitive

    fitted = fit_primitive(_visible(shape, np.random.default_rng(1)), np.array([0, 0, 1.0, -0.09]), "can")
    assert fitted["type"] == shape and fitted["name"] == "can"
    if shape == "sphere":
        assert fitted["radius"] == pytest.approx(0.03, abs=0.003)
    elif shape == "cylinder":
        assert fitted["radius"] == pytest.approx(0.025, abs=0.003)
        assert fitted["length"] == pytest.approx(0.10, abs=0.005)
    else:
        assert np.allclose(fitted["size"][:2], [0.04, 0.08], atol=0.005)
        assert fitted["rpy"][2] == pytest.approx(0.4, abs=0.05)
    assert np.allclose(fitted["position"][:2], [-0.35, -0.1], atol=0.005)


@pytest.mark.long(seconds=5)
def test_the_depth_camera_sees_the_can_as_a_cylinder():
    from factorgraph_planner.sim.grasp_perception import perceived_object_scene

    seen, report, points = perceived_object_scene(Scene.load(CAN_SCENE))
    can = next(o for o in seen.obstacles if o.name == "can")
    assert can.type == "cylinder" and can.radius == pytest.approx(0.03, abs=0.003) and can.mass == 0.1
    assert report["centre_error_m"] < 0.01 and len(points) > 100
    assert [g.score > 0 for g in grasp_candidates(seen)].count(True) >= 5
