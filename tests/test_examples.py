"""Every example script runs (they are what a new user runs first)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from factorgraph_planner.paths import REPO_ROOT

EXAMPLES = sorted((REPO_ROOT / "examples").glob("*.py"))


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(script):
    res = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=600, cwd=REPO_ROOT
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert "success: True" in res.stdout
