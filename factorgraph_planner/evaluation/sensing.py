"""The sensing loop's benchmarks (issue 33), each scenario run with the camera in the loop
(`run_reactive(..., perceive=True)`): the planner is not told; what the camera sees is what it
answers. `drop_runs`: boxes dropped on the seed plan's hand path (`scenarios.drop_scenarios`:
a 5 cm cube where the hand is planned to be 0.6-2.6 s after an event at 0.5-4 s).
`reactive_runs`: the 20 scenarios of `scenarios.reactive_scenarios`, five each of boxes
dropped, dropped and taken away again, slid across the table and spheres swung into the path."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from factorgraph_planner.evaluation.scenarios import drop_scenarios, reactive_scenarios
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


def reactive_runs(scene: Scene, per_kind: int = 5, camera_hz: float = 15.0,
                  progress: Callable[[str], None] | None = None) -> list[dict]:
    """One row per scenario of `reactive_scenarios` on `scene`'s plan: its kind and name, the
    run's success (as `drop_runs`), the executed motion's check against the true, moving world
    (`geometry.motion.check_over_time`: verified, the smallest clearance in m), contacts, final
    hand error (m), the answers, how many did not verify, and, for a removal, whether the first
    answer after it dropped the obstacle; the frames' perception and latency medians and
    95th percentiles (s)."""
    problem = TrajectoryProblem.from_scene(scene)
    plan = problem.solve()
    rows = []
    for scn in reactive_scenarios(problem, plan, per_kind=per_kind):
        run = run_reactive(scene, events=list(scn.events), perceive=True, camera_hz=camera_hz)
        r, p = run.report, run.report["perception"]
        answered = [f for f in p["frames"] if f["change"]]
        removal = next((e.t for e in scn.events if e.remove is not None), None)
        after = [f for f in answered if removal is not None and f["t"] >= removal]
        lat = p["summary"]["latency"]
        rows.append({
            "kind": scn.kind, "name": scn.name, "success": bool(r["success"]),
            "executed_verified": r["executed_check"]["success"],
            "executed_min_clearance_m": r["executed_check"]["min_clearance_m"],
            "contact_steps": r["contact_steps"], "final_hand_error_m": r["final_hand_error_m"],
            "answers": len(answered), "not_verified": sum(not f["verified"] for f in answered),
            "late": sum(not x["in_time"] for x in r["reactions"]),
            "removed_in_one_update": (bool(after) and "gone" in after[0]["change"]) if removal else None,
            "perception_median_s": p["summary"]["perception"]["median_s"],
            "latency_median_s": lat["median_s"], "latency_p95_s": lat["p95_s"],
        })
        if progress:
            progress(f"{scn.kind} {scn.name}: {'success' if r['success'] else 'FAILED'}, {len(answered)} "
                     f"answers, {r['contact_steps']} contact steps, executed check "
                     f"{'verified' if r['executed_check']['success'] else 'FAILED'}")
    return rows


def reactive_summary(rows: list[dict]) -> dict:
    """Per kind and over all: runs, successes, runs without contact, within 2 cm, executed
    motion verified against the true world, removals answered within one update; the
    medians of the runs' latency medians and the largest 95th percentile (s)."""
    def summary(rs: list[dict]) -> dict:
        lat = [r["latency_median_s"] for r in rs if r["latency_median_s"] is not None]
        p95 = [r["latency_p95_s"] for r in rs if r["latency_p95_s"] is not None]
        removals = [r["removed_in_one_update"] for r in rs if r["removed_in_one_update"] is not None]
        return {"runs": len(rs), "successes": sum(r["success"] for r in rs),
                "no_contact": sum(r["contact_steps"] == 0 for r in rs),
                "within_2cm": sum(r["final_hand_error_m"] <= 0.02 for r in rs),
                "executed_verified": sum(r["executed_verified"] for r in rs),
                "removed_in_one_update": f"{sum(removals)}/{len(removals)}" if removals else None,
                "median_latency_s": float(np.median(lat)) if lat else None,
                "max_latency_p95_s": float(max(p95)) if p95 else None}

    kinds = sorted({r["kind"] for r in rows})
    return {"all": summary(rows)} | {k: summary([r for r in rows if r["kind"] == k]) for k in kinds}
