"""Generated grasp scenes and the grasp benchmark: one object to grasp on the seed scene's
table, alone (`single_object_scenes`) or among 2-4 others (`clutter_scenes`), in the grasp
issue's ranges, each set from a fixed seed; `grasp_rows` chooses, plans and executes each
scene's grasp (`planning.grasp.plan_grasp`, `sim.grasping.execute_grasp`) and records what a
user compares: held or not, the lift, the selection time and the candidates tried.

Objects (root frame, metres, kilograms): upright cylinders of radius 0.02-0.035 and length
0.06-0.14, boxes whose graspable width is 0.03-0.06 (their other side up to 0.12, height
0.06-0.14, turned about the vertical), spheres of radius 0.025-0.04; 0.03-0.2 kg, friction
0.8, standing on the table where the left hand reaches (`OBJECT_REGION`). The others of a
clutter scene stand 2-8 cm (surface to surface) from the object and from each other.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from factorgraph_planner.evaluation.generated_scenes import SEED_SCENE, TABLE_TOP
from factorgraph_planner.scene import Scene

SINGLE_SEED, CLUTTER_SEED = 20261224, 20261225
OBJECT_REGION = (np.array([-0.42, -0.24]), np.array([-0.30, -0.06]))  # x, y of the object's centre
KINDS = ("cylinder", "box", "sphere")


def _object(rng: np.random.Generator, kind: str, name: str, xy: np.ndarray, mass: bool) -> tuple[dict, float]:
    """An object of `kind` standing on the table at `xy`, and its footprint radius (m)."""
    extra = {"mass": round(float(rng.uniform(0.03, 0.2)), 3), "friction": 0.8} if mass else {}
    if kind == "cylinder":
        r, L = rng.uniform(0.02, 0.035), rng.uniform(0.06, 0.14)
        shape = {"type": "cylinder", "radius": round(float(r), 4), "length": round(float(L), 4)}
        radius, height = r, L
    elif kind == "box":
        w, d, L = rng.uniform(0.03, 0.06), rng.uniform(0.03, 0.12), rng.uniform(0.06, 0.14)
        yaw = float(rng.uniform(-np.pi / 2, np.pi / 2))
        shape = {"type": "box", "size": [round(float(w), 4), round(float(max(w, d)), 4), round(float(L), 4)],
                 "rpy": [0.0, 0.0, round(yaw, 4)]}
        radius, height = 0.5 * float(np.hypot(w, max(w, d))), L
    else:
        r = rng.uniform(0.025, 0.04)
        shape, radius, height = {"type": "sphere", "radius": round(float(r), 4)}, r, 2 * r
    position = [round(float(xy[0]), 4), round(float(xy[1]), 4), round(TABLE_TOP + height / 2 + 1e-4, 4)]
    return {"name": name, **shape, "position": position, **extra}, radius


# the idle right arm held away from the hip, as the board and heights scenes hold it
IDLE_ARM = {"r_shoulder_roll": 0.35, "r_elbow": 0.6}


def _scenes(n: int, seed: int, others: tuple[int, int], label: str, first: int = 0) -> list[Scene]:
    """`n` scenes of one object on the table (with `others` (min, max) neighbours), the
    object's kind `KINDS` in turn from the `first`-th; the seed scene's robot with its idle
    right arm held (`IDLE_ARM`, rad)."""
    rng = np.random.default_rng(seed)
    base = Scene.load(SEED_SCENE).model_dump(mode="json", exclude_none=True)
    base["robot"]["fixed"] = dict(IDLE_ARM)
    table = base["obstacles"][0]
    out = []
    for i in range(n):
        kind = KINDS[(first + i) % len(KINDS)]
        xy = rng.uniform(*OBJECT_REGION)
        obj, radius = _object(rng, kind, "object", xy, mass=True)
        placed = [(xy, radius)]
        obstacles = [table, obj]
        for k in range(int(rng.integers(others[0], others[1] + 1))):
            for _ in range(50):  # place it near the object, clear of everything placed
                other_kind = KINDS[int(rng.integers(len(KINDS)))]
                probe, r = _object(rng, other_kind, f"clutter_{k}", np.zeros(2), mass=True)
                angle, gap = rng.uniform(0, 2 * np.pi), rng.uniform(0.02, 0.08)
                centre = xy + (radius + r + gap) * np.array([np.cos(angle), np.sin(angle)])
                if all(np.linalg.norm(centre - c) >= rc + r + 0.02 for c, rc in placed):
                    probe["position"][:2] = [round(float(centre[0]), 4), round(float(centre[1]), 4)]
                    obstacles.append(probe)
                    placed.append((centre, r))
                    break
        raw = base | {"name": f"{label}_{i:02d}_{kind}", "obstacles": obstacles,
                      "target": {"object": "object"},
                      "planning": base["planning"] | {"prior": "constant_acceleration"}}
        out.append(Scene.from_dict(raw, source=SEED_SCENE))
    return out


def single_object_scenes(n: int = 40, seed: int = SINGLE_SEED) -> list[Scene]:
    """`n` scenes with one object on the table (cylinders, boxes and spheres in turn)."""
    return _scenes(n, seed, (0, 0), "single")


def clutter_scenes(n: int = 20, seed: int = CLUTTER_SEED) -> list[Scene]:
    """`n` scenes with the object among 2-4 others on the table."""
    return _scenes(n, seed, (2, 4), "clutter")


def grasp_rows(scenes: list[Scene], progress: Callable[[str], None] | None = None, scorer=None,
               perceived: bool = False) -> list[dict]:
    """One row per scene: scene, kind, held, lift_m, selection_time_s (choosing and
    planning the grasp), solve_time_s (the chosen reach's), candidates_tried, reason, and
    the chosen grasp (`GraspCandidate.describe`, when one verified). `scorer` (a
    `learning.grasp_scorer.GraspScorer`) ranks the candidates, else the analytic score; with
    `perceived` the candidates are made on what the depth camera sees of the object
    (`sim.grasp_perception`; its time, rendering included, in `perception_s`, the fitted
    shape's type and centre error in `perceived_type`, `centre_error_m`)."""
    from factorgraph_planner.planning.grasp import plan_grasp
    from factorgraph_planner.sim.grasping import execute_grasp

    rows = []
    for i, scene in enumerate(scenes):
        seen, seen_row = None, {}
        if perceived:
            from factorgraph_planner.sim.grasp_perception import perceived_object_scene

            seen, report, _ = perceived_object_scene(scene)
            seen_row = {"perception_s": report["total_s"], "perceived_type": report["fitted"]["type"],
                        "centre_error_m": report["centre_error_m"]}
        chosen = plan_grasp(scene, scorer=scorer, seen=seen)
        row = {"scene": scene.name, "kind": scene.name.rsplit("_", 1)[-1], "held": False, "lift_m": None,
               "selection_time_s": chosen.selection_time_s, "candidates_tried": chosen.tried,
               "solve_time_s": None, "reason": None} | seen_row
        if chosen.grasp is None:
            row["reason"] = chosen.reason()[:300]
        else:
            outcome = execute_grasp(chosen.scene, chosen.problem.robot, chosen.result.trajectory, frames=0)
            row |= {"held": outcome.held, "lift_m": outcome.lift_m, "reason": outcome.reason(),
                    "solve_time_s": chosen.result.report.solve_time_s, "grasp": chosen.grasp.describe()}
        rows.append(row)
        if progress:
            progress(f"{i + 1}/{len(scenes)} {scene.name}: {'held' if row['held'] else 'NOT held'}"
                     f" ({row['reason'] or 'lifted %.1f cm' % (100 * row['lift_m'])})")
    return rows


def summary(rows: list[dict]) -> dict:
    """Held count, and the medians of the selection and solve times over the rows."""
    sel = [r["selection_time_s"] for r in rows]
    solve = [r["solve_time_s"] for r in rows if r["solve_time_s"] is not None]
    return {"scenes": len(rows), "held": sum(r["held"] for r in rows),
            "median_selection_time_s": float(np.median(sel)) if sel else None,
            "median_solve_time_s": float(np.median(solve)) if solve else None}


def main(out: str = "out/grasp_bench.json") -> None:
    """`make bench-grasp`: both sets with the learned scorer shipped with the package on the
    perceived objects, and with the analytic baseline on their known geometry, each row
    printed as it comes, the rows and their summaries written to `out`."""
    import json
    from pathlib import Path

    from rich.console import Console

    from factorgraph_planner.learning.grasp_scorer import GraspScorer

    console = Console(stderr=True)
    result = {}
    for scorer_name, scorer, perceived in (("learned_perceived", GraspScorer.load(), True),
                                           ("analytic_known", None, False)):
        for name, scenes in (("single", single_object_scenes()), ("clutter", clutter_scenes())):
            rows = grasp_rows(scenes, progress=console.print, scorer=scorer, perceived=perceived)
            key = f"{name}_{scorer_name}"
            result[key] = {"summary": summary(rows), "rows": rows}
            console.print(f"{key}: {result[key]['summary']}")
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    Path(out).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
