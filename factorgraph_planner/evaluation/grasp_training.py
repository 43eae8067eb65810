"""Training the grasp scorer by trials in simulation (`fgplan grasp-train`).

Random object scenes in the grasp issue's ranges (`evaluation.grasp_scenes`'s generator,
from `TRAIN_SEED`, not the benchmark's seeds; alone or among 2-4 others in turn), every
candidate of each (`planning.grasp.grasp_candidates`, those the analytic baseline scores
zero included: how wide a grasp still holds is the scorer's to learn) tried in PyBullet
with the hand alone (`sim.grasp_trials`): independent jobs, run with Ray in chunks (local
by default with `workers` processes, or on the cluster at `address`). The trials are split
in a fitting and a held-out part (the last `HELD_OUT` of the scenes), the scorer fit on the
first (`learning.grasp_scorer.fit_scorer`) and its area under the ROC curve measured on the
second.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.evaluation.grasp_scenes import _scenes
from factorgraph_planner.extras import load
from factorgraph_planner.learning.grasp_scorer import GraspScorer, fit_scorer, held_out_auc
from factorgraph_planner.planning.grasp import GraspCandidate, grasp_candidates
from factorgraph_planner.planning.grasp_features import candidate_features
from factorgraph_planner.scene import Scene

TRAIN_SEED = 20261226
HELD_OUT = 0.2  # the share of the scenes whose trials measure the AUC
CANDIDATES_PER_SCENE = 12  # trials per training scene (`trial_jobs`)
CHUNK = 8  # trials per Ray task (one PyBullet client each), fewer when a set is small


def trial_jobs(trials: int, seed: int = TRAIN_SEED) -> list[tuple[int, Scene, GraspCandidate]]:
    """At least `trials` jobs (scene index, scene, candidate): scenes made in turn alone and
    among 2-4 others, the object a cylinder, a box and a sphere in turn, each with
    `CANDIDATES_PER_SCENE` of its candidates drawn at random (all when it has fewer), until
    there are enough (the last scene's cut to the count): a round object has about 130
    candidates, so many scenes each with a few, not a few scenes with all."""
    if trials < 1:
        raise PlannerInputError(f"at least one trial, got {trials}", field="--trials")
    rng = np.random.default_rng(seed)
    jobs: list[tuple[int, Scene, GraspCandidate]] = []
    i = 0
    while len(jobs) < trials:
        others = (0, 0) if i % 2 == 0 else (2, 4)
        scene = _scenes(1, int(rng.integers(2**31)), others, f"train_{i:04d}", first=i)[0]
        every = grasp_candidates(scene)
        keep = np.sort(rng.choice(len(every), min(CANDIDATES_PER_SCENE, len(every)), replace=False))
        jobs += [(i, scene, every[k]) for k in keep]
        i += 1
    return jobs[:trials]


def _run_chunk(items: list[tuple[Scene, GraspCandidate]]) -> list[tuple[bool, float]]:
    """One Ray task: the chunk's trials in one PyBullet client, (held, rise in m) each."""
    from factorgraph_planner.sim.grasp_trials import HandTrials

    with HandTrials() as trials:
        return [(o.held, o.lift_m) for o in (trials.run(s, g) for s, g in items)]


def run_trials(jobs: list[tuple[int, Scene, GraspCandidate]], workers: int = 2, address: str | None = None,
               progress: Callable[[int, int], None] | None = None) -> tuple[np.ndarray, float]:
    """The jobs' outcomes (N,) (1 held, 0 not) and the wall time (s), the trials run as Ray
    tasks of `CHUNK` each: a local Ray with `workers` CPUs, or the cluster at `address`."""
    ray = load("grasp", "ray", "grasp trials with Ray")
    if workers < 1:
        raise PlannerInputError(f"at least one worker, got {workers}", field="--workers")
    t0 = time.perf_counter()
    started = ray.is_initialized()
    if not started:
        ray.init(address=address, num_cpus=None if address else workers, include_dashboard=False,
                 log_to_driver=False, logging_level="ERROR", configure_logging=False)
    try:
        task = ray.remote(num_cpus=1)(_run_chunk)
        size = max(1, min(CHUNK, -(-len(jobs) // (2 * workers))))  # every worker busy on a small set
        chunks = [jobs[k:k + size] for k in range(0, len(jobs), size)]
        pending = {task.remote([(s, g) for _, s, g in c]): k for k, c in enumerate(chunks)}
        results: dict[int, list[tuple[bool, float]]] = {}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                results[pending.pop(ref)] = ray.get(ref)
            if progress:
                progress(sum(len(r) for r in results.values()), len(jobs))
    finally:
        if not started:
            ray.shutdown()
    held = np.array([h for k in range(len(chunks)) for h, _ in results[k]], float)
    return held, time.perf_counter() - t0


def train_scorer(trials: int, workers: int = 2, address: str | None = None, seed: int = TRAIN_SEED,
                 progress: Callable[[int, int], None] | None = None,
                 command: str = "") -> tuple[GraspScorer, dict]:
    """Generate `trials` jobs (`trial_jobs`), run them (`run_trials`), fit the scorer on the
    scenes before the held-out share and measure its AUC on the rest. Returns the scorer
    (its `meta` says what made it) and the figures: trials, held, AUC, trials per second."""
    jobs = trial_jobs(trials, seed)
    features = np.stack([candidate_features(s, g) for _, s, g in jobs])
    held, wall = run_trials(jobs, workers, address, progress)
    scene_of = np.array([i for i, _, _ in jobs])
    cut = scene_of.max() - int(np.floor(HELD_OUT * (scene_of.max() + 1)))
    fit = scene_of <= cut
    if fit.all() or not fit.any():  # too few scenes to hold some out: the AUC is not measured
        fit = np.ones(len(jobs), bool)
    figures = {"trials": len(jobs), "held": int(held.sum()), "scenes": int(scene_of.max() + 1),
               "workers": workers if address is None else None, "address": address,
               "trials_wall_time_s": round(wall, 2), "trials_per_s": round(len(jobs) / wall, 3),
               "seed": seed, "command": command}
    scorer = fit_scorer(features[fit], held[fit], figures)
    auc = held_out_auc(scorer, features[~fit], held[~fit]) if (~fit).any() else None
    figures |= {"fit_trials": int(fit.sum()), "held_out_trials": int((~fit).sum()), "held_out_auc": auc,
                "fit_time_s": scorer.meta["fit_time_s"]}
    scorer.meta = scorer.meta | figures
    return scorer, figures
