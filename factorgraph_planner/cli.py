"""`fgplan`: a thin command-line layer over the Python API.

Exit status: 0 success, 1 the plan failed the exact verification (files still written),
2 bad input (a one-line message naming the file, the field and the reason), 3 an
unexpected error (one line and the log file with its traceback), 130 Ctrl-C.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
import traceback
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

from factorgraph_planner.errors import INTERRUPT_NOTICE, PlannerInputError, caused_by_interrupt
from factorgraph_planner.outputs import (
    atomic_path,
    begin_run,
    prepare_output_file,
    prepare_outputs,
    remove_run_outputs,
    write_json,
    write_text,
)

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Plan iCub reaches by MAP inference on a GTSAM factor graph.",
)
console = Console(stderr=True, soft_wrap=True)


def _print_version(value: bool) -> None:
    if value:
        from factorgraph_planner import __version__

        typer.echo(f"fgplan {__version__}")
        raise typer.Exit()


@app.callback()
def _options(
    version: Annotated[bool, typer.Option("--version", callback=_print_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
    verbose: Annotated[bool, typer.Option("--verbose", "-v",
                                          help="Log each stage's time (logger factorgraph_planner, INFO) "
                                               "to stderr.")] = False,
) -> None:
    """Plan iCub reaches by MAP inference on a GTSAM factor graph."""
    if verbose:
        import logging

        logger = logging.getLogger("factorgraph_planner")
        logger.setLevel(logging.INFO)
        if not any(getattr(h, "fgplan_verbose", False) for h in logger.handlers):  # once per process
            handler = logging.StreamHandler()  # stderr: stdout carries only what a command prints
            handler.setFormatter(logging.Formatter("%(name)s: %(message)s"))
            handler.fgplan_verbose = True
            logger.addHandler(handler)


def _interrupted() -> None:
    """Ctrl-C inside a command: its outputs removed, one line, exit 130."""
    remove_run_outputs()
    console.print("[red]interrupted[/red]: the outputs of this run were removed or not written")
    INTERRUPT_NOTICE.reported = True
    raise typer.Exit(130) from None


@contextmanager
def _bad_input_exits():
    """The commands' one error path: bad input exits 2 with its message (printed as it is,
    never read as markup); Ctrl-C exits 130 with one line; any other exception exits 3 with
    one line and the log file that holds its traceback."""
    begin_run()
    try:
        yield
    except PlannerInputError as exc:
        console.print("[red]error:[/red]", escape(str(exc)))
        raise typer.Exit(2) from None
    except KeyboardInterrupt:
        _interrupted()
    except (typer.Exit, typer.Abort):
        raise
    except Exception as exc:
        if caused_by_interrupt(exc):  # an extension's ImportError over Ctrl-C in its import
            _interrupted()
        fd, log = tempfile.mkstemp(prefix="fgplan-error-", suffix=".log")
        with os.fdopen(fd, "w") as f:
            traceback.print_exc(file=f)
        console.print("[red]unexpected error[/red]:", escape(f"{type(exc).__name__}: {exc}"),
                      escape(f"(traceback in {log})"))
        raise typer.Exit(3) from None


FIGURES_IN_HELPER = False  # set by the installed command (`entry.main`): see `_figure_drawer`


def _figure_drawer():
    """The drawer of a command's figures: in the installed command (a fresh process, which
    would spend a second loading matplotlib after its plan) a helper process that loads it
    while the command plans (`figure_helper`); elsewhere (a test session, a notebook, where
    matplotlib is loaded once for many plans) this process."""
    from factorgraph_planner.extras import has_figures
    from factorgraph_planner.sim.figure_helper import FigureDrawer

    return FigureDrawer(helper=FIGURES_IN_HELPER and has_figures())


PLAN_OUTPUTS = ("report.json", "trajectory.npz", "limits.png", "clearance.png", "posterior.png",
                "posterior_samples.npz")
POSTERIOR_SAMPLES = 20  # trajectories drawn from a plan's posterior for its picture and the viewer
SIM_OUTPUTS = ("sim_report.json", "overlay.png", "reach.gif", "joints.png")
REACT_OUTPUTS = ("react_report.json", "overlay.png", "reach.gif", "joints.png", "executed.npz")
PERCEIVE_OUTPUTS = ("perception.json", "cloud.pcd", "perceived_scene.yaml", "perceived.png")
VIEW_OUTPUTS = ("plan.viser",)
RISK_OUTPUTS = ("risk.json",)


def _load(scene_path: Path):
    """The scene of a file, or of a packaged scene's name (`paths.scene_path`)."""
    from factorgraph_planner.paths import scene_path as resolve
    from factorgraph_planner.scene import Scene

    return Scene.load(resolve(scene_path))


def _scene_file(scene: Path) -> Path:
    """The scene file a command reads (a packaged scene's, given its name)."""
    from factorgraph_planner.paths import scene_path

    return scene_path(scene)


def _require(extra: str, command: str) -> None:
    """Exit 2 naming the extra to install when `command` needs one that is missing."""
    from factorgraph_planner.extras import require

    require(extra, f"fgplan {command}")


