"""The package's optional parts (pyproject's extras): which modules each needs, and the
input error a command or module raises when its extra is not installed.

The core (planning, the exact check, report.json and trajectory.npz) needs none of them.
"""

from __future__ import annotations

from importlib import import_module
from importlib.metadata import PackageNotFoundError, distribution
from importlib.util import find_spec

from factorgraph_planner.errors import PlannerInputError

# extra -> the top-level modules it installs (pyproject.toml's optional-dependencies); a
# name with a hyphen is a distribution that installs data, no module
EXTRAS: dict[str, tuple[str, ...]] = {
    "viz": ("matplotlib", "imageio", "PIL", "viser"),  # figures, GIFs, the interactive viewer
    "sim": ("pybullet", "matplotlib", "imageio", "PIL"),  # simulation, its pictures, the depth camera
    "perception": ("open3d",),  # point clouds, their obstacle models
    "imitation": ("dtaidistance",),  # demonstrations' time warping, the demo prior
    "robots": ("example-robot-data",),  # URDFs of other robots by name (`robot.description`)
    "grasp": ("sklearn", "ray"),  # the learned grasp scorer and its trials (`fgplan grasp-train`)
}


class MissingExtraError(PlannerInputError):
    """A feature was asked for whose optional dependencies are not installed; the message
    names the extra and the command that installs it (the CLI exits 2)."""


def _installed(name: str) -> bool:
    if "-" in name:
        try:
            distribution(name)
            return True
        except PackageNotFoundError:
            return False
    return find_spec(name) is not None


def missing_modules(extra: str) -> list[str]:
    """The modules (or data distributions) of `extra` (a key of EXTRAS) not installed here."""
    return [m for m in EXTRAS[extra] if not _installed(m)]


def has_extra(extra: str) -> bool:
    """Every module of `extra` is installed."""
    return not missing_modules(extra)


FIGURE_MODULES = ("matplotlib", "imageio", "PIL")  # what the figures need ([viz] and [sim] install them)


def has_figures() -> bool:
    """The figures' modules are installed (`FIGURE_MODULES`; the viewer's viser need not be)."""
    return all(_installed(m) for m in FIGURE_MODULES)


def missing_extra(extra: str, what: str) -> MissingExtraError:
    """The error saying that `what` (a command or module) needs `extra`."""
    absent = ", ".join(missing_modules(extra)) or ", ".join(EXTRAS[extra])
    return MissingExtraError(
        f"{what} needs the [{extra}] extra ({absent} not installed): "
        f"pip install 'factorgraph-planner[{extra}]' (or [all])"
    )


def require(extra: str, what: str) -> None:
    """Raise `missing_extra(extra, what)` unless `extra` is installed."""
    if not has_extra(extra):
        raise missing_extra(extra, what)


def load(extra: str, module: str, what: str):
    """Import `module` of `extra` for `what`; `missing_extra` when it is not installed."""
    try:
        return import_module(module)
    except ImportError:
        raise missing_extra(extra, what) from None
