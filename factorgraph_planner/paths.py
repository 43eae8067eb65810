"""Where the real datasets and the on-disk caches live."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from factorgraph_planner.errors import PlannerInputError

PACKAGE_DIR = Path(__file__).resolve().parent
REPO_ROOT = PACKAGE_DIR.parent  # the checkout's root (in a wheel install: site-packages)
SCENES_DIR = PACKAGE_DIR / "scenes"  # the scenes shipped with the package (package data)


def in_checkout() -> bool:
    """The package runs from a source checkout (not from an installed wheel)."""
    return (REPO_ROOT / "pyproject.toml").is_file()


def data_dir() -> Path:
    """The shared datasets: $FGP_DATA_DIR, else ../shared/data beside the checkout (an
    installed package: ../shared/data from the working directory)."""
    env = os.environ.get("FGP_DATA_DIR")
    if env:
        return Path(env)
    return (REPO_ROOT.parent if in_checkout() else Path.cwd().parent) / "shared" / "data"


def packaged_scenes() -> list[str]:
    """Names of the scenes shipped with the package (`SCENES_DIR`), sorted."""
    return sorted(p.stem for p in SCENES_DIR.glob("*.yaml"))


def scene_path(name_or_path: str | Path) -> Path:
    """A scene file: the path itself when it exists, else the packaged scene of that name
    (`icub_table_reach` or `icub_table_reach.yaml`); an input error naming the packaged
    scenes when it is neither."""
    path = Path(name_or_path)
    if path.exists():
        return path
    packaged = SCENES_DIR / (path.name if path.suffix == ".yaml" else f"{path.name}.yaml")
    if path.parent == Path(".") and packaged.is_file():
        return packaged
    raise PlannerInputError(
        f"no such scene file, and no packaged scene of that name (packaged: {', '.join(packaged_scenes())})",
        file=str(path),
    )


def cache_dir() -> Path:
    """Cache of what is expensive to rebuild per robot (body spheres, link geometry, link
    pairs): $FGP_CACHE_DIR, else ~/.cache/factorgraph_planner."""
    env = os.environ.get("FGP_CACHE_DIR")
    path = Path(env) if env else Path.home() / ".cache" / "factorgraph_planner"
    path.mkdir(parents=True, exist_ok=True)
    return path


def cache_file(kind: str, key, suffix: str) -> Path:
    """The cache file of one `kind` of result (spheres, links, ...) for `key` (JSON-ready:
    everything the result depends on, a format version first): `cache_dir()/kind-H.suffix`,
    H a digest of the key."""
    digest = hashlib.sha1(json.dumps(key).encode()).hexdigest()[:20]
    return cache_dir() / f"{kind}-{digest}{suffix}"
