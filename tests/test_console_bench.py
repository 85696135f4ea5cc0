"""`gesture-robot bench --only console --quick`: jitter and CPU rows with the page closed and open
(the figures are measured on a 2 s live run each; their values are the bench's business)."""

from __future__ import annotations

import math

import pytest

from gesture_robot.bench import BENCH_MODULES, BenchOptions, run_bench


@pytest.mark.slow
def test_quick_console_bench_measures_the_loop_with_the_page_closed_and_open():
    assert "console" in BENCH_MODULES
    rows = run_bench(BenchOptions(quick=True, only=["console"]))
    by_figure = {row.figure: row for row in rows}
    for label in ("page closed", "page open"):
        jitter, cpu = by_figure[f"control jitter p99, {label}"], by_figure[f"daemon CPU, {label}"]
        assert jitter.unit == "ms" and jitter.goal == "<= 2 ms" and math.isfinite(jitter.value)
        assert 0 < cpu.value < 200  # the daemon and its model process: at most two cores
        assert by_figure[f"control jitter max, {label}"].value >= jitter.value
    assert by_figure["control jitter p99, page open"].note.startswith("2 s live")
    fetched = by_figure["control jitter p99, page open"].note.split("page open: ")[1].split()[0]
    assert int(fetched) > 0  # the page really polled the loop's rings
