"""A servo outside its joint limits (sagged there while its power was off, or started there) is
brought inside by a planned, limited move from where it really is, never by a jump to the limit:
checked where the servos are (tests/fault_helpers.py: every applied goal inside the velocity,
acceleration and jerk limits for the time since the one before, and no goal further outside the
position limits than the one before). Both vendors: Dynamixel refuses a goal past the servo's
position limits and Feetech clamps it, so the bus widens the servo's limits to reach it first.

The issue's case: LElbowRoll (maximum -0.035 rad) sagged to +0.49 rad; the first goal after
torque-on was a 0.526 rad step in 12 ms (jerk 435x)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from bus_helpers import emulated_hardware, torqued_bus
from e2e_helpers import wait_for
from fault_helpers import received_limit_check
from test_reconnect import IN_PROCESS_JITTER_S, LoopThread

from gesture_robot.description import RobotDescription, load_robot
from gesture_robot.robot.ticks import TickMap
from gesture_robot.sim.emulator import ServoEmulator

#: Where the issue's LElbowRoll sagged to (rad), 0.525 rad past its maximum.
SAGGED_ELBOW_RAD = 0.49
#: HeadPitch sags this far below its minimum (rad): the other side of a range.
SAGGED_BELOW_RAD = 0.2


def _ticks_at(robot: RobotDescription, angles_rad: np.ndarray) -> dict[int, int]:
    """Servo id -> ticks of `angles_rad`, outside the joint limits too (TickMap clamps)."""
    tick_map = TickMap.from_robot(robot)
    ticks = np.rint(tick_map.zero_offset_ticks + tick_map.direction * angles_rad * tick_map.ticks_per_rad)
    return dict(zip(tick_map.servo_ids, (int(t) for t in ticks)))


def _outside_pose(robot: RobotDescription) -> np.ndarray:
    """Every joint at its minimum, LElbowRoll past its maximum, HeadPitch past its minimum."""
    pose = robot.pos_min.copy()
    pose[robot.index("LElbowRoll")] = SAGGED_ELBOW_RAD
    pose[robot.index("HeadPitch")] = robot.pos_min[robot.index("HeadPitch")] - SAGGED_BELOW_RAD
    return pose


def _present_rad(robot: RobotDescription, emulator: ServoEmulator) -> np.ndarray:
    tick_map = TickMap.from_robot(robot)
    ticks = emulator.present_ticks()
    return tick_map.ticks_to_angles(np.array([ticks[sid] for sid in tick_map.servo_ids], dtype=np.float64))


def _at_rest(robot: RobotDescription, emulator: ServoEmulator) -> bool:
    return bool(np.abs(_present_rad(robot, emulator) - robot.rest_pose).max() < 0.02)


def _torque(emulator: ServoEmulator) -> list[int]:
    return [servo.get("torque_enable") for servo in emulator.servos.values()]


@pytest.mark.parametrize("robot_name", ["nao_dynamixel", "nao_feetech"])
def test_a_joint_that_sagged_past_its_limit_without_power_comes_back_in_with_a_planned_move(
    robot_name, short_gil_slices, tmp_path
) -> None:
    robot = load_robot(robot_name)
    with emulated_hardware(robot, tmp_path) as emulator, torqued_bus(robot, emulator) as bus:
        with LoopThread(robot, bus, bus.read_positions()) as run:
            assert wait_for(lambda: _at_rest(robot, emulator), 15.0)
            emulator.faults.unpowered_ids.update(emulator.servos)  # power lost ...
            emulator.power_loss(_ticks_at(robot, _outside_pose(robot)))
            time.sleep(0.5)
            emulator.faults.unpowered_ids.clear()  # ... and back, sagged
            assert wait_for(lambda: all(_torque(emulator)), 10.0), _torque(emulator)
            assert wait_for(lambda: _at_rest(robot, emulator), 15.0), _present_rad(robot, emulator)
        check = received_limit_check(emulator, robot, arrival_jitter_s=IN_PROCESS_JITTER_S, sent_s=run.wire_stamps())
    assert check.ok, check.summary()


@pytest.mark.parametrize("robot_name", ["nao_dynamixel", "nao_feetech"])
def test_servos_started_outside_their_limits_are_brought_inside_with_a_planned_move(
    robot_name, short_gil_slices, tmp_path
) -> None:
    robot = load_robot(robot_name)
    with emulated_hardware(robot, tmp_path) as emulator:
        emulator.power_loss(_ticks_at(robot, _outside_pose(robot)))
        with torqued_bus(robot, emulator) as bus:
            start = bus.read_positions()
            assert start[robot.index("LElbowRoll")] == pytest.approx(SAGGED_ELBOW_RAD, abs=0.01)
            with LoopThread(robot, bus, start) as run:
                assert wait_for(lambda: _at_rest(robot, emulator), 15.0), _present_rad(robot, emulator)
            check = received_limit_check(
                emulator, robot, arrival_jitter_s=IN_PROCESS_JITTER_S, sent_s=run.wire_stamps()
            )
        limits = {
            sid: (servo.get("min_position_limit"), servo.get("max_position_limit"))
            for sid, servo in emulator.servos.items()
        }
    assert check.ok, check.summary()
    low, high = TickMap.from_robot(robot).joint_limits_ticks()
    assert limits == {sid: (int(lo), int(hi)) for sid, lo, hi in zip(TickMap.from_robot(robot).servo_ids, low, high)}
