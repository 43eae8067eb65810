"""Grasping: the iCub's left mk3 hand picks a can up from the table. The grasp module
proposes grasps from above and from the side on the can's known geometry and ranks them by
the learned scorer shipped with the package (the probability each holds, fit on trials in
PyBullet; `plan_grasp(scene)` without it ranks by the analytic score); the planner plans the
reach to 6 cm before the best one and the straight approach, verified
by the exact check (the hand may touch only the can, only in the approach); PyBullet then
runs it with the hand's fingers: close, lift 10 cm, hold 2 s."""

import sys
from pathlib import Path

import numpy as np

from factorgraph_planner import Scene
from factorgraph_planner.learning.grasp_scorer import GraspScorer
from factorgraph_planner.planning.grasp import grasp_candidates, plan_grasp
from factorgraph_planner.sim.grasping import execute_grasp

scene = Scene.load(Path(__file__).resolve().parents[1] / "scenes" / "icub_grasp_can.yaml")
scorer = GraspScorer.load()  # the shipped model; its meta says how it was made
print(f"scorer: {scorer.meta['trials']} trials, held-out AUC {scorer.meta['held_out_auc']}")
for g in scorer.rank(scene, grasp_candidates(scene)):
    print("candidate", g.describe())
chosen = plan_grasp(scene, scorer=scorer)
if chosen.grasp is None:
    sys.exit(f"no grasp verified: {chosen.verdicts}")
print(f"planned {chosen.tried} candidate(s) in {chosen.selection_time_s:.2f} s; the reach verified, "
      f"min clearance {chosen.result.check.min_clearance_m * 100:.2f} cm; grasp centre "
      f"{np.round(chosen.grasp.position, 3).tolist()}")
outcome = execute_grasp(chosen.scene, chosen.problem.robot, chosen.result.trajectory, frames=0)
print("success:", outcome.held, f"| lifted {outcome.lift_m * 100:.1f} cm | touching {outcome.touching}")
if not outcome.held:
    sys.exit(outcome.reason())
