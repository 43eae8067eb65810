"""Where the real datasets and the on-disk caches live."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


def data_dir() -> Path:
    """The shared datasets: $FGP_DATA_DIR, else ../shared/data beside the repository."""
    env = os.environ.get("FGP_DATA_DIR")
    return Path(env) if env else REPO_ROOT.parent / "shared" / "data"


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
