"""Pictures of plans and simulations: a multi-frame overlay PNG (like the seed's Fig. 5),
an animated GIF, and joint trajectories against their limits (matplotlib, no display)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from factorgraph_planner.extras import load
from factorgraph_planner.outputs import atomic_path
from factorgraph_planner.sim.figure_jobs import (
    CLEARANCE_SAMPLES,
    ClearanceFigure,
    LimitsFigure,
    PosteriorFigure,
)

if TYPE_CHECKING:  # a figure helper process draws without loading the robot's libraries
    from factorgraph_planner.robot.model import Robot
    from factorgraph_planner.trajectory import Trajectory

imageio = load("viz", "imageio.v2", "figures")
# figures are drawn on matplotlib's Figure itself, never through pyplot (no GUI backend, no
# global figure registry, nothing to close)
Figure = load("viz", "matplotlib.figure", "figures").Figure
matplotlib = load("viz", "matplotlib", "figures")


@dataclass(frozen=True)
class Margins:
    """A figure's fixed layout: the space around its axes in inches (left, right, bottom,
    top; top includes the title) and between them (`hspace`, `wspace`: fractions of an
    axes' height and width). Cheaper than matplotlib's tight layout, which draws the figure
    once more to measure its labels: half of a small figure's time."""

    left: float = 0.75
    right: float = 0.2
    bottom: float = 0.5
    top: float = 0.75
    hspace: float = 0.3
    wspace: float = 0.2

    def apply(self, fig) -> None:
        """Set `fig`'s subplot parameters to these margins."""
        w, h = fig.get_size_inches()
        fig.subplots_adjust(left=self.left / w, right=1 - self.right / w, bottom=self.bottom / h,
                            top=1 - self.top / h, hspace=self.hspace, wspace=self.wspace)


def overlay(frames: list[np.ndarray], masks: list[np.ndarray], background: int = 0) -> np.ndarray:
    """One image with the robot of every frame blended in, later frames more opaque, over
    frame `background` (the last one, -1, shows obstacles that appeared during the run)."""
    out = frames[background].astype(float)
    n = len(frames)
    for i, (img, mask) in enumerate(zip(frames, masks)):
        alpha = 0.3 + 0.7 * (i / max(n - 1, 1))
        out[mask] = alpha * img[mask] + (1 - alpha) * out[mask]
    # the last frame's robot fully on top
    out[masks[-1]] = frames[-1][masks[-1]]
    return out.clip(0, 255).astype(np.uint8)


def save_overlay(path: Path, frames, masks, title: str | None = None, background: int = 0,
                 hand_px: np.ndarray | None = None, target_px: np.ndarray | None = None) -> Path:
    """Write the overlay PNG (with an optional title bar), the hand's path drawn over it
    (`hand_px` (N, 2) image pixels, x right, y down) and the target ringed (`target_px`
    (2,)), so neither hides under the robot."""
    img = overlay(frames, masks, background)
    bar = 35 if title else 0
    fig = Figure(figsize=(img.shape[1] / 100, (img.shape[0] + bar) / 100), dpi=100)
    ax = fig.add_axes([0, 0, 1, img.shape[0] / (img.shape[0] + bar)])
    ax.imshow(img)
    if hand_px is not None and len(hand_px):
        ax.plot(hand_px[:, 0], hand_px[:, 1], color="#1f4fd8", lw=1.6, label="hand path")
        ax.plot(*hand_px[-1], "o", color="#1f4fd8", ms=3)
    if target_px is not None and np.all(np.isfinite(target_px)):
        ax.plot(*target_px, "o", mfc="none", mec="red", mew=1.8, ms=9, label="target")
    if hand_px is not None or target_px is not None:
        ax.legend(fontsize=7, loc="lower right", framealpha=0.8)
    ax.set_xlim(0, img.shape[1])
    ax.set_ylim(img.shape[0], 0)
    ax.axis("off")
    if title:
        fig.suptitle(title, fontsize=9, y=0.99)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    return path


def _save_figure(fig, path: Path, title: str | None = None, dpi: int = 90, margins: Margins | None = None
                 ) -> Path:
    """Title (if any), the layout (`margins`, else matplotlib's tight layout), write `path`."""
    if title:
        fig.suptitle(title, fontsize=10)
    if margins is None:
        fig.tight_layout()
    else:
        margins.apply(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
    return path


def save_gif(path: Path, frames: list[np.ndarray], fps: float = 8.0) -> Path:
    """Write an animated GIF of the frames (looping)."""
    with atomic_path(path) as tmp:
        imageio.mimsave(tmp, frames, duration=1000.0 / fps, loop=0)
    return path


def save_joint_plot(
    path: Path, robot: Robot, planned: Trajectory, measured: np.ndarray | None = None
) -> Path:
    """Joint angles over time (rad) with their limits; the simulated ones dashed."""
    n = robot.nq
    cols = 2
    rows = int(np.ceil(n / cols))
    fig = Figure(figsize=(10, 1.8 * rows))
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False)
    for j, ax in enumerate(axes.ravel()):
        if j >= n:
            ax.axis("off")
            continue
        ax.plot(planned.t, planned.q[:, j], label="planned", color="C0")
        if measured is not None:
            ax.plot(planned.t, measured[:, j], "--", label="simulated", color="C1")
        ax.axhline(robot.lower[j], color="k", lw=0.8, ls=":")
        ax.axhline(robot.upper[j], color="k", lw=0.8, ls=":")
        ax.set_title(robot.joint_names[j], fontsize=8)
        ax.tick_params(labelsize=7)
    axes.ravel()[0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)", fontsize=8)
    fig.supylabel("joint angle (rad); dotted: limits", fontsize=8)
    return _save_figure(fig, path, margins=Margins(left=0.8, top=0.35, hspace=0.45, wspace=0.15))


def save_limits_plot(
    path: Path, robot: Robot, planned: Trajectory, dynamics, title: str | None = None,
    acceleration_enforced: bool = True,
) -> Path:
    """Velocity, acceleration and joint torque of every joint over time, each as a fraction
    of its limit (|qd| / velocity limit, |qdd| / acceleration limit, |tau| / torque limit;
    1 is the limit), as the kinodynamic check measures them (`LimitsFigure.of_plan`).
    Without `acceleration_enforced` (`World.acceleration_enforced`) the acceleration panel
    says its limit was only reported."""
    return draw_limits(LimitsFigure.of_plan(robot, planned, dynamics, title, acceleration_enforced), path)


def draw_limits(figure: LimitsFigure, path: Path) -> Path:
    """Write limits.png of `figure`: one panel per quantity, a line per joint (its limit in
    the legend), the limit as a dotted line at 1."""
    fig = Figure(figsize=(9, 7.5))
    axes = fig.subplots(len(figure.panels), 1, sharex=True)
    for ax, panel in zip(axes, figure.panels):
        for j, name in enumerate(figure.joint_names):
            ax.plot(figure.t, panel.ratio[:, j], lw=1.0, color=f"C{j % 10}", ls="-" if j < 10 else "--",
                    label=f"{name} ({panel.limit[j]:.3g} {panel.unit})")
        ax.axhline(1.0, color="k", lw=1.0, ls=":")
        peak = panel.ratio.max(initial=0.0)
        ax.set_ylim(0.0, max(1.1, 1.05 * peak))
        ax.set_ylabel(f"|{panel.what}| / limit", fontsize=8)
        note = "" if panel.what != "acceleration" or figure.acceleration_enforced else (
            " (reported, not enforced: the constant-velocity prior without robot.acceleration_limit)")
        ax.set_title(f"{panel.what}: peak {peak:.2f} x its limit{note}", fontsize=9)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=6, ncol=2, loc="upper right", title="joint (its limit)", title_fontsize=6)
    axes[-1].set_xlabel("t (s)", fontsize=8)
    return _save_figure(fig, path, figure.title, margins=Margins(top=0.75 if figure.title else 0.4))