def plan_scene(
    scene,
    out: Path,
    no_obstacles: bool = False,
    optimizer: str | None = None,
    support_states: int | None = None,
    demos: list[Path] | None = None,
    demo_weight: float | None = None,
    drawer=None,
) -> dict:
    """Plan `scene` (with a demo prior learned from `demos` when given), write
    trajectory.npz, limits.png, clearance.png, posterior.png and report.json (with the
    hand's standard deviation under the plan's posterior) into `out`, return the report.
    The figures are drawn by `drawer` (a `figure_helper.FigureDrawer`; default: in this
    process)."""
    import numpy as np

    from factorgraph_planner.planning.problem import TrajectoryProblem

    if demos:
        _require("imitation", "plan --demos")
        from factorgraph_planner.learning.demos import load_demos
        from factorgraph_planner.learning.imitation import learn_reach_primitive
    with console.status("loading the robot and the world"):
        problem = TrajectoryProblem.from_scene(
            scene, obstacles=not no_obstacles, support_states=support_states
        )
        if demos:
            loaded = [d for path in demos for d in load_demos(path)]
            problem.add_demo_prior(learn_reach_primitive(loaded), weight=demo_weight)
    with console.status("planning") as status:
        # restarts only help find a collision-free homotopy; without obstacles one is enough
        result = problem.solve(
            optimizer=optimizer,
            max_attempts=1 if no_obstacles else 4,
            progress=lambda m: status.update(f"planning: {m}"),
        )
    out.mkdir(parents=True, exist_ok=True)
    result.trajectory.save(out / "trajectory.npz")
    files = {"trajectory": str(out / "trajectory.npz")}
    from factorgraph_planner.extras import has_figures

    posterior, hand_std, uncertainty = _posterior_of(result)
    if has_figures():  # the [viz] extra: the figures, and the posterior's samples its viewer draws
        if posterior is not None:
            sampled_hands = result.sample_hand_paths(POSTERIOR_SAMPLES)
            with atomic_path(out / "posterior_samples.npz") as tmp:
                np.savez(tmp, hand=sampled_hands)  # (samples, steps, 3) m at the plan's dense times
            files["posterior_samples"] = str(out / "posterior_samples.npz")
        from factorgraph_planner.sim.figure_helper import FigureDrawer
        from factorgraph_planner.sim.figure_jobs import ClearanceFigure, LimitsFigure, PosteriorFigure

        drawer = drawer or FigureDrawer()
        verdict = "verified" if result.success else "FAILED"
        title = f"{scene.name}: {problem.prior} prior, {verdict}"
        # the limits and posterior figures are drawn (by a helper) while the clearance figure
        # is measured
        drawer.submit(LimitsFigure.of_plan(problem.robot, result.trajectory, problem.dynamics, title=title,
                                           acceleration_enforced=problem.world.acceleration_enforced),
                      out / "limits.png")
        if posterior is not None:
            drawer.submit(PosteriorFigure.of_plan(result, posterior, hand_std, title=title,
                                                  sampled_hands=sampled_hands), out / "posterior.png")
            files["posterior"] = str(out / "posterior.png")
        drawer.submit(ClearanceFigure.of_plan(problem.world, result.trajectory, scene.planning.clearance,
                                              title=title), out / "clearance.png")
        drawer.finish()
        files["limits"] = str(out / "limits.png")
        files["clearance"] = str(out / "clearance.png")
    else:
        console.print("[yellow]no figures[/]:", escape(
            "limits.png, clearance.png and posterior.png need the [viz] extra "
            "(pip install 'factorgraph-planner[viz]')"))
    report = result.report.as_dict() | uncertainty | {
        "scene": scene.name,
        "scene_file": str(Path(scene.source).resolve()) if scene.source else None,  # for `fgplan view`
        "no_obstacles": no_obstacles,
        "demos": [str(p) for p in demos or []],
        "files": files,
    }
    write_json(out / "report.json", report)
    return report


def _posterior_of(result) -> tuple:
    """The plan's posterior, the hand's sigma per dense step (m, along its most uncertain
    direction, first order) and report.json's figures of them: that sigma at the end and its
    largest along the reach, and the time (s) they took. (None, None, the figures as None)
    where the plan's states are not finite or GTSAM cannot eliminate its graph there (the
    plan's report says why it failed)."""
    import numpy as np

    t0 = time.perf_counter()
    if np.isfinite(result.support_states).all():
        try:
            posterior = result.posterior()
            std = result.hand_std(posterior)
            return posterior, std, {"hand_std_end_m": float(std[-1]), "hand_std_max_m": float(std.max()),
                                    "posterior_time_s": time.perf_counter() - t0}
        except RuntimeError as exc:  # GTSAM's IndeterminantLinearSystemException and the like
            console.print(f"[yellow]no posterior[/] of this plan: {escape(str(exc).splitlines()[0])}")
    return None, None, {"hand_std_end_m": None, "hand_std_max_m": None, "posterior_time_s": None}


def plan_perceived(scene, out: Path, **plan_options) -> dict:
    """Perceive `scene` with its depth camera (files in out/perception), plan against the
    perceived models, then verify the plan on the scene's true obstacles: `success` is
    the true check's verdict; the check against the perceived models is kept beside it."""
    from factorgraph_planner.perception.pipeline import scene_world
    from factorgraph_planner.robot.model import Robot
    from factorgraph_planner.sim.camera import perceive_scene
    from factorgraph_planner.trajectory import Trajectory

    seen_robot = Robot.from_spec(scene.robot, scene.source)
    with console.status("rendering and perceiving"):
        _, perceived_scene, perception = perceive_scene(scene, seen_robot, out=out / "perception")
    _print_perception(perception)
    report = plan_scene(perceived_scene, out, **plan_options)
    traj = Trajectory.load(out / "trajectory.npz")
    truth = scene_world(scene, seen_robot).check(traj.t, traj.q)
    report |= {
        "scene": scene.name,
        "perceived": True,
        "perceived_check": {k: report.get(k) for k in ("success", "reason", "min_clearance_m")},
        "perception": perception,
    }
    report |= truth.as_dict()
    write_json(out / "report.json", report)
    return report


def _executable_trajectory(scene, trajectory_path: Path):
    """The trajectory in `trajectory_path` and the scene's robot, once the trajectory is
    one that robot can be commanded to (its joints, within their limits); else the input
    error naming the file."""
    from factorgraph_planner.robot.model import Robot
    from factorgraph_planner.trajectory import Trajectory

    traj = Trajectory.load(trajectory_path)
    robot = Robot.from_spec(scene.robot, scene.source)
    try:
        robot.check_executable(traj.joint_names, traj.q)
    except PlannerInputError as exc:
        raise exc.located(str(trajectory_path)) from None
    return traj, robot


