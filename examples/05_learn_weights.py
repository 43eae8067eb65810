"""Inverse planning in a few lines: plan two reaches with hidden weights (the "expert"),
learn the weights back from those plans, and plan a new reach with what was learned."""

import sys
from pathlib import Path

import numpy as np

from factorgraph_planner import Scene, TrajectoryProblem
from factorgraph_planner.evaluation.inverse import TRUE_WEIGHTS, synthetic_scenes
from factorgraph_planner.learning.inverse import Demonstration, learn_weights, stationary_point

scene = Scene.load(Path(__file__).resolve().parents[1] / "scenes" / "icub_heights_middle.yaml")
problem = TrajectoryProblem.from_scene(scene)
robot, spheres = problem.robot, problem.spheres

demos = []
for sc in synthetic_scenes(scene, robot, 2, seed=1):  # target moved, a box beside the path
    expert = TrajectoryProblem.from_scene(sc, weights=TRUE_WEIGHTS, robot=robot, spheres=spheres)
    X, _ = stationary_point(expert, expert.solve().support_states)  # optimal, as KKT assumes
    demos.append(Demonstration(expert, X, sc.name))

learned = learn_weights(demos, method="kkt")  # inverse KKT; method="maxent" for max. entropy
for name, value in learned.weights.items():
    print(f"  {name:20s} true {TRUE_WEIGHTS[name]:6.1f}   learned {value:6.2f}")
true = np.array([TRUE_WEIGHTS[f] for f in learned.features])
print(f"cosine similarity {true @ learned.normalized() / np.linalg.norm(true):.3f}")

new_scene = synthetic_scenes(scene, robot, 1, seed=7)[0]
result = TrajectoryProblem.from_scene(
    new_scene, weights=learned.weights, robot=robot, spheres=spheres
).solve()
print("success:", result.success, "|", result.report["reason"] or "verified")
if not result.success:
    sys.exit("the plan with the learned weights did not verify")