def save_clearance_plot(path: Path, world, planned: Trajectory, clearance: float, title: str | None = None,
                        samples: int = CLEARANCE_SAMPLES) -> Path:
    """Each obstacle's smallest distance to the robot over time (cm, the exact meshes,
    `World.clearance_profile`, at `samples` evenly spread configurations), the required
    `clearance` (m) as a dotted line, and shaded where a distance is below it or the robot
    touches itself (`ClearanceFigure.of_plan`)."""
    return draw_clearance(ClearanceFigure.of_plan(world, planned, clearance, title, samples), path)


def draw_clearance(figure: ClearanceFigure, path: Path) -> Path:
    """Write clearance.png of `figure`: a line per obstacle (cm), the required clearance
    dotted, steps below it shaded red and self-contact purple."""
    t, distances, clearance = figure.t, figure.distances, figure.clearance
    fig = Figure(figsize=(9, 4))
    ax = fig.subplots()
    for k, name in enumerate(figure.obstacle_names):
        ax.plot(t, 100 * distances[:, k], lw=1.2, label=name)
    ax.axhline(100 * clearance, color="k", lw=1.0, ls=":",
               label=f"required clearance {100 * clearance:.1f} cm")
    low = (distances < clearance).any(axis=1) if len(figure.obstacle_names) else np.zeros(len(t), bool)
    step = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    shaded = ((low, "red", "below the clearance"), (figure.self_contact, "purple", "self-contact"))
    for mask, colour, what in shaded:
        for j, tj in enumerate(t[mask]):
            ax.axvspan(tj - step / 2, tj + step / 2, color=colour, alpha=0.2, lw=0,
                       label=what if j == 0 else None)
    ax.set_xlabel("t (s)", fontsize=8)
    ax.set_ylabel("smallest distance to the robot (cm)", fontsize=8)
    least = f"min {100 * distances.min():.2f} cm" if distances.size else "no obstacles"
    ax.set_title(f"exact clearance at {len(t)} of {figure.steps} steps: {least}", fontsize=9)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7, loc="upper right")
    return _save_figure(fig, path, figure.title, margins=Margins(left=0.6, top=0.65 if figure.title else 0.4))


