"""Every example script runs (they are what a new user runs first) and succeeds by its own
check: each exits non-zero when its result falls short. An example may skip only when the
dataset it reads is absent, and says so."""

from __future__ import annotations

import subprocess
import sys

import pytest

from factorgraph_planner.paths import REPO_ROOT, data_dir

EXAMPLES = sorted((REPO_ROOT / "examples").glob("*.py"))
SKIP_LINE = "skipped: dataset absent"


@pytest.mark.long(seconds=10)
@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(script):
    res = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=600, cwd=REPO_ROOT
    )
    assert res.returncode == 0, (res.stdout + res.stderr)[-2000:]
    if SKIP_LINE in res.stdout:
        assert not (data_dir() / "icub_reach_demos").exists(), "skipped although the dataset is there"
        pytest.skip(res.stdout.strip().splitlines()[-1])
    assert "success: True" in res.stdout