def simulate_trajectory(scene, trajectory_path: Path, out: Path, label: str = "plan") -> dict:
    """Run a trajectory in PyBullet; write sim_report.json, the overlay PNG, the GIF and
    the joint plot into `out`; return the simulation report."""
    import numpy as np

    from factorgraph_planner.sim import figures
    from factorgraph_planner.sim.simulation import Simulation, execution_verdict

    scene.require_position_target("simulate")
    traj, robot = _executable_trajectory(scene, trajectory_path)
    out.mkdir(parents=True, exist_ok=True)
    target = np.asarray(scene.target.position)
    control = scene.simulation
    with console.status("simulating in PyBullet"), Simulation(scene, robot) as sim:
        rec = sim.execute(traj)
        big = sim.overlay_size
        hand_px, target_px = sim.project(np.asarray(rec.hand), big), sim.project(target[None], big)[0]
        report = rec.report(target) | {
            "scene": scene.name,
            "trajectory": str(trajectory_path),
            "control": control.model_dump(),
        }
        report |= execution_verdict(report, scene.target.tolerance)
        if control.control == "torque" and control.feedforward:
            # the same gains without the plan's inverse dynamics, for comparison
            bare = sim.execute(traj, n_frames=0, control=control.model_copy(update={"feedforward": False}))
            report["without_feedforward"] = bare.report(target)
    contacts = ", ".join(f"{k}: {v} steps" for k, v in report["contact_bodies"].items()) or "no contact"
    title = f"{scene.name} ({label}): hand error {report['final_hand_error_m'] * 100:.1f} cm, {contacts}"
    files = {
        "overlay": figures.save_overlay(out / "overlay.png", rec.overlay_frames, rec.overlay_masks,
                                        title=title, hand_px=hand_px, target_px=target_px),
        "gif": figures.save_gif(out / "reach.gif", rec.frames),
        "joints": figures.save_joint_plot(out / "joints.png", robot, traj, rec.q),
    }
    report["files"] = {k: str(v) for k, v in files.items()}
    write_json(out / "sim_report.json", report)
    return report


def _print_sim(report: dict) -> None:
    contacts = report["contact_bodies"] or "none"
    console.print(
        f"simulation: final hand error {report['final_hand_error_m'] * 100:.2f} cm, tracking error "
        f"max {report['tracking_error_max_rad']:.4f} rad (RMS {report['tracking_error_rms_rad']:.4f}), "
        f"contact steps {report['contact_steps']} ({contacts}); {report['control']['control']} control"
    )
    if not report["success"]:
        console.print("[red]execution FAILED[/red]:", escape(report["reason"]))
    bare = report.get("without_feedforward")
    if bare:
        console.print(
            f"  without feedforward: hand error {bare['final_hand_error_m'] * 100:.2f} cm, tracking error "
            f"max {bare['tracking_error_max_rad']:.4f} rad, contact steps {bare['contact_steps']}"
        )
    for name, path in report["files"].items():
        console.print(f"  {name}: {path}")


def _print_report(report: dict, out: Path) -> None:
    ok = report["success"]
    torso = report["torso_excursion_rad"]
    line = report.get("approach_line_error_m")
    console.print(
        f"[{'green' if ok else 'red'}]{'success' if ok else 'FAILED'}[/] "
        f"solve {report['solve_time_s']:.3f} s, {report['iterations']} iterations, "
        f"min clearance {report['min_clearance_m'] * 100:.2f} cm, "
        f"final error {report['final_position_error_m'] * 100:.2f} cm"
        + ("" if torso is None else f", torso excursion {torso:.3f} rad")
        + ("" if line is None else f", approach {line * 100:.2f} cm off its line")
    )
    if not ok:
        console.print(f"status {report['status']}; reason:", escape(str(report["reason"])))
    files = [*report.get("files", {}).values(), str(out / "report.json")]
    console.print(f"wrote {', '.join(files)}")


@app.command()
def plan(
    scene: Annotated[Path, typer.Argument(help="scene YAML file, or a packaged scene's name")],
    out: Annotated[Path, typer.Option(help="output directory")] = Path("out/plan"),
    no_obstacles: Annotated[bool, typer.Option("--no-obstacles", help="drop the obstacle family")] = False,
    steps: Annotated[int | None, typer.Option(help="dense output steps")] = None,
    support_states: Annotated[int | None, typer.Option(help="support states of the graph")] = None,
    optimizer: Annotated[str | None, typer.Option(help="lm, dogleg or gn")] = None,
    simulate: Annotated[bool, typer.Option("--simulate", help="then run it in PyBullet")] = False,
    demos: Annotated[
        list[Path] | None, typer.Option(help="demonstrations (file or folder) for the demo prior; repeatable")
    ] = None,
    demo_weight: Annotated[
        float | None, typer.Option(help="weight of the demo prior (default: the scene's, else 1)")
    ] = None,
    perceived: Annotated[
        bool, typer.Option("--perceived", help="plan against what the depth camera sees; verify on the truth")
    ] = False,
) -> None:
    """Plan a reach; write DIR/trajectory.npz and DIR/report.json (and the simulation's)."""
    with _bad_input_exits(), _figure_drawer() as drawer:
        scene = _scene_file(scene)
        if simulate:
            _require("sim", "plan --simulate")
        if perceived:
            _require("perception", "plan --perceived")
            _require("sim", "plan --perceived")  # its depth camera renders in PyBullet
        sc = _load(scene).with_updates(steps=steps, support_states=support_states, optimizer=optimizer)
        if demo_weight is not None and not (math.isfinite(demo_weight) and demo_weight >= 0):
            raise PlannerInputError(f"must be a finite number >= 0, got {demo_weight}", field="--demo-weight")
        prepare_outputs(out, PLAN_OUTPUTS + (SIM_OUTPUTS if simulate else ()), [scene, *(demos or [])])
        if perceived:
            prepare_outputs(out / "perception", PERCEIVE_OUTPUTS, [scene], option="--out (its perception/)")
            report = plan_perceived(sc, out, demos=demos, demo_weight=demo_weight, drawer=drawer)
        else:
            report = plan_scene(sc, out, no_obstacles=no_obstacles, demos=demos, demo_weight=demo_weight,
                                drawer=drawer)
        _print_report(report, out)
        executed = True
        if simulate:
            label = "no obstacles" if no_obstacles else "plan"
            sim = simulate_trajectory(sc, out / "trajectory.npz", out, label=label)
            _print_sim(sim)
            executed = sim["success"]
    raise typer.Exit(0 if report["success"] and executed else 1)


@app.command("perceive")
def perceive_cmd(
    scene: Annotated[Path, typer.Argument(help="scene YAML file or packaged scene name (its `perception` "
                                               "section sets the camera)")],
    out: Annotated[Path, typer.Option(help="output directory")] = Path("out/perceive"),
    no_noise: Annotated[bool, typer.Option("--no-noise", help="an ideal depth camera")] = False,
) -> None:
    """Render the scene's depth camera in PyBullet, build obstacle models from the cloud;
    write DIR/cloud.pcd, perceived_scene.yaml, perceived.png and perception.json."""
    with _bad_input_exits(), console.status("rendering and perceiving"):
        scene = _scene_file(scene)
        for extra in ("sim", "perception"):
            _require(extra, "perceive")
        prepare_outputs(out, PERCEIVE_OUTPUTS, [scene])
        from factorgraph_planner.sim.camera import perceive_scene

        _, _, report = perceive_scene(_load(scene), out=out, noisy=not no_noise)
    _print_perception(report)