def draw_posterior(figure: PosteriorFigure, path: Path) -> Path:
    """Write posterior.png of `figure`: each joint's mean with its +-2 sigma band (rad), the
    hand's standard deviation over time (mm), and the plan's hand path seen from above with
    the hand paths of trajectories drawn from the posterior."""
    fig = Figure(figsize=(13, 4))
    ax_q, ax_h, ax_p = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1.4, 1.0, 1.0]})
    colours = [f"C{j % 10}" for j in range(len(figure.joint_names))]
    for j, name in enumerate(figure.joint_names):
        mean, band = figure.q[:, j], 2 * figure.q_std[:, j]
        ax_q.plot(figure.t, mean, lw=1.0, color=colours[j], label=name)
        ax_q.fill_between(figure.t, mean - band, mean + band, color=colours[j], alpha=0.12, lw=0)
    ax_q.set_xlabel("t (s)", fontsize=8)
    ax_q.set_ylabel("joint mean and +-2 sigma (rad)", fontsize=8)
    ax_q.legend(fontsize=6, ncol=2, loc="upper left")
    ax_h.plot(figure.t, 1000 * figure.hand_std, color="k", lw=1.2)
    ax_h.set_ylim(bottom=0)
    ax_h.set_xlabel("t (s)", fontsize=8)
    ax_h.set_ylabel("hand position sigma, largest direction (mm)", fontsize=8)
    ax_h.set_title(f"end {1000 * figure.hand_std[-1]:.2f} mm, max {1000 * figure.hand_std.max():.1f} mm",
                   fontsize=9)
    for k, path_k in enumerate(figure.sampled_hands):
        ax_p.plot(100 * path_k[:, 0], 100 * path_k[:, 1], lw=0.6, color="C0", alpha=0.35,
                  label="drawn from the posterior" if k == 0 else None)
    ax_p.plot(100 * figure.hand[:, 0], 100 * figure.hand[:, 1], lw=1.6, color="k", label="the plan (MAP)")
    ax_p.set_xlabel("x (cm, root frame)", fontsize=8)
    ax_p.set_ylabel("y (cm)", fontsize=8)
    ax_p.set_aspect("equal", adjustable="datalim")
    ax_p.set_title(f"hand paths from above ({len(figure.sampled_hands)} samples)", fontsize=9)
    ax_p.legend(fontsize=7, loc="best")
    for ax in (ax_q, ax_h, ax_p):
        ax.tick_params(labelsize=7)
    return _save_figure(fig, path, figure.title, margins=Margins(left=0.6, top=0.65 if figure.title else 0.4))


