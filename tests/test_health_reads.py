"""A health sweep reports what the servos answered, not what a thread's timing made of it: a read
still under way in the control thread when the monitor looks again is waited for, and one lost
reply is read again before the servo is called not responding (the monitor logs "servo X: not
responding" for it). Each event is made here (a held-up read, a reply lost on the wire), never
waited for from the machine; the real SDKs on a pty against the emulator."""

from __future__ import annotations

import time

import pytest
from bus_helpers import emulated_hardware, torqued_bus
from test_reconnect import LoopThread

from gesture_robot.description import load_robot
from gesture_robot.robot import health_reads


def test_a_health_read_still_under_way_in_the_control_thread_is_waited_for(short_gil_slices, tmp_path) -> None:
    """The control thread takes the sweep's last servo and is held up in its read past the
    monitor's wait (`GOALS_FLOWING_S`): the sweep still has that servo's answer. (Before, the
    sweep ended once the last servo was taken: that servo came back not responding, every time.)"""
    robot = load_robot("nao_dynamixel")
    last = robot.joints[-1].servo.id
    with emulated_hardware(robot, tmp_path) as emulator, torqued_bus(robot, emulator) as bus:
        read = bus._read_health_of
        held_up: list[int] = []

        def slow_last(servo_id: int):
            if servo_id == last and not held_up:
                held_up.append(servo_id)
                time.sleep(1.5 * health_reads.GOALS_FLOWING_S)  # the thread held up, the servo fine
            return read(servo_id)

        bus._read_health_of = slow_last  # type: ignore[method-assign]
        with LoopThread(robot, bus, bus.read_positions()):
            time.sleep(0.1)  # goals flow: the control thread takes the reads
            health = bus.read_health()
    assert held_up == [last]
    assert all(h.responding for h in health), [h.joint_name for h in health if not h.responding]


@pytest.mark.parametrize("robot_name", ["nao_dynamixel", "nao_feetech"])
def test_one_lost_health_reply_is_read_again_and_a_silent_servo_is_still_reported(robot_name, tmp_path) -> None:
    """One servo's reply is lost once on the wire (the emulated servo ignores that one read),
    another's every time: the first is read again and reported, the second counts as not
    responding (read as often as `read_retries` allows, then given up)."""
    robot = load_robot(robot_name)
    once, always = robot.joints[2], robot.joints[5]
    reads = {once.servo.id: 0, always.servo.id: 0}
    with emulated_hardware(robot, tmp_path) as emulator, torqued_bus(robot, emulator) as bus:
        read = bus._read_health_of

        def losing(servo_id: int):
            reads[servo_id] = reads.get(servo_id, 0) + 1
            if servo_id == always.servo.id or (servo_id == once.servo.id and reads[servo_id] == 1):
                emulator.faults.silent_ids.add(servo_id)  # no reply to this read
            try:
                return read(servo_id)
            finally:
                emulator.faults.silent_ids.discard(servo_id)

        bus._read_health_of = losing  # type: ignore[method-assign]
        health = {h.joint_name: h for h in bus.read_health()}
    assert health[once.name].responding and health[once.name].temperature_c is not None
    assert not health[always.name].responding
    assert reads[once.servo.id] == reads[always.servo.id] == 1 + bus.read_retries == 2
    assert all(h.responding for name, h in health.items() if name != always.name)
