"""A box appears on the iCub's path mid-reach: PyBullet runs the reach, the iSAM2 replanner
updates the plan, the robot goes around the box without stopping."""

import sys
from pathlib import Path

from factorgraph_planner import Scene
from factorgraph_planner.sim.react import DEFAULT_LATENCY_S, run_reactive

root = Path(__file__).resolve().parents[1]
scene = Scene.load(root / "scenes" / "icub_table_react.yaml")  # its `events`: the box at 0.5 s

run = run_reactive(scene, n_frames=0)  # switch to the update DEFAULT_LATENCY_S (0.5 s) after the event
for r in run.reactions:
    print(f"t = {r.t_event:.1f} s: {r.change}")
    print(f"  answered by {r.method} in {r.update_time_s * 1e3:.1f} ms, "
          f"{r.wall_time_s * 1e3:.0f} ms with the exact check (budget {DEFAULT_LATENCY_S} s), "
          f"verified: {r.verified}")
report = run.report
print(f"contacts: {report['contact_bodies'] or 'none'}")
print(f"final hand error {report['final_hand_error_m'] * 100:.2f} cm")
print("success:", run.success)
if not run.success:
    sys.exit("the reactive run failed")
