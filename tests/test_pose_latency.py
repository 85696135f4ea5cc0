"""Per-pose latency in the control loop, on a virtual clock: from a pose's newest audio to the
first bus write that it moves, with that write really moving towards it."""

from __future__ import annotations

import queue
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from gesture_robot.config import DaemonConfig, load_config
from gesture_robot.control.controller import GestureController
from gesture_robot.control.limits import divided_differences
from gesture_robot.description import RobotDescription, load_robot
from gesture_robot.retarget import MAPPINGS, TRINITY46_JOINT_NAMES, nao_skeleton_positions
from gesture_robot.retarget.nao_kinematics import ANGLE_INDEX
from gesture_robot.runtime.clocks import VirtualClock
from gesture_robot.runtime.control_loop import ControlLoop
from gesture_robot.runtime.latency import RuntimeStats
from gesture_robot.runtime.pipeline import PoseFrame
from gesture_robot.runtime.watchdog import Watchdog
from gesture_robot.runtime.wiring import make_control_loop, make_controller, make_retargeter
from gesture_robot.sim.mujoco_bus import MujocoBus

FPS = 20.0
TRINITY_AXES = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
#: The model stage takes this long from a pose's newest audio to handing it over (s) ...
PIPELINE_S = 0.003
#: ... and hands it over this far into a control period (s).
ARRIVAL_INTO_PERIOD_S = 0.004


def _skeleton(robot, elbow_roll: float) -> np.ndarray:
    human = np.array([0.0, 0.0, 1.3, 0.2, -1.1, -0.6, 0.0, 0.8, 1.3, -0.2, 1.1, 0.6, 0.0, 0.8])
    human[ANGLE_INDEX["LElbowRoll"]] = elbow_roll
    return (
        nao_skeleton_positions(human, TRINITY46_JOINT_NAMES, MAPPINGS["trinity46"], robot.kinematics)
        @ TRINITY_AXES
        * 100.0
    ).astype(np.float32)


@contextmanager
def _loop_on(
    robot: RobotDescription,
    config: DaemonConfig,
    clock: VirtualClock,
    poses: queue.Queue[PoseFrame],
    stats: RuntimeStats,
) -> Iterator[tuple[GestureController, ControlLoop]]:
    """The daemon's controller and control loop on the simulated robot, driven by `clock`."""
    with MujocoBus(robot, control_period_s=config.control.control_period_s) as bus:
        controller = make_controller(robot, config, robot.rest_pose, FPS)
        retargeter = make_retargeter(robot, TRINITY46_JOINT_NAMES, None)
        watchdog = Watchdog(clock, {})
        yield (
            controller,
            make_control_loop(
                robot, bus, config, controller, retargeter, poses, clock, FPS, watchdog, stats, None, simulated=True
            ),
        )


def test_each_pose_counts_once_from_its_audio_to_the_first_write_that_moves_towards_it() -> None:
    robot = load_robot("nao_sim")
    config = load_config(overrides={"control.rate_hz": 100.0})
    period = config.control.control_period_s
    clock, poses = VirtualClock(), queue.Queue()
    stats = RuntimeStats(0.0)
    with _loop_on(robot, config, clock, poses, stats) as (controller, loop):
        moved_at_handover = []
        frames = 40
        for cycle in range(int(frames / FPS / period)):
            now = cycle * period
            if cycle % 5 == 0:  # a pose every 50 ms, ARRIVAL_INTO_PERIOD_S before this cycle
                k = cycle // 5
                arrived = now - (period - ARRIVAL_INTO_PERIOD_S)
                poses.put(PoseFrame(_skeleton(robot, -0.9 + 0.4 * np.sin(k)), k, arrived - PIPELINE_S, True))
            before = controller.last_target.copy()
            clock.advance(now - clock.now())
            loop.run_cycle(now)
            if cycle % 5 == 0 and cycle >= 10:  # homed and gesturing: the new pose moves this write
                moved_at_handover.append(np.abs(controller.last_target - before).max() > 1e-9)
    latencies = stats.pose_latency.values()
    expected = PIPELINE_S + period - ARRIVAL_INTO_PERIOD_S  # the model stage + the rest of its period
    assert latencies.size == frames  # every pose, once
    # The very first pose has no frame before it to move from: it moves commands from its own
    # show time, a frame period less one control period after the handover.
    assert latencies[0] == pytest.approx(expected + 1 / FPS - period, abs=1e-9)
    assert latencies[1:] == pytest.approx(expected, abs=1e-9)
    assert all(moved_at_handover)
    # Write staleness ages by a period between poses: pose latency plus up to a frame period.
    staleness = stats.write_staleness.values()[10:]  # from the second pose on
    assert staleness.min() == pytest.approx(expected, abs=1e-9)
    assert staleness.max() == pytest.approx(expected + 1 / FPS - period, abs=1e-9)


def test_a_stall_of_the_model_stage_costs_only_the_poses_it_held_up() -> None:
    """Poses 20..24 are held up 240 ms and come with pose 25: each counts, with its wait, at the
    write that moves to pose 25; every pose after it goes out as fast as if nothing happened; the
    step to the newest pose stays inside every limit (the limiter has the last word)."""
    robot = load_robot("nao_sim")
    config = load_config(overrides={"control.rate_hz": 100.0})
    period = config.control.control_period_s
    clock, poses = VirtualClock(), queue.Queue()
    stats = RuntimeStats(0.0)
    held = range(20, 25)
    with _loop_on(robot, config, clock, poses, stats) as (controller, loop):
        frames = 60
        commanded = []
        for cycle in range(int(frames / FPS / period)):
            now = cycle * period
            k = cycle // 5
            if cycle % 5 == 0 and k not in held:
                arrived = now - (period - ARRIVAL_INTO_PERIOD_S)
                for late in held if k == held.stop else ():
                    poses.put(
                        PoseFrame(
                            _skeleton(robot, -0.9 + 0.4 * np.sin(late)),
                            late,
                            arrived - PIPELINE_S - (held.stop - late) / FPS,
                            True,
                        )
                    )
                poses.put(PoseFrame(_skeleton(robot, -0.9 + 0.4 * np.sin(k)), k, arrived - PIPELINE_S, True))
            clock.advance(now - clock.now())
            commanded.append(loop.run_cycle(now))
    latencies = stats.pose_latency.values()
    expected = PIPELINE_S + period - ARRIVAL_INTO_PERIOD_S
    assert latencies.size == frames and stats.superseded_poses == len(held)
    velocity, acceleration, jerk = divided_differences(np.arange(len(commanded)) * period, np.array(commanded))
    for measured, limit in ((velocity, robot.vel_max), (acceleration, robot.acc_max), (jerk, robot.jerk_max)):
        assert (np.abs(measured) <= limit * (1 + 1e-6)).all()
    waited = latencies[list(held)]
    assert waited == pytest.approx(expected + (held.stop - np.array(held)) / FPS, abs=1e-9)
    assert latencies[held.stop :] == pytest.approx(expected, abs=1e-9)  # none waits after it
