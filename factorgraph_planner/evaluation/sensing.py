"""The sensing loop's benchmark (issue 33): boxes dropped on the seed plan's hand path
(`scenarios.drop_scenarios`: a 5 cm cube where the hand is planned to be 0.6-2.6 s after an
event at 0.5-4 s), each run with the camera in the loop (`run_reactive(..., perceive=True)`):
the planner is not told; what the camera sees is what it answers."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from factorgraph_planner.evaluation.scenarios import drop_scenarios
from factorgraph_planner.planning.problem import TrajectoryProblem
from factorgraph_planner.scene import EventSpec, Scene
from factorgraph_planner.sim.react import run_reactive


def drop_runs(scene: Scene, n: int = 20, camera_hz: float = 15.0,
              progress: Callable[[str], None] | None = None) -> list[dict]:
    """One row per drop scenario of `scene`'s plan: the run's success (no contact, the hand
    within 2 cm, every answer verified and in time, and on the true geometry), contacts, final
    hand error (m), how long after the drop the camera's first answer came (s, None: never),
    the answers, and the frames' perception and latency medians (s)."""
    problem = TrajectoryProblem.from_scene(scene)
    plan = problem.solve()
    rows = []
    for scn in drop_scenarios(problem, plan, n=n):
        run = run_reactive(scene, events=[EventSpec(t=scn.t_event, add=scn.box)], perceive=True,
                           camera_hz=camera_hz)
        r, p = run.report, run.report["perception"]
        answered = [f for f in p["frames"] if f["change"]]
        rows.append({
            "box": scn.box.name, "t_event": scn.t_event, "success": bool(r["success"]),
            "contact_steps": r["contact_steps"], "final_hand_error_m": r["final_hand_error_m"],
            "seen_after_s": answered[0]["t"] - scn.t_event if answered else None,
            "answers": len(answered), "verified": all(f["verified"] for f in answered),
            "true_verified": all(f["true_verified"] is not False for f in answered),
            "perception_median_s": p["summary"]["perception"]["median_s"],
            "latency_median_s": p["summary"]["latency"]["median_s"],
        })
        if progress:
            progress(f"{scn.box.name}: {'success' if r['success'] else 'FAILED'}, "
                     f"{len(answered)} answers, {r['contact_steps']} contact steps")
    return rows


def drop_summary(rows: list[dict]) -> dict:
    """Successes, contact-free runs, runs within 2 cm, answers verified on the true geometry,
    the median time from the drop to the first answer and the medians of the runs' perception
    and latency medians (s)."""
    seen = [r["seen_after_s"] for r in rows if r["seen_after_s"] is not None]
    lat = [r["latency_median_s"] for r in rows if r["latency_median_s"] is not None]
    return {"runs": len(rows), "successes": sum(r["success"] for r in rows),
            "no_contact": sum(r["contact_steps"] == 0 for r in rows),
            "within_2cm": sum(r["final_hand_error_m"] <= 0.02 for r in rows),
            "seen": len(seen), "true_verified": sum(r["true_verified"] for r in rows),
            "median_seen_after_s": float(np.median(seen)) if seen else None,
            "median_perception_s": float(np.median([r["perception_median_s"] for r in rows])),
            "median_latency_s": float(np.median(lat)) if lat else None}
