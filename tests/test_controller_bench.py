"""The `control` bench area produces well-formed rows on a tiny budget (no timing asserted), and its
cycles are the daemon's: a retargeted frame at the model's rate, a controller step every cycle."""

from __future__ import annotations

import math

import numpy as np

from gesture_robot.bench import BenchOptions
from gesture_robot.bench import control as control_bench
from gesture_robot.control import GestureController
from gesture_robot.description import load_robot
from gesture_robot.retarget import MAPPINGS, Retargeter


def test_control_bench_reports_medians_p99s_and_the_goal_row() -> None:
    rows = control_bench.run(BenchOptions(quick=True))
    by_figure = {row.figure: row for row in rows}
    goal_row = by_figure["retarget + limiter per cycle median"]
    assert goal_row.goal == "<= 0.2 ms" and goal_row.met == (goal_row.value <= 0.2)
    for figure in ("retarget one frame median", "controller step median", "retarget + limiter per cycle p99"):
        assert by_figure[figure].unit == "ms" and math.isfinite(by_figure[figure].value) and by_figure[figure].value > 0
    assert by_figure["retarget + limiter per cycle p99"].value >= goal_row.value
    assert by_figure["limiter guard corrections"].value == 0
    assert all(row.area == "control" for row in rows)


def test_the_benched_cycles_retarget_at_the_model_rate_and_step_every_cycle() -> None:
    robot = load_robot("nao_sim")
    period_s = 0.01
    controller = GestureController(robot, period_s, robot.rest_pose, frame_fps=control_bench.FRAME_FPS)
    controller.set_speaking(True)
    poses = control_bench.gesturing_skeleton(robot.kinematics, 40)
    times = control_bench.daemon_cycles(Retargeter(robot, MAPPINGS["trinity46"]), controller, poses, 200)
    # 100 Hz control, 20 fps frames: every fifth cycle retargets, every cycle steps.
    assert times.retargeted == [k % 5 == 0 for k in range(200)]
    assert len(times.retarget_s) == 40 and len(times.step_s) == len(times.cycle_s) == 200
    # The frames reach the commands: the robot gestures away from rest.
    assert controller.last_output is not None
    assert np.abs(controller.last_output.position - robot.rest_pose).max() > 0.05