def _print_perception(report: dict) -> None:
    err = report.get("sdf_error")
    console.print(
        f"perceived {report['objects']} objects and the table from {report['counts']['input']} points "
        f"({report['dropped_invalid_points']} invalid dropped) in {report['seconds']['total'] * 1000:.0f} ms"
        + (f"; SDF error near the true surfaces: max {err['max_m'] * 100:.2f} cm" if err else "")
    )
    for name, path in report.get("files", {}).items():
        console.print(f"  {name}: {path}")


@app.command("react")
def react_cmd(
    scene: Annotated[Path, typer.Argument(help="scene YAML file or packaged scene name (its `events` are "
                                               "used without --event)")],
    event: Annotated[
        list[str] | None,
        typer.Option(
            # escaped: the help is rich markup, which would take the brackets for tags
            help=escape("'t=1.5: box [x,y,z] size [sx,sy,sz]', 't=1.5: sphere [x,y,z] radius r' "
                        "or 't=1.0: target [x,y,z]'; repeatable")
        ),
    ] = None,
    latency: Annotated[
        float | None,
        typer.Option(help="seconds from an event to switching to the update", show_default="0.5"),
    ] = None,
    out: Annotated[Path, typer.Option(help="output directory")] = Path("out/react"),
    perceive: Annotated[bool, typer.Option(help="see the changes with the depth camera: obstacle events "
                                                "change the world only, the planner is not told")] = False,
    camera_hz: Annotated[float, typer.Option(help="the depth camera's rate with --perceive")] = 30.0,
) -> None:
    """Run the reach in PyBullet; when an event changes the world, update the plan with
    iSAM2 and switch to it without stopping. Writes react_report.json and the pictures
    (with --perceive also latency.png and obstacles.png)."""
    with _bad_input_exits():
        scene = _scene_file(scene)
        _require("sim", "react")
        from factorgraph_planner.sim import figures
        from factorgraph_planner.sim.react import parse_event, run_reactive

        sc = _load(scene)
        events = [parse_event(e, i) for i, e in enumerate(event)] if event else None
        if latency is not None and not (math.isfinite(latency) and 0 <= latency <= 60):
            raise PlannerInputError(f"must be between 0 and 60 s, got {latency}", field="--latency")
        prepare_outputs(out, REACT_OUTPUTS + (("latency.png", "obstacles.png") if perceive else ()), [scene])
        with console.status("reactive run") as status:
            timing = {} if latency is None else {"latency": latency}  # None: run_reactive's default
            run = run_reactive(sc, events, progress=lambda m: status.update(m), perceive=perceive,
                               camera_hz=camera_hz, **timing)
    rec, report = run.record, run.report
    title = (
        f"{sc.name} (reactive): hand error {report['final_hand_error_m'] * 100:.1f} cm, "
        f"{report['contact_steps']} contact steps"
    )
    report["files"] = {
        "overlay": str(
            figures.save_overlay(out / "overlay.png", rec.overlay_frames, rec.overlay_masks, title=title,
                                 background=-1)
        ),
        "gif": str(figures.save_gif(out / "reach.gif", rec.frames)),
        "joints": str(figures.save_joint_plot(out / "joints.png", run.record_robot, run.executed, rec.q)),
    }
    if perceive:
        report["files"]["latency"] = str(figures.save_latency_plot(
            out / "latency.png", report["perception"]["frames"], title=f"{sc.name}: the sensing loop"))
        report["files"]["obstacles"] = str(figures.save_obstacle_track(
            out / "obstacles.png", rec.t, rec.hand, run.tracks, report["perception"]["frames"],
            title=f"{sc.name}: what moved and what the camera saw"))
    run.executed.save(out / "executed.npz")
    report["scene_file"] = str(Path(scene).resolve())  # for `fgplan view`
    report["events"] = [ev.model_dump(mode="json") for ev in (events if events is not None else sc.events)]
    write_json(out / "react_report.json", report)
    for r in report["reactions"]:
        console.print(
            f"t = {r['t_event']:.2f} s: {r['change']}; update {r['update_time_s'] * 1e3:.1f} ms by "
            f"{r['method']}, {r['wall_time_s'] * 1e3:.0f} ms with the exact check "
            f"({'in time' if r['in_time'] else 'LATE'}), "
            + ("verified" if r["verified"] else f"NOT verified: {r['reason']}")
        )
    if perceive:
        summary = report["perception"]["summary"]
        lat, per = summary["latency"], summary["perception"]
        console.print(
            f"camera {camera_hz:g} Hz: {summary['frames']} frames, {summary['updates']} changed the plan; "
            f"perception {1e3 * per['median_s']:.1f} ms median" + (
                f", image to new plan {1e3 * lat['median_s']:.1f} ms median, {1e3 * lat['p95_s']:.1f} ms p95"
                if lat["median_s"] is not None else "") + "; rendering apart"
        )
    ok = report["success"]
    console.print(
        f"[{'green' if ok else 'red'}]{'success' if ok else 'FAILED'}[/] final hand error "
        f"{report['final_hand_error_m'] * 100:.2f} cm, contact steps {report['contact_steps']} "
        f"({report['contact_bodies'] or 'none'}); wrote {out / 'react_report.json'}"
    )
    raise typer.Exit(0 if ok else 1)


