"""Human-like reaching: learn a demo prior from people's reaches and plan with it.

Reads the haptic-stylus demonstrations of the middle target from $FGP_DATA_DIR (default
../shared/data), plans the reach with and without the prior, and prints how far each
planned hand path is from the people's mean path. Then a ball of 2 cm radius is put across
the people's mean path to the top target: the plan goes around it and comes back, and
out/examples/04_imitation/detour.png shows the paths.
"""

import sys
from pathlib import Path

from factorgraph_planner import Scene, TrajectoryProblem
from factorgraph_planner.evaluation.imitation import hand_path, path_rms
from factorgraph_planner.learning.demos import load_demos
from factorgraph_planner.learning.imitation import align, learn_reach_primitive
from factorgraph_planner.paths import data_dir

demo_dir = data_dir() / "icub_reach_demos" / "middle"
if not demo_dir.exists():
    print(f"skipped: dataset absent: no demonstrations in {demo_dir} (set FGP_DATA_DIR)")
    sys.exit(0)

scene = Scene.load(Path(__file__).resolve().parents[1] / "scenes" / "icub_heights_middle.yaml")
demos = load_demos(demo_dir)
people = align(demos, 100).mean(axis=0)  # the people's mean hand path on the phase grid

plain = TrajectoryProblem.from_scene(scene)
without = plain.solve()
imitating = TrajectoryProblem.from_scene(scene, robot=plain.robot, world=plain.world)
# DTW alignment and a ProMP; the problem conditions it on its start and target
imitating.add_demo_prior(learn_reach_primitive(demos), weight=1.0)
result = imitating.solve()

print("success:", result.success, "|", result.report["reason"] or "verified")
rms_without = path_rms(hand_path(plain.robot, without), people)
rms_with = path_rms(hand_path(plain.robot, result), people)
print(f"distance of the hand path to the people's mean: without prior {rms_without * 100:.1f} cm,")
print(f"with prior {rms_with * 100:.1f} cm")

# a ball across the people's path: the plan goes around it and comes back to the path
from factorgraph_planner.evaluation.imitation import obstacle_across_path  # noqa: E402
from factorgraph_planner.paths import REPO_ROOT  # noqa: E402
from factorgraph_planner.sim.figures import save_hand_paths_plot  # noqa: E402

detour = obstacle_across_path(data_dir(), REPO_ROOT / "scenes")
out = REPO_ROOT / "out" / "examples" / "04_imitation"
out.mkdir(parents=True, exist_ok=True)
picture = save_hand_paths_plot(
    out / "detour.png",
    {"prior mean": detour.prior_mean, "plan, no ball": detour.free_hand,
     "plan around the ball": detour.plan_hand},
    [(detour.ball_centre, detour.ball_radius)],
    title="demo prior (top target) with a ball of 2 cm radius across the mean path",
)
print(f"ball across the path: success {detour.success} | departs up to {detour.deviation.max() * 100:.1f} cm,"
      f" within {detour.deviation_from_free(0.7, 1.0) * 100:.1f} cm of the plan without the ball after 70 %"
      f" of the reach; picture: {picture}")
if not (result.success and rms_with < rms_without and detour.success):
    sys.exit("imitation fell short: a plan failed, or the prior did not bring the hand closer")
