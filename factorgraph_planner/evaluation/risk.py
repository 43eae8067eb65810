"""The risk benchmark (issue 34): scenes with uncertain obstacles planned deterministically
and with `planning.collision_risk`, each plan's contact fraction over sampled worlds
(`geometry.risk.sample_contacts`) beside its solve time and the posterior's cost.

Two kinds of uncertainty: a scene's own `position_std` on its obstacles (`with_position_std`),
and perceived scenes, whose models carry their sensor's covariance (`perceived`)."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from factorgraph_planner.geometry.risk import sample_contacts
from factorgraph_planner.perception.pipeline import scene_world
from factorgraph_planner.planning.problem import TrajectoryProblem
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.scene import Scene

RISK = 0.01  # the benchmark's collision_risk
WORLDS = 1000  # sampled per plan


def with_position_std(scene: Scene, std: tuple[float, float, float]) -> Scene:
    """The scene with `position_std` (m, root frame x, y, z) on every box, cylinder and sphere."""
    obstacles = [o.model_copy(update={"position_std": std}) if o.type in ("box", "cylinder", "sphere") else o
                 for o in scene.obstacles]
    return scene.model_copy(update={"obstacles": obstacles})


def with_risk(scene: Scene, delta: float | None, prior: str | None = None) -> Scene:
    """The scene with `planning.collision_risk` delta (None: deterministic) and, given, `prior`."""
    update = {"collision_risk": delta} | ({"prior": prior} if prior else {})
    return scene.model_copy(update={"planning": scene.planning.model_copy(update=update)})


def risk_rows(scenes: list[Scene], delta: float = RISK, worlds: int = WORLDS, prior: str | None = None,
              progress: Callable[[str], None] | None = None) -> list[dict]:
    """Per scene, the deterministic plan and the one with `collision_risk` delta: verified,
    `solve_time_s`, the posterior's time (its hand sigma too), and the contact fraction over
    `worlds` worlds sampled about the scene's nominal world (seed 0, the same for both), with
    its 95 % interval and the worlds whose start touches."""
    robot = Robot.from_spec(scenes[0].robot, scenes[0].source)
    rows = []
    for scene in scenes:
        nominal = scene_world(with_risk(scene, None, prior), robot)
        row: dict = {"scene": scene.name}
        for tag, d in (("deterministic", None), ("risk", delta)):
            planned = with_risk(scene, d, prior)
            problem = TrajectoryProblem.from_scene(planned, robot=robot, world=nominal.with_scene(planned))
            result = problem.solve()
            t0 = time.perf_counter()
            hand_std = result.hand_std()
            posterior_s = time.perf_counter() - t0
            est = sample_contacts(nominal, result.trajectory.q, worlds, seed=0)
            lo, hi = est.interval()
            row[tag] = {"success": bool(result.success), "reason": result.report.reason,
                        "solve_time_s": result.report.solve_time_s, "posterior_time_s": posterior_s,
                        "hand_std_max_m": float(hand_std.max()), "contact_fraction": est.fraction,
                        "interval_95": [lo, hi], "start_contacts": est.start_contacts,
                        "bound": (result.report.collision_risk or {}).get("bound")}
        rows.append(row)
        if progress:
            progress(f"{scene.name}: deterministic {row['deterministic']['contact_fraction']:.3f}, "
                     f"risk-aware {row['risk']['contact_fraction']:.3f}")
    return rows


def risk_summary(rows: list[dict]) -> dict:
    """Of `risk_rows`' rows, per plan kind (deterministic, risk): verified count, median solve
    time (s), the largest and mean contact fraction and upper end of its interval, the
    largest posterior / solve time ratio; and the median ratio of the risk-aware solve time
    to the deterministic one."""
    out: dict = {"scenes": len(rows)}
    for tag in ("deterministic", "risk"):
        r = [row[tag] for row in rows]
        out[tag] = {"verified": sum(x["success"] for x in r),
                    "median_solve_time_s": float(np.median([x["solve_time_s"] for x in r])),
                    "max_contact_fraction": max(x["contact_fraction"] for x in r),
                    "mean_contact_fraction": float(np.mean([x["contact_fraction"] for x in r])),
                    "max_interval_high": max(x["interval_95"][1] for x in r),
                    "max_posterior_share": max(x["posterior_time_s"] / x["solve_time_s"] for x in r)}
    ratios = [row["risk"]["solve_time_s"] / row["deterministic"]["solve_time_s"] for row in rows]
    out["median_solve_ratio"] = float(np.median(ratios))
    return out


def perceived(scenes: list[Scene]) -> list[Scene]:
    """Each scene as its depth camera sees it (`sim.camera.perceive_scene`: its obstacles
    replaced by the seen cloud, whose models carry the sensor's covariance)."""
    from factorgraph_planner.sim.camera import perceive_scene

    robot = Robot.from_spec(scenes[0].robot, scenes[0].source)
    return [perceive_scene(s, robot)[1] for s in scenes]
