"""The `control` bench area produces well-formed rows on a tiny budget (no timing asserted)."""

from __future__ import annotations

import math

from gesture_robot.bench import BenchOptions
from gesture_robot.bench import control as control_bench


def test_control_bench_reports_medians_p99s_and_the_goal_row() -> None:
    rows = control_bench.run(BenchOptions(quick=True))
    by_figure = {row.figure: row for row in rows}
    goal_row = by_figure["retarget + limiter per cycle median"]
    assert goal_row.goal == "<= 0.2 ms" and goal_row.met == (goal_row.value <= 0.2)
    for figure in ("retarget one frame median", "limiter update median", "retarget + limiter per cycle p99"):
        assert by_figure[figure].unit == "ms" and math.isfinite(by_figure[figure].value) and by_figure[figure].value > 0
    assert by_figure["retarget + limiter per cycle p99"].value >= goal_row.value
    assert by_figure["limiter guard corrections"].value == 0
    assert all(row.area == "control" for row in rows)
