"""Evaluations of inverse planning: synthetic recovery of hidden weights, and weights learned
from the shared human reach data (each subject held out in turn). Metres, seconds."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from factorgraph_planner.learning.demonstrations import (
    FEATURE_WEIGHTS_ON,
    PHASES,
    rendition,
    scene_between,
)
from factorgraph_planner.learning.demos import load_demos
from factorgraph_planner.learning.imitation import align, hand_path, learn_reach_primitive, path_rms
from factorgraph_planner.learning.inverse import (
    DemonstratedPlan,
    LearnedWeights,
    learn_weights,
    stationary_point,
)
from factorgraph_planner.planning.problem import BEHAVIOUR_FEATURES, TrajectoryProblem
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.scene import BoxObstacle, Scene

# the hidden weights of the synthetic experiments (theta_gp = 1 fixes the scale)
TRUE_WEIGHTS = {
    "gp_prior": 1.0,
    "torso_velocity": 5.0,
    "hand_path": 20.0,
    "preferred_clearance": 50.0,
    "elbow_height": 10.0,
}



def synthetic_scenes(base: Scene, robot: Robot, n: int, seed: int) -> list[Scene]:
    """`n` variations of `base`: the target moved within +-3 cm (x, z) and +-5 cm (y), and
    a 4 cm cube 7 cm beside (-y) the midpoint between the start hand and the target, where
    the preferred clearance matters."""
    rng = np.random.default_rng(seed)
    hand0 = robot.frame_position(np.asarray(base.robot.start, float))
    out = []
    for i in range(n):
        target = np.asarray(base.target.position) + rng.uniform([-0.03, -0.05, -0.03], [0.03, 0.05, 0.03])
        box_at = 0.5 * (hand0 + target) + np.array([0.0, -0.07, 0.0]) + rng.uniform(-0.01, 0.01, 3)
        box = BoxObstacle(
            type="box", name="box", size=(0.04, 0.04, 0.04), position=tuple(np.round(box_at, 4).tolist())
        )
        out.append(
            base.model_copy(
                update={
                    "name": f"{base.name}_synthetic_{seed}_{i}",
                    "target": base.target.model_copy(
                        update={"position": tuple(np.round(target, 4).tolist())}
                    ),
                    "obstacles": [*base.obstacles, box],
                }
            )
        )
    return out


CONVERGED_TOL = 1e-6  # relative cost decrease at which test plans count as converged


def expert_plans(scenes: list[Scene], weights: dict[str, float], robot: Robot, spheres, polish: int = 30,
                 multi_start: bool = True):
    """(scene, problem, verified plan's support states refined toward stationarity, plan)
    for every scene whose plan under `weights` verifies: the cheapest verified plan of the
    planner's attempts (`multi_start`), or the first that verifies. polish = 0: converged
    by GTSAM's LM to CONVERGED_TOL instead of the dense stationary-point refinement."""
    out = []
    for sc in scenes:
        p = TrajectoryProblem.from_scene(sc, weights=weights, robot=robot, spheres=spheres)
        result = p.solve(all_attempts=multi_start)
        if not result.success:
            continue
        if polish:
            X, _ = stationary_point(p, result.support_states, iterations=polish)
        else:
            X, _, _ = p.optimize(result.support_states, relative_tolerance=CONVERGED_TOL)
        traj = p.dense(X)
        if p.world.check(traj.t, traj.q).success:
            out.append((sc, p, X, result))
        else:
            out.append((sc, p, result.support_states, result))
    return out


def learned_weights_for_planning(learned: LearnedWeights) -> dict[str, float]:
    """The learned weights as a scene's `weights` (every behaviour feature named)."""
    return {f: learned.weights.get(f, 0.0) for f in ("gp_prior", *BEHAVIOUR_FEATURES)}


@dataclass
class RecoveryRow:
    """One method: cosine to the true weights, hand-path RMS to the expert and cost ratio
    under the true weights on the test scenes, learning time."""

    method: str
    weights: dict
    cosine: float
    rms_m: list
    cost_ratios: list
    test_scenes: int
    test_verified: int
    learn_s: float
    excluded: dict
    undetermined: dict

    @property
    def rms_median_m(self) -> float:
        """Median hand-path RMS to the expert over the test scenes (m)."""
        return float(np.median(self.rms_m))

    @property
    def rms_max_m(self) -> float:
        """Worst hand-path RMS to the expert (m)."""
        return float(np.max(self.rms_m))

    @property
    def cost_ratio_max(self) -> float:
        """Worst cost ratio to the expert under the true weights."""
        return float(np.max(self.cost_ratios))

    def as_dict(self) -> dict:
        """JSON-ready dict, with the median and worst figures."""
        return asdict(self) | {
            "rms_median_m": self.rms_median_m,
            "rms_max_m": self.rms_max_m,
            "cost_ratio_max": self.cost_ratio_max,
        }


def synthetic_recovery(
    base: Scene,
    n_train: int = 10,
    n_test: int = 10,
    methods=("kkt", "maxent"),
    true_weights: dict | None = None,
    progress=None,
    multi_start: bool = True,
) -> list[RecoveryRow]:
    """Hidden weights -> expert plans on `n_train` scenes -> learned weights -> plans on
    `n_test` new scenes compared with the experts' there. With `multi_start` the expert's
    and the learned plans are both the cheapest verified plan (under their own weights)
    of the planner's attempts (`solve(all_attempts=True)`); without it the expert takes
    the first that verifies and the learned plans start from the expert's initialization."""
    true_weights = true_weights or TRUE_WEIGHTS
    say = progress or (lambda _m: None)
    robot = Robot.from_spec(base.robot, base.source)
    spheres = TrajectoryProblem.from_scene(base, robot=robot).spheres
    say("expert plans on the training scenes")
    train = expert_plans(synthetic_scenes(base, robot, n_train, seed=1), true_weights, robot, spheres,
                         multi_start=multi_start)
    say("expert plans on the test scenes")
    test = expert_plans(synthetic_scenes(base, robot, n_test, seed=2), true_weights, robot, spheres, polish=0,
                        multi_start=multi_start)
    demos = [DemonstratedPlan(p, X, sc.name) for sc, p, X, _ in train]
    rows = []
    v_true = np.array([true_weights[f] for f in true_weights])
    for method in methods:
        say(f"learning ({method})")
        learned = learn_weights(demos, method)
        v = np.array([learned.weights.get(f, 0.0) for f in true_weights])
        cosine = float(v @ v_true / (np.linalg.norm(v) * np.linalg.norm(v_true)))
        plan_w = learned_weights_for_planning(learned)
        rms, ratios, verified = [], [], 0
        for sc, p_true, X_expert, expert in test:
            say(f"{method}: planning {sc.name}")
            p = TrajectoryProblem.from_scene(sc, weights=plan_w, robot=robot, spheres=spheres)
            if multi_start:
                # the planner's own search, as for the expert: every attempt, the
                # cheapest verified plan under the learned weights
                res = p.solve(all_attempts=True)
            else:
                # from the expert's own initialization (the basin the expert ended in)
                X0 = dict(p.initial_candidates()).get(expert.report.initialization)
                res = p.solve(initial=X0) if X0 is not None else p.solve()
            # both converged (the plans stop at a relative decrease of 1e-3)
            X, _, _ = p.optimize(res.support_states, relative_tolerance=CONVERGED_TOL)
            traj = p.dense(X)
            verified += p.world.check(traj.t, traj.q).success
            rms.append(path_rms(hand_path(robot, traj), hand_path(robot, p_true.dense(X_expert))))
            ratios.append(p_true.total_cost(X) / p_true.total_cost(X_expert))
        rows.append(
            RecoveryRow(
                method,
                learned.weights,
                cosine,
                [float(v) for v in rms],
                [float(v) for v in ratios],
                len(test),
                verified,
                learned.seconds,
                learned.excluded,
                learned.undetermined,
            )
        )
    return rows


# --- real demonstrations --------------------------------------------------------------------
@dataclass
class RealRow:
    """One held-out subject at one height: RMS (m) of the plan to that subject's mean path
    with the default weights, with the default weights plus the demo prior (weight 1, the
    imitation issue's planner) and with the learned weights (demo prior weight included)."""

    height: str
    subject: str
    rms_default_m: float
    rms_demo_prior_m: float
    rms_learned_m: float
    success_default: bool
    success_learned: bool

    def as_dict(self) -> dict:
        """JSON-ready dict."""
        return asdict(self)


def learn_from_subjects(
    data_dir: Path, scenes_dir: Path, heights=("bottom", "middle", "top"), method: str = "kkt", progress=None
) -> tuple[list[RealRow], dict[str, dict]]:
    """For each subject: weights learned from the other subjects' mean paths (every height;
    the features include the demo prior fitted on those subjects' demonstrations), then
    plans on the held-out subject's mean start and target: default, default + demo prior,
    learned."""
    say = progress or (lambda _m: None)
    scenes = {h: Scene.load(scenes_dir / f"icub_heights_{h}.yaml") for h in heights}
    robot = Robot.from_spec(scenes[heights[0]].robot, scenes[heights[0]].source)
    demos = {h: load_demos(Path(data_dir) / "icub_reach_demos" / h) for h in heights}
    subjects = sorted({d.subject for h in heights for d in demos[h]})
    means = {
        (h, s): align([d for d in demos[h] if d.subject == s], PHASES).mean(axis=0)
        for h in heights
        for s in subjects
    }
    # each subject's scene (start and target moved to its mean path) and the robot's
    # rendition of its reaches are the same in every fold that trains on it: made once
    between = {key: scene_between(scenes[key[0]], robot, ref[0], ref[-1]) for key, ref in means.items()}
    renditions: dict[tuple[str, str], np.ndarray] = {}
    rows, learned_by_subject = [], {}
    for held in subjects:
        others = {h: [d for d in demos[h] if d.subject != held] for h in heights}
        train = []
        for h in heights:
            for s in subjects:
                if s == held:
                    continue
                sc = between[(h, s)]
                if (h, s) not in renditions:
                    renditions[(h, s)] = rendition(sc, robot, [d for d in demos[h] if d.subject == s])
                p = TrajectoryProblem.from_scene(sc, weights=FEATURE_WEIGHTS_ON, robot=robot)
                p.add_demo_prior(learn_reach_primitive(others[h]))
                train.append(DemonstratedPlan(p, renditions[(h, s)], f"{h}/{s}"))
        say(f"learning without {held} from {len(train)} mean paths")
        t0 = time.perf_counter()
        learned = learn_weights(train, method)
        learned_by_subject[held] = {
            "weights": learned.weights,
            "excluded": learned.excluded,
            "undetermined": learned.undetermined,
            "seconds": time.perf_counter() - t0,
        }
        plan_w = learned_weights_for_planning(learned)
        for h in heights:
            ref, sc = means[(h, held)], between[(h, held)]
            say(f"{h} / {held}: planning with default and learned weights")
            default = TrajectoryProblem.from_scene(sc, robot=robot).solve()
            with_prior = TrajectoryProblem.from_scene(sc, robot=robot)
            with_prior.add_demo_prior(learn_reach_primitive(others[h]))
            prior_plan = with_prior.solve()
            p = TrajectoryProblem.from_scene(sc, weights=plan_w, robot=robot)
            if learned.weights.get("demo_prior", 0.0) > 0:
                p.add_demo_prior(learn_reach_primitive(others[h]), weight=learned.weights["demo_prior"])
            learned_plan = p.solve()
            rows.append(
                RealRow(
                    h,
                    held,
                    path_rms(hand_path(robot, default), ref),
                    path_rms(hand_path(robot, prior_plan), ref),
                    path_rms(hand_path(robot, learned_plan), ref),
                    default.success,
                    learned_plan.success,
                )
            )
    return rows, learned_by_subject


