"""Human-like reaching: learn a demo prior from people's reaches and plan with it.

Reads the haptic-stylus demonstrations of the middle target from $FGP_DATA_DIR (default
../shared/data), plans the reach with and without the prior, and prints how far each
planned hand path is from the people's mean path. Then a ball of 2 cm radius is put on the
prior's path to the top target, halfway: the plan goes around it and comes back, and
out/examples/04_imitation/detour.png shows the paths.
"""

import sys
from pathlib import Path

import numpy as np

from factorgraph_planner import Scene, TrajectoryProblem
from factorgraph_planner.learning.demos import load_demos
from factorgraph_planner.learning.imitation import align, hand_path, learn_reach_primitive, path_rms
from factorgraph_planner.paths import data_dir
from factorgraph_planner.scene import SphereObstacle
from factorgraph_planner.sim.figures import save_hand_paths_plot

demo_dir = data_dir() / "icub_reach_demos" / "middle"
if not demo_dir.exists():
    print(f"skipped: dataset absent: no demonstrations in {demo_dir} (set FGP_DATA_DIR)")
    sys.exit(0)

root = Path(__file__).resolve().parents[1]
scene = Scene.load(root / "scenes" / "icub_heights_middle.yaml")
demos = load_demos(demo_dir)
people = align(demos, 100).mean(axis=0)  # the people's mean hand path on the phase grid

plain = TrajectoryProblem.from_scene(scene)
without = plain.solve()
imitating = TrajectoryProblem.from_scene(scene, robot=plain.robot, world=plain.world)
# DTW alignment and a ProMP; the problem conditions it on its start and target
imitating.add_demo_prior(learn_reach_primitive(demos), weight=1.0)
result = imitating.solve()

print("success:", result.success, "|", result.report.reason or "verified")
rms_without = path_rms(hand_path(plain.robot, without), people)
rms_with = path_rms(hand_path(plain.robot, result), people)
print(f"distance of the hand path to the people's mean: without prior {rms_without * 100:.1f} cm,")
print(f"with prior {rms_with * 100:.1f} cm")

# the top target: a ball of 2 cm radius on the prior's mean path, halfway; the plan goes
# around it and comes back to the path
top = Scene.load(root / "scenes" / "icub_heights_top.yaml")
top_prior = learn_reach_primitive(load_demos(data_dir() / "icub_reach_demos" / "top"))
free = TrajectoryProblem.from_scene(top, robot=plain.robot)
free.add_demo_prior(top_prior, weight=1.0)
prior_mean, _ = free.demo_promp.distribution(np.linspace(0.0, 1.0, 100))
ball = SphereObstacle(type="sphere", name="ball", radius=0.02, position=tuple(prior_mean[50]))
around = TrajectoryProblem.from_scene(top.model_copy(update={"obstacles": [*top.obstacles, ball]}),
                                      robot=plain.robot)
around.add_demo_prior(top_prior, weight=1.0)
detour = around.solve()
detour_hand, free_hand = hand_path(plain.robot, detour), hand_path(plain.robot, free.solve())
departs = np.linalg.norm(detour_hand - free_hand, axis=1)
out = root / "out" / "examples" / "04_imitation"
out.mkdir(parents=True, exist_ok=True)
picture = save_hand_paths_plot(
    out / "detour.png",
    {"prior mean": prior_mean, "plan, no ball": free_hand, "plan around the ball": detour_hand},
    [(np.asarray(ball.position), ball.radius)],
    title="demo prior (top target) with a ball of 2 cm radius on its path",
)
print(f"ball on the path: success {detour.success} | departs up to {departs.max() * 100:.1f} cm, "
      f"{departs[-10:].max() * 100:.1f} cm over the last 10 % of the reach; picture: {picture}")
if not (result.success and rms_with < rms_without and detour.success):
    sys.exit("imitation fell short: a plan failed, or the prior did not bring the hand closer")
