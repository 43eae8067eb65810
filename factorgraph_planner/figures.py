"""Pictures of plans and simulations: a multi-frame overlay PNG (like the seed's Fig. 5),
an animated GIF, and joint trajectories against their limits (matplotlib, no display)."""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from factorgraph_planner.robot import Robot  # noqa: E402
from factorgraph_planner.trajectory import Trajectory  # noqa: E402


def overlay(frames: list[np.ndarray], masks: list[np.ndarray]) -> np.ndarray:
    """One image with the robot of every frame blended in, later frames more opaque."""
    out = frames[0].astype(float)
    n = len(frames)
    for i, (img, mask) in enumerate(zip(frames, masks)):
        alpha = 0.3 + 0.7 * (i / max(n - 1, 1))
        out[mask] = alpha * img[mask] + (1 - alpha) * out[mask]
    # the last frame's robot fully on top
    out[masks[-1]] = frames[-1][masks[-1]]
    return out.clip(0, 255).astype(np.uint8)


def save_overlay(path: Path, frames, masks, title: str | None = None) -> Path:
    """Write the overlay PNG (with an optional title bar)."""
    img = overlay(frames, masks)
    if title:
        fig = plt.figure(figsize=(img.shape[1] / 100, img.shape[0] / 100 + 0.35), dpi=100)
        ax = fig.add_axes([0, 0, 1, img.shape[0] / (img.shape[0] + 35)])
        ax.imshow(img)
        ax.axis("off")
        fig.suptitle(title, fontsize=9, y=0.99)
        fig.savefig(path, dpi=100)
        plt.close(fig)
    else:
        imageio.imwrite(path, img)
    return path


def save_gif(path: Path, frames: list[np.ndarray], fps: float = 8.0) -> Path:
    """Write an animated GIF of the frames (looping)."""
    imageio.mimsave(path, frames, duration=1000.0 / fps, loop=0)
    return path


def save_joint_plot(
    path: Path, robot: Robot, planned: Trajectory, measured: np.ndarray | None = None
) -> Path:
    """Joint angles over time (rad) with their limits; the simulated ones dashed."""
    n = robot.nq
    cols = 2
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(10, 1.8 * rows), sharex=True)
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
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