@app.command("learn")
def learn_cmd(
    demos: Annotated[
        list[Path], typer.Option(help="hand paths (a file or folder) or a trajectory.npz; repeatable")
    ],
    scenes: Annotated[
        list[Path], typer.Option(help="the scene of each --demos (one for all, or one per --demos)")
    ],
    out: Annotated[Path, typer.Option(help="weights YAML to write")] = Path("out/weights.yaml"),
    method: Annotated[str, typer.Option(help="kkt (inverse KKT) or maxent (Laplace max. entropy)")] = "kkt",
) -> None:
    """Learn the behaviour features' weights from demonstrations (inverse planning); write
    a weights file a scene can name (`weights: weights.yaml`)."""
    import yaml

    with _bad_input_exits():
        _require("imitation", "learn")
        from factorgraph_planner.learning.demonstrations import demonstrations_from
        from factorgraph_planner.learning.inverse import METHODS, learn_weights

        if method not in METHODS:
            raise PlannerInputError(f"unknown method {method!r}; one of {', '.join(METHODS)}",
                                    field="--method")

        if len(scenes) not in (1, len(demos)):
            raise PlannerInputError(
                f"give one scene for all demonstrations or one per --demos ({len(demos)}), got {len(scenes)}",
                field="--scenes",
            )
        scenes = [_scene_file(s) for s in scenes]
        prepare_output_file(out, [*scenes, *demos])
        loaded = [_load(s) for s in scenes]
        pairs = [(d, loaded[0] if len(loaded) == 1 else loaded[i]) for i, d in enumerate(demos)]
        with console.status("turning the demonstrations into trajectories"):
            demonstrations = [demo for path, scene in pairs for demo in demonstrations_from(path, scene)]
        with console.status(f"learning the weights ({method})") as status:
            try:
                learned = learn_weights(demonstrations, method, progress=lambda m: status.update(m))
            except ValueError as exc:
                raise PlannerInputError(str(exc), field="--demos") from None
    record = {
        "weights": {k: float(v) for k, v in learned.weights.items()},
        "method": learned.method,
        "learned_from": learned.used,
        "excluded": learned.excluded,
        "undetermined": learned.undetermined,
        "kkt_residual" if method == "kkt" else "negative_log_likelihood": learned.residual,
        "seconds": learned.seconds,
    }
    write_text(out, yaml.safe_dump(record, sort_keys=False))
    for name, value in learned.weights.items():
        note = learned.undetermined.get(name)
        console.print(f"  {name:20s} {value:10.4g}" + (f"  [yellow]{note}[/]" if note else ""))
    for label, why in learned.excluded.items():
        console.print(f"[yellow]left out[/] {label}: {why}")
    console.print(f"wrote {out}")


GRASP_OUTPUTS = ("grasp_report.json", "report.json", "trajectory.npz", "grasp.png", "overlay.png",
                 "grasp.gif", "grasp_scene.yaml")


def grasp_object(scene, out: Path, max_candidates: int = 5, scorer=None,
                 demos: list[Path] | None = None, known_geometry: bool = False) -> dict:
    """Choose and plan the grasp of the scene's `target.object` (`planning.grasp.plan_grasp`
    on the object's known geometry: ranked by `scorer`, a `learning.grasp_scorer.GraspScorer`,
    else the analytic score; the reach with the demo prior of `demos` when given), execute it
    in PyBullet with the mk3
    hand (reach, approach, close, lift 10 cm, hold 2 s: `sim.grasping.execute_grasp`); write
    grasp_report.json, the reach's report.json and trajectory.npz and the pictures into
    `out`; return the grasp report."""
    import numpy as np

    from factorgraph_planner.planning.grasp import plan_grasp
    from factorgraph_planner.sim import figures
    from factorgraph_planner.sim.grasping import execute_grasp

    primitive = None
    if demos:
        from factorgraph_planner.learning.demos import load_demos
        from factorgraph_planner.learning.imitation import learn_reach_primitive

        primitive = learn_reach_primitive([d for path in demos for d in load_demos(path)])
    seen, perception, points = None, None, None
    if not known_geometry:
        from factorgraph_planner.sim.grasp_perception import perceived_object_scene

        with console.status("seeing the object with the depth camera"):
            seen, perception, points = perceived_object_scene(scene)
    with console.status("choosing and planning the grasp") as status:
        chosen = plan_grasp(scene, max_candidates, progress=lambda m: status.update(f"grasp: {m}"),
                            scorer=scorer, primitive=primitive, seen=seen)
    candidates = chosen.candidates
    out.mkdir(parents=True, exist_ok=True)
    picture = figures.save_grasp_plot(out / "grasp.png", scene if seen is None else seen, candidates,
                                      chosen.grasp, points=points,
                                      score_label=f"{'learned' if scorer else 'analytic'} score")
    files = {"grasp_picture": str(picture)}
    report = {
        "scene": scene.name, "object": scene.target.object,
        "scorer": "analytic" if scorer is None else "learned", "perceived": not known_geometry,
        "perception": perception,
        "demos": [str(p) for p in demos or []],
        "candidates": len(candidates), "candidates_tried": chosen.tried, "tried": chosen.verdicts,
        "selection_time_s": round(chosen.selection_time_s, 4), "success": False, "lift_m": None,
    }
    if chosen.grasp is None:
        report["reason"] = f"{scene.target.object!r}: {chosen.reason()}"
    else:
        g, result = chosen.grasp, chosen.result
        result.trajectory.save(out / "trajectory.npz")
        # the chosen grasp's reach scene (the hand, its grasp frame, the target's pose): what
        # `fgplan view DIR` shows the trajectory in
        import yaml

        resolved = out / "grasp_scene.yaml"
        resolved.write_text(yaml.safe_dump(chosen.scene.model_dump(mode="json", exclude_none=True),
                                           sort_keys=False))
        reach = result.report.as_dict() | {"scene": scene.name, "scene_file": str(resolved.resolve()),
                                           "files": {"trajectory": str(out / "trajectory.npz"),
                                                     "scene": str(resolved)}}
        write_json(out / "report.json", reach)
        with console.status("executing the grasp in PyBullet"):
            outcome = execute_grasp(chosen.scene, chosen.problem.robot, result.trajectory)
        rpy = outcome.grasp_rpy
        report |= {
            "success": outcome.held, "lift_m": round(outcome.lift_m, 5), "score": round(g.score, 5),
            "grasp_pose": {"position": np.round(g.position, 5).tolist(), "rpy": np.round(rpy, 5).tolist(),
                           "frame": "root", "approach": np.round(g.approach, 5).tolist()},
            "execution": outcome.report(), "reach": reach,
            "reason": outcome.reason(),
        }
        frames = outcome.records["reach"].overlay_frames + outcome.records["lift"].overlay_frames
        masks = outcome.records["reach"].overlay_masks + outcome.records["lift"].overlay_masks
        verdict = "held" if outcome.held else "NOT held"
        title = f"{scene.name}: {scene.target.object} {verdict}, lifted {outcome.lift_m * 100:.1f} cm"
        files["overlay"] = str(figures.save_overlay(out / "overlay.png", frames, masks, title=title))
        files["gif"] = str(figures.save_gif(out / "grasp.gif", [f for r in outcome.records.values()
                                                                 for f in r.frames]))
    report["files"] = files
    write_json(out / "grasp_report.json", report)
    return report