def draw(job: LimitsFigure | ClearanceFigure | PosteriorFigure, path: Path) -> Path:
    """Write the figure `job` describes to `path` (PNG)."""
    drawers = {LimitsFigure: draw_limits, ClearanceFigure: draw_clearance, PosteriorFigure: draw_posterior}
    if type(job) not in drawers:
        raise TypeError(f"no figure is drawn from a {type(job).__name__}")
    return drawers[type(job)](job, Path(path))


def save_latency_plot(path: Path, frames: list[dict], title: str | None = None) -> Path:
    """The sensing loop's latency per camera frame (ms, `sim.sensing.FrameRecord.as_dict()`
    rows): the perception's time of every frame, and for the frames that changed the plan
    their perception, update and check stacked, against the 20 ms (median) and 40 ms (p95)
    goals; the simulator's rendering (not counted) in grey."""
    fig = Figure(figsize=(10, 4))
    ax = fig.subplots()
    t = np.array([f["t"] for f in frames])
    ax.plot(t, [1e3 * f["render_s"] for f in frames], color="0.75", lw=0.8, label="rendering (not counted)")
    ax.plot(t, [1e3 * f["perception_s"] for f in frames], color="C0", lw=1.0, marker=".", ms=3,
            label="perception")
    changed = [f for f in frames if f["update_s"] is not None]
    if changed:
        tc = np.array([f["t"] for f in changed])
        width = max(float(np.median(np.diff(t))) if len(t) > 1 else 0.03, 0.01) * 0.8
        bottom = np.zeros(len(changed))
        for key, colour, label in (("perception_s", "C0", None), ("update_s", "C1", "iSAM2 update"),
                                   ("check_s", "C2", "exact check")):
            h = np.array([1e3 * f[key] for f in changed])
            ax.bar(tc, h, width, bottom=bottom, color=colour, label=label, alpha=0.9)
            bottom += h
    for level, style, what in ((20, "--", "median"), (40, ":", "p95")):
        ax.axhline(level, color="k", lw=0.8, ls=style, label=f"{level} ms goal ({what})")
    ax.set_xlabel("t (s)", fontsize=8)
    ax.set_ylabel("from the image to the new plan (ms)", fontsize=8)
    ax.set_title(f"{len(frames)} frames, {len(changed)} changed the plan", fontsize=9)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7, loc="upper right")
    return _save_figure(fig, path, title, margins=Margins(left=0.6, top=0.65 if title else 0.4))


def save_obstacle_track(path: Path, t: np.ndarray, hand: np.ndarray, tracks: dict[str, np.ndarray],
                        frames: list[dict], title: str | None = None) -> Path:
    """The reactive run from above (root x, y, m): the executed hand path `hand` (N, 3) at
    times t (N,) coloured by time, each changing obstacle's true centre over the same times
    (`tracks`: name -> (N, 3), NaN while it is not there) and the boxes the camera handed to
    the planner (`FrameRecord.handed` of `frames`), outlined in the colour of their time."""
    from matplotlib import colormaps
    from matplotlib.patches import Rectangle

    fig = Figure(figsize=(6.5, 5.5))
    ax = fig.subplots()
    cmap, span = colormaps["viridis"], max(float(t[-1] - t[0]), 1e-9)
    colour = lambda when: cmap((when - t[0]) / span)  # noqa: E731
    ax.scatter(hand[:, 0], hand[:, 1], c=t, cmap=cmap, s=4, label="hand (executed)")
    for name, xyz in tracks.items():
        there = np.isfinite(xyz[:, 0])
        ax.plot(xyz[there, 0], xyz[there, 1], color="C3", lw=2.0, alpha=0.8)
        if there.any():
            ax.annotate(name, xyz[there][-1, :2], fontsize=6, color="C3")
    boxes = [(f["t"], b) for f in frames for b in (f.get("handed") or [])]
    for when, (_, centre, size) in boxes:
        corner = (centre[0] - size[0] / 2, centre[1] - size[1] / 2)
        ax.add_patch(Rectangle(corner, size[0], size[1], fill=False, lw=0.7, ec=colour(when), alpha=0.8))
    ax.plot([], [], color="C3", lw=2.0, label="obstacles (true centre)")
    ax.plot([], [], color="0.4", lw=0.7, label=f"{len(boxes)} boxes handed to the planner")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m, root)", fontsize=8)
    ax.set_ylabel("y (m, root)", fontsize=8)
    ax.set_title(f"from above, colour: time 0-{span:.1f} s", fontsize=9)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7, loc="best")
    return _save_figure(fig, path, title, margins=Margins(left=0.6, top=0.65 if title else 0.4))


