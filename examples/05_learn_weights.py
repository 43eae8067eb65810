"""Inverse planning in a few lines: plan two reaches with hidden weights (the "expert"),
learn the weights back from those plans, and plan a new reach with what was learned."""

import sys
from pathlib import Path

import numpy as np

from factorgraph_planner import Scene, TrajectoryProblem
from factorgraph_planner.learning.inverse import DemonstratedPlan, learn_weights, stationary_point
from factorgraph_planner.scene import BoxObstacle

# the expert's hidden weights of the behaviour features (the GP prior's 1 fixes the scale)
HIDDEN = {"gp_prior": 1.0, "torso_velocity": 5.0, "hand_path": 20.0, "preferred_clearance": 50.0,
          "elbow_height": 10.0}

scene = Scene.load(Path(__file__).resolve().parents[1] / "scenes" / "icub_heights_middle.yaml")
problem = TrajectoryProblem.from_scene(scene)
robot, spheres = problem.robot, problem.spheres
hand0 = robot.frame_position(np.asarray(scene.robot.start))


def variation(shift) -> Scene:
    """The scene with its target moved by `shift` (m) and a 4 cm cube beside the straight
    hand path (7 cm to its -y side, halfway), where the preferred clearance matters."""
    target = np.asarray(scene.target.position) + shift
    cube = BoxObstacle(type="box", name="box", size=(0.04, 0.04, 0.04),
                       position=tuple(0.5 * (hand0 + target) + [0.0, -0.07, 0.0]))
    return scene.model_copy(update={"target": scene.target.model_copy(update={"position": tuple(target)}),
                                    "obstacles": [*scene.obstacles, cube]})


demos = []
for shift in ([0.02, -0.03, 0.01], [-0.01, 0.04, -0.02]):
    expert = TrajectoryProblem.from_scene(variation(shift), weights=HIDDEN, robot=robot, spheres=spheres)
    X, _ = stationary_point(expert, expert.solve().support_states)  # optimal, as KKT assumes
    demos.append(DemonstratedPlan(expert, X, f"target moved {shift}"))

learned = learn_weights(demos, method="kkt")  # inverse KKT; method="maxent" for max. entropy
for name, value in learned.weights.items():
    print(f"  {name:20s} hidden {HIDDEN[name]:6.1f}   learned {value:6.2f}")
hidden = np.array([HIDDEN[f] for f in learned.features])
cosine = hidden @ learned.normalized() / np.linalg.norm(hidden)
print(f"cosine similarity {cosine:.3f}")

result = TrajectoryProblem.from_scene(
    variation([0.0, 0.02, 0.02]), weights=learned.weights, robot=robot, spheres=spheres
).solve()
print("success:", result.success, "|", result.report.reason or "verified")
if not (result.success and cosine >= 0.9):
    sys.exit("the learned weights are far from the hidden ones, or their plan did not verify")