@app.command("grasp")
def grasp_cmd(
    scene: Annotated[Path, typer.Argument(help="scene YAML file (with target.object) or a packaged scene's "
                                               "name")],
    out: Annotated[Path, typer.Option(help="output directory")] = Path("out/grasp"),
    candidates: Annotated[int, typer.Option(help="at most this many grasps planned, best first")] = 5,
    scorer: Annotated[str, typer.Option(help="rank the candidates by the learned scorer or the analytic "
                                             "baseline")] = "learned",
    model: Annotated[Path | None, typer.Option(help="the learned scorer's model file (default: the one "
                                                    "shipped with the package)")] = None,
    demos: Annotated[list[Path] | None, typer.Option(help="human reach demonstrations: the reach "
                                                          "imitates them (a demo prior)")] = None,
    known_geometry: Annotated[bool, typer.Option(
        "--known-geometry", help="make the candidates on the scene's exact shape of the object, not on what "
                                 "the depth camera sees")] = False,
) -> None:
    """Grasp the scene's object: see it with the depth camera (or take its known geometry),
    choose a grasp (the learned scorer, or the analytic one), plan the reach and approach,
    close the iCub's mk3 hand in PyBullet, lift 10 cm, hold 2 s. Exit 0 when the object is
    held, 1 when not (or no grasp verified), 2 on bad input."""
    with _bad_input_exits():
        _require("sim", "grasp")
        if scorer not in ("learned", "analytic"):
            raise PlannerInputError(f"one of learned, analytic; got {scorer!r}", field="--scorer")
        scene = _scene_file(scene)
        sc = _load(scene)
        if sc.target.object is None:
            raise PlannerInputError("a grasp needs target.object, the obstacle to grasp", file=str(scene),
                                    field="target.object")
        if not 1 <= candidates <= 50:
            raise PlannerInputError(f"must be 1-50, got {candidates}", field="--candidates")
        if demos:
            _require("imitation", "grasp --demos")
        learned = None
        if scorer == "learned":
            _require("grasp", "grasp --scorer learned")
            from factorgraph_planner.learning.grasp_scorer import GraspScorer

            learned = GraspScorer.load(model)
        prepare_outputs(out, GRASP_OUTPUTS, [scene, *(demos or [])])
        if not known_geometry:
            _require("perception", "grasp (without --known-geometry)")
        report = grasp_object(sc, out, candidates, scorer=learned, demos=demos,
                              known_geometry=known_geometry)
    ok = report["success"]
    lift = report["lift_m"]
    console.print(f"[{'green' if ok else 'red'}]{'held' if ok else 'NOT held'}[/] {report['object']}: "
                  + ("" if lift is None else f"lifted {lift * 100:.1f} cm, ")
                  + f"{report['candidates_tried']} of {report['candidates']} candidates planned in "
                  f"{report['selection_time_s']:.2f} s")
    if not ok:
        console.print("reason:", escape(str(report["reason"])))
    console.print(f"wrote {', '.join([*report['files'].values(), str(out / 'grasp_report.json')])}")
    raise typer.Exit(0 if ok else 1)


@app.command("simulate")
def simulate_cmd(
    scene: Annotated[Path, typer.Argument(help="scene YAML file, or a packaged scene's name")],
    trajectory: Annotated[Path, typer.Option(help="trajectory.npz from `fgplan plan`")],
    out: Annotated[Path, typer.Option(help="output directory")] = Path("out/sim"),
) -> None:
    """Execute a planned trajectory in PyBullet; write the report and the pictures."""
    with _bad_input_exits():
        scene = _scene_file(scene)
        _require("sim", "simulate")
        sc = _load(scene)
        prepare_outputs(out, SIM_OUTPUTS, [scene, trajectory])
        report = simulate_trajectory(sc, trajectory, out)
    _print_sim(report)
    raise typer.Exit(0 if report["success"] else 1)


def risk_of_trajectory(scene, trajectory_path: Path, out: Path, worlds: int = 1000, seed: int = 0) -> dict:
    """Sample `worlds` worlds of `scene`'s uncertain obstacles (their `position_std`, the
    perceived models' covariances), test
    the trajectory in `trajectory_path` in each exactly (`geometry.risk.sample_contacts`),
    write risk.json into `out` and return it."""
    from factorgraph_planner.geometry.risk import sample_contacts, uncertain_obstacles
    from factorgraph_planner.perception.pipeline import scene_world

    traj, robot = _executable_trajectory(scene, trajectory_path)
    with console.status(f"testing the trajectory in {worlds} sampled worlds"):
        world = scene_world(scene, robot)
        uncertain = uncertain_obstacles(world)
        if not uncertain:
            raise PlannerInputError("no obstacle has a position_std (nor a point cloud, whose models "
                                    "have their sensor's): there is no uncertainty to sample",
                                    file=scene.source_file, field="obstacles")
        t0 = time.perf_counter()
        estimate = sample_contacts(world, traj.q, worlds, seed)
        elapsed = time.perf_counter() - t0
    delta = scene.planning.collision_risk
    report = estimate.as_dict() | {
        "scene": scene.name, "trajectory": str(trajectory_path), "uncertain_obstacles": uncertain,
        "collision_risk": delta, "time_s": elapsed,
        "within_risk": None if delta is None else estimate.fraction <= delta,
    }
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "risk.json", report)
    return report