def warm_up() -> None:
    """Draw a small throwaway figure (lines, a legend, a title, PNG into memory), so that
    the fonts and matplotlib's caches are loaded before the first real figure."""
    import io

    fig = Figure(figsize=(2, 1.5))
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1], label="a")
    ax.axhline(0.5, ls=":")
    ax.axvspan(0.2, 0.3, alpha=0.2)
    ax.set_title("warm-up", fontsize=9)
    ax.legend(fontsize=6)
    fig.suptitle("warm-up", fontsize=10)
    fig.savefig(io.BytesIO(), format="png", dpi=90)


def save_perception_plot(path: Path, perception, title: str | None = None, max_points: int = 6000) -> Path:
    """The perceived models over the cloud (root frame, metres): every point grey, the
    table's inliers brown, each object's points in its own colour, the models' meshes
    translucent. Two views: from the camera's side and from above."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    seg, models = perception.segmentation, perception.models
    pts = perception.cloud.in_root()
    lo, hi = seg.table_points.min(axis=0) - 0.25, seg.table_points.max(axis=0) + 0.25
    pts = pts[np.all((pts >= lo) & (pts <= hi), axis=1)]
    rng = np.random.default_rng(0)
    if len(pts) > max_points:
        pts = pts[rng.choice(len(pts), max_points, replace=False)]
    cam = perception.cloud.root_T_camera[:3, 3]
    azim = float(np.degrees(np.arctan2(cam[1] - pts[:, 1].mean(), cam[0] - pts[:, 0].mean())))
    fig = Figure(figsize=(11, 5))
    colours = matplotlib.colormaps["tab10"](np.arange(10))
    for k, (elev, az) in enumerate([(25, azim), (85, azim)]):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        ax.scatter(*pts.T, s=0.3, c="0.7")
        ax.scatter(*seg.table_points[::3].T, s=0.5, c="#8c5a2b")
        for i, obj in enumerate(seg.objects):
            ax.scatter(*obj.T, s=2, color=colours[i % 10])
        for i, mesh in enumerate(models.meshes):
            colour = "#8c5a2b" if i == 0 else colours[(i - 1) % 10]
            poly = Poly3DCollection(mesh.triangles, alpha=0.18, facecolor=colour, edgecolor="none")
            ax.add_collection3d(poly)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(hi - lo)
        ax.view_init(elev=elev, azim=az)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
    fig.suptitle(title or f"{len(seg.objects)} objects on the table; models: {', '.join(models.names)}")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    return path


def save_hand_paths_plot(
    path: Path,
    paths: dict[str, np.ndarray],
    balls: list[tuple[np.ndarray, float]] = (),
    title: str | None = None,
) -> Path:
    """Hand paths (each (m, 3), root frame, m) seen from above (x-y) and from the side
    (x-z), with spherical obstacles (centre, radius) drawn as circles."""
    fig = Figure(figsize=(10, 4.2))
    axes = fig.subplots(1, 2)
    for ax, (i, j, names) in zip(axes, [(0, 1, "xy"), (0, 2, "xz")]):
        for k, (label, p) in enumerate(paths.items()):
            ax.plot(p[:, i], p[:, j], color=f"C{k}", label=label)
            ax.plot(p[0, i], p[0, j], "o", color=f"C{k}", ms=4)
            ax.plot(p[-1, i], p[-1, j], "*", color=f"C{k}", ms=8)
        for centre, radius in balls:
            ax.add_patch(matplotlib.patches.Circle((centre[i], centre[j]), radius, color="0.4", alpha=0.5))
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(f"{names[0]} (m)")
        ax.set_ylabel(f"{names[1]} (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    return _save_figure(fig, path, title)


def _footprint(obs, i: int, j: int):
    """An obstacle's outline in the plane of root axes (i, j) as a matplotlib patch (its
    axis-aligned extent for boxes; a circle or rectangle for spheres and cylinders)."""
    patches = matplotlib.patches
    c = np.asarray(obs.position, float)
    kind = getattr(obs, "type", "")
    if kind == "sphere":
        return patches.Circle((c[i], c[j]), obs.radius)
    if kind == "cylinder":
        if j == 2:  # seen from the side
            return patches.Rectangle((c[i] - obs.radius, c[2] - obs.length / 2), 2 * obs.radius, obs.length)
        return patches.Circle((c[i], c[j]), obs.radius)
    if kind == "box":
        from scipy.spatial.transform import Rotation

        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * 0.5
        pts = c + (corners * np.asarray(obs.size)) @ Rotation.from_euler("xyz", obs.rpy).as_matrix().T
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        return patches.Rectangle((lo[i], lo[j]), hi[i] - lo[i], hi[j] - lo[j])
    return None


def save_grasp_plot(path: Path, scene, candidates, chosen=None, title: str | None = None,
                    points: np.ndarray | None = None, score_label: str = "analytic score") -> Path:
    """The grasp candidates of the scene's object from above (x-y) and from the side (x-z),
    root frame, metres: each candidate's grasp centre and approach direction (6 cm of it,
    coloured by its score), the chosen one in red, the object and its neighbours outlined
    (the object as the candidates saw it: the primitive fitted to the camera's `points`
    (N, 3), drawn as dots, when given)."""
    fig = Figure(figsize=(9, 4.4))
    axes = fig.subplots(1, 2)
    name = scene.target.object
    obj = next(o for o in scene.obstacles if o.name == name)
    centre = np.asarray(obj.position, float)
    cmap = matplotlib.colormaps["viridis"]
    for ax, (i, j, names) in zip(axes, [(0, 1, "xy"), (0, 2, "xz")]):
        for obs in scene.obstacles:
            patch = _footprint(obs, i, j)
            if patch is None:
                continue
            own = obs.name == name
            patch.set(facecolor="#4f7fd0" if own else "0.75", alpha=0.6 if own else 0.35,
                      edgecolor="k", lw=0.6)
            ax.add_patch(patch)
        if points is not None and len(points):
            ax.plot(points[:, i], points[:, j], ".", color="k", ms=1.5, alpha=0.5, label="camera's points")
        for g in candidates:
            start = g.position - 0.06 * g.approach
            ax.annotate("", xy=(g.position[i], g.position[j]), xytext=(start[i], start[j]),
                        arrowprops={"arrowstyle": "->", "color": cmap(g.score), "lw": 1.2})
        if chosen is not None:
            start = chosen.position - 0.06 * chosen.approach
            ax.annotate("", xy=(chosen.position[i], chosen.position[j]), xytext=(start[i], start[j]),
                        arrowprops={"arrowstyle": "->", "color": "red", "lw": 2.2})
            ax.plot(chosen.position[i], chosen.position[j], "o", color="red", ms=5, label="chosen grasp")
            ax.legend(fontsize=8, loc="upper right")
        ax.set_xlim(centre[i] - 0.15, centre[i] + 0.15)
        ax.set_ylim(centre[j] - 0.15, centre[j] + 0.15)
        ax.set_aspect("equal")
        ax.set_xlabel(f"{names[0]} (m)")
        ax.set_ylabel(f"{names[1]} (m)")
        ax.grid(alpha=0.3)
    sm = matplotlib.cm.ScalarMappable(cmap=cmap, norm=matplotlib.colors.Normalize(0, 1))
    fig.colorbar(sm, ax=list(axes), label=score_label, shrink=0.8)
    return _save_figure(fig, path, title or f"{scene.name}: grasps of {name} (arrows: approach, 6 cm)",
                        margins=Margins(right=1.6, wspace=0.35))
