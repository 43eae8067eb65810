"""`fgplan`: a thin command-line layer over the Python API.

Exit status: 0 success, 1 the plan failed the exact verification (files still written),
2 bad input (a one-line message naming the file, the field and the reason).
"""

from __future__ import annotations

import json
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console

from factorgraph_planner.errors import PlannerInputError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Plan iCub reaches by MAP inference on a GTSAM factor graph.",
)
console = Console(stderr=True, soft_wrap=True)


@contextmanager
def _bad_input_exits():
    try:
        yield
    except PlannerInputError as exc:
        console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from None


def _load(scene_path: Path):
    from factorgraph_planner.scene import Scene

    return Scene.load(scene_path)


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def plan_scene(
    scene,
    out: Path,
    no_obstacles: bool = False,
    optimizer: str | None = None,
    support_states: int | None = None,
) -> dict:
    """Plan `scene`, write trajectory.npz and report.json into `out`, return the report."""
    from factorgraph_planner.problem import TrajectoryProblem

    with console.status("loading the robot and the world"):
        problem = TrajectoryProblem.from_scene(
            scene, obstacles=not no_obstacles, support_states=support_states
        )
        if no_obstacles:
            # plan without the obstacle family, but verify against the real scene
            problem.remove("obstacle")
    with console.status("planning") as status:
        # restarts only help find a collision-free homotopy; without obstacles one is enough
        result = problem.solve(
            optimizer=optimizer,
            max_attempts=1 if no_obstacles else 4,
            progress=lambda m: status.update(f"planning: {m}"),
        )
    out.mkdir(parents=True, exist_ok=True)
    result.trajectory.save(out / "trajectory.npz")
    report = result.report | {"scene": scene.name, "no_obstacles": no_obstacles}
    (out / "report.json").write_text(json.dumps(report, indent=2, default=_json_default))
    return report


def _print_report(report: dict, out: Path) -> None:
    ok = report["success"]
    console.print(
        f"[{'green' if ok else 'red'}]{'success' if ok else 'FAILED'}[/] "
        f"solve {report['solve_time_s']:.3f} s, {report['iterations']} iterations, "
        f"min clearance {report['min_clearance_m'] * 100:.2f} cm, "
        f"final error {report['final_position_error_m'] * 100:.2f} cm, "
        f"torso excursion {report['torso_excursion_rad']:.3f} rad"
    )
    if not ok:
        console.print(f"reason: {report['reason']}")
    console.print(f"wrote {out / 'trajectory.npz'} and {out / 'report.json'}")


@app.command()
def plan(
    scene: Annotated[Path, typer.Argument(help="scene YAML file")],
    out: Annotated[Path, typer.Option(help="output directory")] = Path("out/plan"),
    no_obstacles: Annotated[bool, typer.Option("--no-obstacles", help="drop the obstacle family")] = False,
    steps: Annotated[int | None, typer.Option(help="dense output steps")] = None,
    support_states: Annotated[int | None, typer.Option(help="support states of the graph")] = None,
    optimizer: Annotated[str | None, typer.Option(help="lm, dogleg or gn")] = None,
) -> None:
    """Plan a reach; write DIR/trajectory.npz and DIR/report.json."""
    with _bad_input_exits():
        sc = _load(scene).with_updates(steps=steps, support_states=support_states, optimizer=optimizer)
        report = plan_scene(sc, out, no_obstacles=no_obstacles)
    _print_report(report, out)
    raise typer.Exit(0 if report["success"] else 1)


@app.command()
def show(scene: Annotated[Path, typer.Argument(help="scene YAML file")]) -> None:
    """Print the scene, the robot summary and the start clearance."""
    from factorgraph_planner.robot import Robot
    from factorgraph_planner.world import World

    with _bad_input_exits():
        sc = _load(scene)
        robot = Robot.from_spec(sc.robot)
        world = World(sc, robot)
        world.validate_start()
        d, link, obs = world.start_clearance()
    console.print(f"scene {sc.name}: {len(sc.obstacles)} obstacles, target {list(sc.target.position)}")
    console.print(robot.summary())
    hand = robot.frame_position(np.asarray(sc.robot.start))
    console.print(
        f"start: {robot.end_effector} at {np.round(hand, 3).tolist()} m; "
        f"clearance {d * 100:.2f} cm ({link} to {obs})"
    )


@app.command()
def demo(out: Annotated[Path, typer.Option(help="output directory")] = Path("out/demo")) -> None:
    """The main job on the seed scene: show it, plan it, write the report."""
    from factorgraph_planner.paths import REPO_ROOT

    scene_path = REPO_ROOT / "scenes" / "icub_table_reach.yaml"
    t0 = time.perf_counter()
    show(scene_path)
    with _bad_input_exits():
        report = plan_scene(_load(scene_path), out)
    _print_report(report, out)
    console.print(f"demo done in {time.perf_counter() - t0:.1f} s; outputs in {out.resolve()}")
    raise typer.Exit(0 if report["success"] else 1)


def main() -> None:  # pragma: no cover
    """Console entry point."""
    sys.exit(app())