@app.command("risk")
def risk_cmd(
    scene: Annotated[Path, typer.Argument(help="scene YAML file, or a packaged scene's name")],
    trajectory: Annotated[Path, typer.Option(help="trajectory.npz from `fgplan plan`")],
    worlds: Annotated[int, typer.Option(min=1, max=1_000_000, help="worlds to sample")] = 1000,
    seed: Annotated[int, typer.Option(help="seed of the sampled worlds")] = 0,
    out: Annotated[Path, typer.Option(help="output directory")] = Path("out/risk"),
) -> None:
    """The fraction of sampled worlds (obstacles moved by their position_std) in which the
    trajectory touches an obstacle, with its 95 % interval; exit 1 when it exceeds the
    scene's planning.collision_risk."""
    with _bad_input_exits():
        scene = _scene_file(scene)
        sc = _load(scene)
        prepare_outputs(out, RISK_OUTPUTS, [scene, trajectory])
        report = risk_of_trajectory(sc, trajectory, out, worlds, seed)
    lo, hi = report["interval_95"]
    console.print(f"contact in {report['contacts']} of {report['worlds'] - report['start_contacts']} worlds: "
                  f"{100 * report['contact_fraction']:.2f} % "
                  f"(95 % interval {100 * lo:.2f}-{100 * hi:.2f} %); "
                  f"{report['start_contacts']} more worlds touch at the start, counted apart")
    delta = report["collision_risk"]
    if delta is not None:
        verdict = "within" if report["within_risk"] else "[red]ABOVE[/]"
        console.print(f"{verdict} the scene's collision_risk {100 * delta:.2f} %")
    console.print(f"report: {out / 'risk.json'}")
    raise typer.Exit(1 if report["within_risk"] is False else 0)


def _viewer(scene, trajectory_path: Path, port: int = 0, react: dict | None = None):
    """A PlanViewer of the trajectory in `trajectory_path` planned for `scene`; with a
    reactive run's report (`react`), its event and switch times on the slider, the
    obstacles its events added, from their time on, and those its events move where they
    are at each step (`geometry.motion.Truth`)."""
    from factorgraph_planner.perception.pipeline import scene_world
    from factorgraph_planner.planning.viewer import PlanViewer
    from factorgraph_planner.robot.spheres import fit_body_spheres

    traj, robot = _executable_trajectory(scene, trajectory_path)
    world = scene_world(scene, robot)
    marks, appearing, positions = [], [], None
    if react is not None:
        from factorgraph_planner.scene import EventSpec

        for r in react.get("reactions", []):
            marks += [(r["t_event"], f"event: {r['change']}"), (r["t_switch"], f"switch ({r['method']})")]
        evs = sorted((EventSpec.model_validate(raw) for raw in react.get("events", [])), key=lambda e: e.t)
        for i, ev in enumerate(evs):
            if ev.add is not None:  # shown from its time until an event removes it
                gone = next((e.t for e in evs[i + 1:] if e.remove == ev.add.name), float("inf"))
                appearing.append((ev.t, ev.add, gone))
        if any(ev.move is not None for ev in evs):
            positions = _moving_positions(scene, evs)
    samples = trajectory_path.parent / "posterior_samples.npz"  # `fgplan plan` writes it beside the plan
    sampled_hands = _read_hand_samples(samples) if samples.is_file() and react is None else None
    return PlanViewer(scene, robot, traj, world=world, spheres=fit_body_spheres(robot), port=port,
                      marks=marks, appearing=appearing, sampled_hands=sampled_hands,
                      obstacle_positions=positions)


def _moving_positions(scene, events):
    """{name: root-frame centre (m)} at time t (s) of the obstacles `events` move, as a
    function of t (`geometry.motion.Truth`: where each is then)."""
    import numpy as np

    from factorgraph_planner.geometry.motion import Truth

    truth = Truth(scene, events)
    moving = {name for name, _ in truth.motions()}

    def positions(t: float) -> dict:
        return {o.name: np.asarray(o.position, float) for o in truth.obstacles_at(t) if o.name in moving}

    return positions


def _read_hand_samples(path: Path):
    """The posterior's sampled hand paths (S, M, 3) of posterior_samples.npz; the input error
    naming the file when it is not such an array."""
    import numpy as np

    try:
        with np.load(path, allow_pickle=False) as data:
            hand = np.asarray(data["hand"], float)
    except (OSError, ValueError, KeyError) as exc:
        raise PlannerInputError(f"not a posterior sample file ({exc})", file=str(path)) from None
    if hand.ndim != 3 or hand.shape[1] < 2 or hand.shape[2] != 3 or not np.isfinite(hand).all():
        raise PlannerInputError(f"hand paths of shape {hand.shape}, expected (samples, steps, 3), finite",
                                file=str(path))
    return hand


def save_recording(scene, trajectory_path: Path, out: Path, react: dict | None = None) -> Path:
    """Write the viewer's recording (`.viser`) of a planned (or a reactive run's executed)
    trajectory."""
    viewer = _viewer(scene, trajectory_path, react=react)
    try:
        return viewer.save(out)
    finally:
        viewer.close()


