"""Benchmark (make bench): inverse planning's synthetic recovery at full size: hidden
weights -> expert plans on 10 scenes -> learned weights (inverse KKT, max-ent) -> plans on
10 new scenes compared with the experts' (BENCHMARKS.md, "Inverse planning")."""

from __future__ import annotations

import pytest

from factorgraph_planner.evaluation.inverse import synthetic_recovery
from factorgraph_planner.scene import Scene
from tests.conftest import SCENES

pytestmark = pytest.mark.benchmark


def test_synthetic_recovery_on_ten_test_scenes(benchmark):
    benchmark.group = "inverse planning"
    middle = Scene.load(SCENES / "icub_heights_middle.yaml")
    rows: dict = {}
    benchmark.pedantic(lambda: rows.update({r.method: r for r in synthetic_recovery(middle)}),
                       rounds=1, iterations=1)
    for method, row in rows.items():
        print(method, row.as_dict())
        benchmark.extra_info[method] = {
            "cosine": row.cosine, "verified": f"{row.test_verified}/{row.test_scenes}",
            "rms_within_1cm": sum(r <= 0.01 for r in row.rms_m), "rms_max_m": row.rms_max_m,
            "cost_ratio_max": row.cost_ratio_max, "learn_s": row.learn_s,
        }
    kkt, maxent = rows["kkt"], rows["maxent"]
    assert kkt.cosine >= 0.95 and maxent.cosine >= 0.95
    assert kkt.test_verified == kkt.test_scenes == 10 and maxent.test_verified == maxent.test_scenes == 10
    # max-ent's weights meet both bars (1 cm RMS, 5 % cost) on every test scene; inverse
    # KKT's on 9 of 10 for the RMS (the tenth: 1.05 cm at 1.003 x the cost, another path of
    # the same cost) and 10 of 10 for the cost
    assert all(r <= 0.01 for r in maxent.rms_m) and all(c <= 1.05 for c in maxent.cost_ratios)
    assert sum(r <= 0.01 for r in kkt.rms_m) >= 9 and all(c <= 1.05 for c in kkt.cost_ratios)
