"""The model bench module produces its figures as well-formed rows (quick budget; no timing asserted)."""

from __future__ import annotations

import math

import pytest

from gesture_robot.bench import BENCH_MODULES, BenchOptions
from gesture_robot.bench import model as model_bench


@pytest.mark.slow
def test_model_bench_rows_cover_the_issue_figures_with_goals():
    assert "model" in BENCH_MODULES
    rows = model_bench.run(BenchOptions(quick=True))
    by_figure = {row.figure: row for row in rows}
    goals = {
        "streaming, per window (median), published IVA'19 model": "<= 1 ms",
        "streaming, per window (median), default model with its sampler": "<= 1 ms",
        "offline 20 s of audio, features + model (warm)": "<= 0.2 s",
        "start to first pose, fresh process (load_streamer)": "<= 2 s",
        "load_model('demo_model'), fresh process": "<= 1 s",
        "load_model('iva19_trinity'), fresh process": "<= 1 s",
        "generate 20 s of speech, whole process (default model)": "<= 1.5 s",
        "generate 20 s of speech, whole process (--model iva19_trinity --exact)": "<= 2 s",
    }
    for figure, goal in goals.items():
        row = by_figure[figure]
        assert row.goal == goal and isinstance(row.met, bool)
        assert math.isfinite(row.value) and row.value > 0
    assert all(row.area == "model" and row.unit in ("ms", "s") and row.value > 0 for row in rows)
    assert len(rows) == 11