@app.command("view")
def view_cmd(
    plan_dir: Annotated[Path, typer.Argument(help="a plan's output folder (trajectory.npz, report.json) or a "
                                                  "reactive run's (executed.npz, react_report.json)")],
    scene: Annotated[Path | None, typer.Option(help="the scene (default: the one report.json names)")] = None,
    save: Annotated[Path | None, typer.Option(help="write a recording (.viser) for viser's static client, "
                                                   "then exit")] = None,
    port: Annotated[int, typer.Option(help="the viewer's port (0: a free one)")] = 8080,
) -> None:
    """Show a plan in an interactive 3D viewer in the browser (viser): the robot under a
    time slider, obstacles, target, hand path, body spheres, clearance; or save a recording."""
    import json

    with _bad_input_exits():
        if not 0 <= port <= 65535:
            raise PlannerInputError(f"a TCP port is 0-65535 (0: a free one), got {port}", field="--port")
        _require("viz", "view")
        reactive = (plan_dir / "executed.npz").is_file() and not (plan_dir / "trajectory.npz").is_file()
        trajectory = plan_dir / ("executed.npz" if reactive else "trajectory.npz")
        report = plan_dir / ("react_report.json" if reactive else "report.json")
        if not trajectory.is_file():
            raise PlannerInputError("no trajectory.npz or executed.npz here (give the folder `fgplan plan "
                                    "--out` or `fgplan react --out` wrote)", file=str(plan_dir))
        try:
            written = json.loads(report.read_text()) if report.is_file() else {}
        except (ValueError, UnicodeDecodeError) as exc:
            raise PlannerInputError(f"not JSON ({exc})", file=str(report)) from None
        if scene is None:
            if not isinstance(written, dict) or not written.get("scene_file"):
                raise PlannerInputError(f"{report.name} names no scene file: give --scene", file=str(report))
            scene = Path(written["scene_file"])
        sc = _load(scene)
        react = written if reactive and isinstance(written, dict) else None
        if save is not None:
            prepare_output_file(save, [scene, trajectory], option="--save")
            console.print(f"wrote {save_recording(sc, trajectory, save, react=react)}")
            return
        viewer = _viewer(sc, trajectory, port=port, react=react)
    console.print(f"viewer at http://127.0.0.1:{viewer.port} (Ctrl-C to stop)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        viewer.close()


@app.command("grasp-train")
def grasp_train_cmd(
    trials: Annotated[int, typer.Option(help="grasp trials to run (PyBullet, the hand alone)")] = 200,
    out: Annotated[Path, typer.Option(help="the model file to write (.npz: the trials; a .json beside "
                                           "it says how it was made)")] = Path("out/grasp_scorer.npz"),
    workers: Annotated[int, typer.Option(help="Ray worker processes of a local Ray")] = 2,
    address: Annotated[str | None, typer.Option(help="join the Ray cluster at this address instead")] = None,
    seed: Annotated[int, typer.Option(help="the generator of the training scenes")] = 20261226,
) -> None:
    """Train the learned grasp scorer: random object scenes, each candidate tried in PyBullet
    (close, lift 10 cm, hold 2 s) as Ray tasks, the k-nearest-neighbour regression fit on
    the outcomes and its AUC measured on held-out scenes' trials. Exit 2 on bad input."""
    import sys

    from rich.progress import Progress

    with _bad_input_exits():
        _require("grasp", "grasp-train")
        _require("sim", "grasp-train")
        if not 1 <= trials <= 100_000:
            raise PlannerInputError(f"must be 1-100000, got {trials}", field="--trials")
        if not 1 <= workers <= 256:
            raise PlannerInputError(f"must be 1-256, got {workers}", field="--workers")
        prepare_output_file(out, [], option="--out")
        from factorgraph_planner.evaluation.grasp_training import train_scorer

        command = " ".join(["fgplan", *sys.argv[1:]]) if sys.argv[1:2] == ["grasp-train"] else (
            f"fgplan grasp-train --trials {trials} --seed {seed}")
        with Progress(console=console, transient=True) as bar:
            task = bar.add_task("grasp trials", total=trials)
            scorer, figures = train_scorer(trials, workers, address, seed,
                                           progress=lambda done, total: bar.update(task, completed=done),
                                           command=command)
        scorer.save(out)
        write_json(out.with_suffix(".json"), figures)
    auc = figures["held_out_auc"]
    console.print(f"{figures['trials']} trials ({figures['held']} held) in "
                  f"{figures['trials_wall_time_s']:.0f} s ({figures['trials_per_s']:.2f} a second), "
                  "held-out AUC "
                  + ("not measured (too few scenes)" if auc is None else f"{auc:.3f}"))
    console.print(f"wrote {out}, {out.with_suffix('.json')}")


@app.command("scenes")
def scenes_cmd() -> None:
    """List the scenes shipped with the package (any command takes one by its name)."""
    from factorgraph_planner.paths import SCENES_DIR, packaged_scenes

    with _bad_input_exits():
        for name in packaged_scenes():
            sc = _load(SCENES_DIR / f"{name}.yaml")
            about = " ".join((sc.description or "").split())
            typer.echo(f"{name:28s} {about[:90] + ('...' if len(about) > 90 else '')}")


@app.command()
def show(scene: Annotated[Path, typer.Argument(help="scene YAML file, or a packaged scene's name")]) -> None:
    """Print the scene, the robot summary and the start clearance."""
    import numpy as np

    from factorgraph_planner.perception.pipeline import scene_world
    from factorgraph_planner.robot.model import Robot

    with _bad_input_exits():
        sc = _load(scene)
        robot = Robot.from_spec(sc.robot, sc.source)
        world = scene_world(sc, robot)
        world.validate_start()
        d, link, obs = world.start_clearance()
    target = f"grasp {sc.target.object}" if sc.target.object else f"target {list(sc.target.position)}"
    console.print(f"scene {sc.name}: {len(sc.obstacles)} obstacles, {target}")
    console.print(robot.summary())
    hand = robot.frame_position(np.asarray(sc.robot.start))
    console.print(
        f"start: {robot.end_effector} at {np.round(hand, 3).tolist()} m; "
        f"clearance {d * 100:.2f} cm ({link} to {obs})"
    )


@app.command()
def demo(out: Annotated[Path, typer.Option(help="output directory")] = Path("out/demo")) -> None:
    """The main job on the seed scene: plan it, simulate it, and the same without the
    obstacle family (the seed's Fig. 6 ablation); reports and pictures into OUT."""
    from factorgraph_planner.extras import has_extra
    from factorgraph_planner.paths import SCENES_DIR

    scene_path = SCENES_DIR / "icub_table_reach.yaml"
    t0 = time.perf_counter()
    with _bad_input_exits():
        _require("sim", "demo")
    show(scene_path)
    with _bad_input_exits(), _figure_drawer() as drawer:
        sc = _load(scene_path)
        prepare_outputs(out, PLAN_OUTPUTS + SIM_OUTPUTS + VIEW_OUTPUTS)
        prepare_outputs(out / "no_obstacles", PLAN_OUTPUTS + SIM_OUTPUTS, option="--out (its no_obstacles/)")
        report = plan_scene(sc, out, drawer=drawer)
        _print_report(report, out)
        _print_sim(simulate_trajectory(sc, out / "trajectory.npz", out, label="plan"))
        if has_extra("viz"):
            with console.status("recording the plan for the viewer"):
                recording = save_recording(sc, out / "trajectory.npz", out / "plan.viser")
            console.print(f"  viewer recording: {recording} (fgplan view {out} for the live view)")
        ablation = out / "no_obstacles"
        console.print("[bold]ablation[/bold]: the same reach without the obstacle family")
        ab = plan_scene(sc, ablation, no_obstacles=True, drawer=drawer)
        _print_report(ab, ablation)
        _print_sim(simulate_trajectory(sc, ablation / "trajectory.npz", ablation, label="no obstacles"))
    console.print(f"demo done in {time.perf_counter() - t0:.1f} s; outputs in {out.resolve()}")
    raise typer.Exit(0 if report["success"] else 1)
