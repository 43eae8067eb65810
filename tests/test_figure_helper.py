"""The figures a plan writes, drawn in a helper process (`sim.figure_helper`) as the installed
command does, or in this process: the same pictures, errors carried back, nothing left
behind when the helper is stopped or lost."""

from __future__ import annotations

import os
import stat

import imageio.v2 as imageio
import numpy as np
import pytest

from factorgraph_planner.sim.figure_helper import FigureDrawer, FigureDrawingError
from factorgraph_planner.sim.figure_jobs import ClearanceFigure, LimitsFigure, LimitsPanel


def _limits_job() -> LimitsFigure:
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 2.0, 120)
    panels = tuple(LimitsPanel(what, rng.uniform(0, 1.2, (len(t), 3)), np.array([1.0, 2.0, 3.0]), unit)
                   for what, unit in (("velocity", "rad/s"), ("acceleration", "rad/s^2"), ("torque", "N m")))
    return LimitsFigure(t, ("a", "b", "c"), panels, title="three joints", acceleration_enforced=False)


def _clearance_job() -> ClearanceFigure:
    t = np.linspace(0.0, 2.0, 50)
    distances = np.stack([0.05 - 0.03 * np.sin(t), 0.02 + 0.0 * t], axis=1)
    contact = t > 1.8
    return ClearanceFigure(t, distances, contact, ("table", "box"), 0.01, 200, title="two obstacles")


def _leftovers(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_the_helper_draws_the_same_pictures_as_this_process(tmp_path):
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    jobs = {"limits.png": _limits_job(), "clearance.png": _clearance_job()}
    with FigureDrawer(helper=False) as drawer:
        for name, job in jobs.items():
            drawer.submit(job, here / name)
    with FigureDrawer(helper=True) as drawer:
        assert drawer.in_helper
        for name, job in jobs.items():
            drawer.submit(job, there / name)
        assert drawer.finish() == [there / name for name in jobs]
    for name in jobs:
        a, b = imageio.imread(here / name), imageio.imread(there / name)
        assert a.shape == b.shape and a.shape[1] >= 800 and np.array_equal(a, b), name
    assert _leftovers(there) == sorted(jobs)  # no temporary file
    # written with the user's umask, not mkstemp's 0o600
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE((there / "limits.png").stat().st_mode) == 0o666 & ~umask


def test_a_figure_that_fails_in_the_helper_raises_here_with_its_cause(tmp_path):
    with FigureDrawer(helper=True) as drawer:
        drawer.submit(_limits_job(), tmp_path / "no such folder" / "limits.png")
        with pytest.raises(FigureDrawingError, match="FileNotFoundError in the figure helper drawing limits"):
            drawer.finish()
        drawer.submit(_clearance_job(), tmp_path / "clearance.png")  # the helper goes on
    assert (tmp_path / "clearance.png").stat().st_size > 10_000


def test_a_stopped_helper_leaves_no_file_and_no_process(tmp_path):
    drawer = FigureDrawer(helper=True)
    proc = drawer._proc
    drawer.submit(_limits_job(), tmp_path / "limits.png")
    with pytest.raises(KeyboardInterrupt):
        with drawer:
            raise KeyboardInterrupt  # a Ctrl-C in the command: the helper is stopped first
    assert proc.poll() is not None and not drawer.in_helper
    assert _leftovers(tmp_path) in ([], ["limits.png"])  # whole or absent, never a partial file


def test_a_lost_helper_hands_its_figures_back_to_this_process(tmp_path):
    drawer = FigureDrawer(helper=True)
    drawer._proc.kill()
    drawer._proc.wait()
    with drawer:
        drawer.submit(_limits_job(), tmp_path / "limits.png")
        drawer.submit(_clearance_job(), tmp_path / "clearance.png")
    assert _leftovers(tmp_path) == ["clearance.png", "limits.png"]
