"""`gesture-robot bench`: every speed figure of the project in one table (and JSON).

Each area adds a module here with `run(options: BenchOptions) -> list[BenchRow]` and lists it in
`BENCH_MODULES`. Figures are measured on this machine when the command runs; goals come from the
issues that asked for them. Nothing here runs in the unit tests' timing: tests only check that a
bench module produces well-formed rows on a tiny budget.
"""

from __future__ import annotations

import importlib
import json
import logging
import math
import os
import platform
import resource
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from gesture_robot.errors import GestureRobotError
from gesture_robot.option_fields import option
from gesture_robot.text_table import format_text_table
from gesture_robot.vendors import SIMULATED_ROBOT

log = logging.getLogger(__name__)

#: Bench modules in the order their rows are printed.
BENCH_MODULES: list[str] = [
    "features",
    "model",
    "steadied",
    "training",
    "runtime",
    "motion",
    "control",
    "retarget",
    "sim",
    "bus",
    "words",
    "console",
    "reference",  # only with --reference DIR (the authors' stack beside ours)
]


def _configured_control_period_s() -> float:
    from gesture_robot.config import load_config

    return load_config().control.control_period_s


@dataclass
class BenchOptions:
    """`quick` shrinks every measurement to seconds (for tests and a first look); the control
    period is the daemon's (config/default.toml), so the figures are those of the rate it runs."""

    quick: bool = option(False, "seconds instead of minutes (rough figures)")
    port: str | None = option(None, "measure a real servo bus on this serial port instead of the emulator")
    robot: str = option(SIMULATED_ROBOT, "robot file for bus figures (default: {default})")
    only: list[str] = field(default_factory=list)  # areas of BENCH_MODULES; empty: every one
    #: A checkout of the authors' demo (bench/reference.py).
    reference: Path | None = option(
        None,
        "also time the authors' own stack: a checkout of their IVA'19 demo whose environment "
        "(DIR/.venv, or $GESTURE_ROBOT_REFERENCE_PYTHON) has TensorFlow; printed beside ours as ratios",
        metavar="DIR",
    )
    control_period_s: float = field(default_factory=_configured_control_period_s)
    #: What one area measured that a later area of the same run reuses instead of measuring the
    #: same again (`bench.runtime.LIVE_RUN_KEY`), by key.
    shared: dict[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class Goal:
    """A figure's goal, said once: the text a row shows and the verdict `met` both come from `bound`,
    so a row can never print one bound and judge another (or `<=` in words and `<` in code)."""

    bound: float
    unit: str = ""
    at_least: bool = False  # the figure must reach the bound (else stay under it)
    strict: bool = False  # `<` / `>` instead of `<=` / `>=`
    label: str = ""  # what the bound is, when it is not a plain number: "1.5x wire", "real time"

    @property
    def text(self) -> str:
        """As the table prints it: "<= 12 ms", ">= 20x", "< 1 (real time)"."""
        operator = (">" if self.at_least else "<") + ("" if self.strict else "=")
        unit = self.unit if self.unit in ("", "x") else f" {self.unit}"
        return f"{operator} {self.bound:.4g}{unit}" + (f" ({self.label})" if self.label else "")

    def met(self, value: float) -> bool | None:
        """Whether `value` meets the goal; None where nothing was measured (NaN)."""
        if math.isnan(value):
            return None
        if self.at_least:
            return bool(value > self.bound if self.strict else value >= self.bound)
        return bool(value < self.bound if self.strict else value <= self.bound)


@dataclass
class BenchRow:
    area: str
    figure: str
    value: float
    unit: str
    goal: str = ""  # e.g. "<= 1 ms"
    met: bool | None = None  # None where there is no goal
    note: str = ""

    @classmethod
    def judged(cls, area: str, figure: str, value: float, unit: str, goal: Goal | None, note: str = "") -> BenchRow:
        """A row whose goal text and verdict are `goal`'s (no goal: neither)."""
        if goal is None:
            return cls(area, figure, value, unit, note=note)
        return cls(area, figure, value, unit, goal.text, goal.met(value), note)


def _format_value(value: float) -> str:
    if math.isnan(value):
        return "n/a"
    if abs(value) >= 100:
        return f"{value:.0f}"
    if abs(value) >= 1:
        return f"{value:.2f}"
    return f"{value:.4f}"


def format_table(rows: list[BenchRow]) -> str:
    """A plain-text table a person reads in a terminal."""
    header = ("area", "figure", "value", "unit", "goal", "met")
    cells = [header] + [
        (r.area, r.figure, _format_value(r.value), r.unit, r.goal, "" if r.met is None else ("yes" if r.met else "NO"))
        for r in rows
    ]
    return format_text_table(cells)


#: The whole bench's own goals (issue 22): a rough look in a coffee break, every figure in minutes.
QUICK_GOAL_S = 30.0
FULL_GOAL_S = 300.0


def _cpu_s() -> float:
    """CPU time of this process and of its finished children (the model process, fresh interpreters)."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _load() -> str:
    try:
        return f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count() or 0} cores"
    except OSError:
        return "load unknown"


def run_bench(options: BenchOptions) -> list[BenchRow]:
    """Every area's rows, then the bench's own: each area's wall and CPU time, and the whole run's
    wall time against its goal (when every area ran)."""
    rows: list[BenchRow] = []
    timing: list[BenchRow] = []
    began_s, began_cpu_s = time.perf_counter(), _cpu_s()
    for name in BENCH_MODULES:
        if options.only and name not in options.only:
            continue
        log.info("bench: %s", name)
        wall_s, cpu_s = time.perf_counter(), _cpu_s()
        try:
            rows.extend(importlib.import_module(f"gesture_robot.bench.{name}").run(options))
        except GestureRobotError as exc:  # this machine lacks what the area needs: the others still run
            log.warning("bench: area %s not measured: %s", name, exc)
            rows.append(BenchRow(name, "not measured", float("nan"), "", note=f"{exc}"))
        timing.append(
            BenchRow(
                "bench",
                f"area {name}: wall time",
                time.perf_counter() - wall_s,
                "s",
                note=f"CPU {_cpu_s() - cpu_s:.1f} s (this process and its children); {_load()}",
            )
        )
    if not options.only:
        total_s, goal_s = time.perf_counter() - began_s, QUICK_GOAL_S if options.quick else FULL_GOAL_S
        timing.append(
            BenchRow.judged(
                "bench",
                f"whole run{' (--quick)' if options.quick else ''}: wall time",
                total_s,
                "s",
                Goal(goal_s, "s"),
                f"CPU {_cpu_s() - began_cpu_s:.1f} s; {_load()} at the end",
            )
        )
    return rows + timing


def save_json(rows: list[BenchRow], path: Path) -> None:
    payload = {
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor(),
            "system": platform.platform(),
            "cores": os.cpu_count(),
            "load": _load(),
        },
        "rows": [asdict(r) for r in rows],
    }
    path.write_text(json.dumps(payload, indent=2), encoding="utf-8")
