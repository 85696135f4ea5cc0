"""The `features` bench area produces well-formed rows (figures are measured, never asserted)."""

from __future__ import annotations

import math

import pytest

from gesture_robot.audio import RECIPES
from gesture_robot.bench import BENCH_MODULES, BenchOptions
from gesture_robot.bench.features import run


@pytest.mark.slow
def test_features_bench_reports_offline_and_stream_figures_for_every_recipe():
    assert "features" in BENCH_MODULES
    rows = run(BenchOptions(quick=True))
    figures = {row.figure for row in rows}
    for name in RECIPES:
        assert f"offline {name}, 20 s of audio" in figures
        assert f"stream {name}: 10 ms block, median" in figures
        assert f"stream {name}: 10 ms block, p99" in figures
    assert all(row.area == "features" and math.isfinite(row.value) and row.value > 0 for row in rows)
    goal_rows = [row for row in rows if row.goal]
    assert goal_rows and all(isinstance(row.met, bool) for row in goal_rows)
