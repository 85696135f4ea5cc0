"""run_bench: an area this machine cannot measure is one row saying why; the others still run,
and the bench's own rows give each area's time and the whole run's against its goal. A row's goal
text and its verdict come from one `Goal`."""

from __future__ import annotations

import math
import sys
import types

import pytest

from gesture_robot import bench
from gesture_robot.bench import BenchOptions, BenchRow, Goal, run_bench
from gesture_robot.errors import AudioError


@pytest.fixture()
def two_areas(monkeypatch: pytest.MonkeyPatch) -> None:
    """Two areas of this test's own: one measures, one lacks its sound device."""

    def measured(options: BenchOptions) -> list[BenchRow]:
        return [BenchRow.judged("fine", "a figure", 1.5, "ms", Goal(2.0, "ms"))]

    def lacking(options: BenchOptions) -> list[BenchRow]:
        raise AudioError("no output sound device found")

    for name, run in (("test_fine", measured), ("test_lacking", lacking)):
        module = types.ModuleType(f"gesture_robot.bench.{name}")
        module.run = run
        monkeypatch.setitem(sys.modules, module.__name__, module)
    monkeypatch.setattr(bench, "BENCH_MODULES", ["test_lacking", "test_fine"])


def test_an_area_that_cannot_run_says_why_and_the_others_still_run(two_areas: None) -> None:
    rows = run_bench(BenchOptions(quick=True))
    lacking = next(r for r in rows if r.area == "test_lacking")
    assert lacking.figure == "not measured" and "no output sound device" in lacking.note and math.isnan(lacking.value)
    assert any(r.area == "fine" and r.value == 1.5 for r in rows)
    timing = {r.figure: r for r in rows if r.area == "bench"}
    assert {"area test_lacking: wall time", "area test_fine: wall time"} <= set(timing)
    whole = timing["whole run (--quick): wall time"]
    assert whole.goal == "<= 30 s" and whole.met == (whole.value <= 30) and "CPU" in whole.note


def test_only_some_areas_gives_no_whole_run_row(two_areas: None) -> None:
    rows = run_bench(BenchOptions(quick=True, only=["test_fine"]))
    assert [r.figure for r in rows if r.area == "bench"] == ["area test_fine: wall time"]


@pytest.mark.parametrize(
    ("goal", "text", "verdicts"),
    [
        # (value, met) pairs on both sides of the bound and at it
        (Goal(12.0, "ms"), "<= 12 ms", [(11.9, True), (12.0, True), (12.1, False)]),
        (Goal(60, "s", strict=True), "< 60 s", [(59.9, True), (60.0, False)]),
        (Goal(0.95, at_least=True), ">= 0.95", [(0.95, True), (0.9499, False)]),
        (Goal(20.0, "x", at_least=True, strict=True), "> 20x", [(20.01, True), (20.0, False)]),
        (Goal(1.0, strict=True, label="real time"), "< 1 (real time)", [(0.99, True), (1.0, False)]),
        (Goal(1.5 * 0.8234, "ms", label="1.5x wire"), "<= 1.235 ms (1.5x wire)", [(1.2351, True), (1.236, False)]),
    ],
)
def test_a_goal_prints_the_bound_it_judges(goal: Goal, text: str, verdicts: list[tuple[float, bool]]) -> None:
    assert goal.text == text
    for value, met in verdicts:
        row = BenchRow.judged("area", "figure", value, goal.unit, goal)
        assert (row.goal, row.met) == (text, met), value


def test_nothing_measured_or_no_goal_is_judged_neither_way() -> None:
    assert BenchRow.judged("area", "figure", math.nan, "ms", Goal(2.0, "ms")).met is None
    row = BenchRow.judged("area", "figure", 3.0, "ms", None, note="why")
    assert (row.goal, row.met, row.note) == ("", None, "why")
