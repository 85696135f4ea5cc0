"""The `sim` bench area produces well-formed rows (the figures themselves are measured by `bench`)."""

from __future__ import annotations

import math

import numpy as np

from gesture_robot.bench import BenchRow
from gesture_robot.bench.sim import gesture_goals, real_time_factor
from gesture_robot.description import load_robot

CONTROL_PERIOD_S = 0.01


def test_gesture_goals_stay_inside_the_robot_files_limits() -> None:
    robot = load_robot("nao_sim")
    goals = gesture_goals(robot, 2.0, CONTROL_PERIOD_S)
    assert goals.shape == (200, len(robot.joints))
    assert np.all(goals >= robot.pos_min - 1e-9) and np.all(goals <= robot.pos_max + 1e-9)
    speed = np.abs(np.diff(goals, axis=0)).max(axis=0) / CONTROL_PERIOD_S
    assert np.all(speed <= robot.vel_max * (1 + 1e-6))
    assert np.ptp(goals, axis=0).max() > 0.2  # the strokes move


def test_real_time_factor_row_is_a_positive_finite_figure() -> None:
    factor, step_us = real_time_factor(load_robot("nao_sim"), 0.5, CONTROL_PERIOD_S)
    row = BenchRow("sim", "simulation speed", factor, "x real time", ">= 20x", factor >= 20)
    assert math.isfinite(row.value) and row.value > 0
    assert math.isfinite(step_us) and step_us > 0
