"""A reply that came late to the read before it is not taken for a servo's position at set-up.

A status packet names its servo, not the register it answers, so a reply that arrived after its
read gave up (line noise, a busy machine) can be collected by the next read of the same length.
Seen in a busy CI run (tests/test_bus_hostile.py, 20 kB/s of noise, two busy loops): the hand's
Profile Acceleration read-back (118) was collected as its Present Position while it stood at
2244; the bus set its goal there, widened its position limits to reach it and turned torque on,
a jump of half a turn. The set-up now reads the position twice and sets up only a servo whose two
reads agree (`servo_setup.PRESENT_AGREE_RAD`). Here the late reply is handed to the first read
(the real SDKs on a pty against the emulator, every vendor's set-up path); the servos' side
shows no goal outside the joint limits and no widened limits."""

from __future__ import annotations

from dataclasses import replace

import pytest
from bus_helpers import open_on_emulator

from gesture_robot.description import load_robot
from gesture_robot.robot.sdk_bus import SdkServoBus
from gesture_robot.robot.ticks import TickMap
from gesture_robot.sim.emulator import ServoEmulator


class LateReplyOnce:
    """The first read of `servo_id`'s present position after it is armed answers with `stale`
    (ticks): the reply to the profile read-back before it, as the wire can deliver it."""

    def __init__(self, bus: SdkServoBus, servo_id: int, stale: int):
        self.bus, self.servo_id, self.stale, self.served = bus, servo_id, stale, False
        self.sync_read, self.wire_read = bus._sync_read_locked, bus._wire_read
        self.position_address, self.position_size = bus._position_register()
        bus._sync_read_locked = self._sync_read  # type: ignore[method-assign]
        bus._wire_read = self._wire_read  # type: ignore[method-assign]

    def _stale_reply(self, reply):
        self.served = True
        return replace(reply, data=self.stale.to_bytes(self.position_size, "little"))

    def _sync_read(self, name: str, ids: list[int]):
        replies = self.sync_read(name, ids)
        if name == "present_position" and not self.served and self.servo_id in replies:
            replies[self.servo_id] = self._stale_reply(replies[self.servo_id])
        return replies

    def _wire_read(self, servo_id: int, address: int, length: int):
        reply = self.wire_read(servo_id, address, length)
        if (servo_id, address, not self.served) == (self.servo_id, self.position_address, True) and reply:
            return self._stale_reply(reply)
        return reply


@pytest.mark.parametrize("robot_name", ["nao_dynamixel", "nao_feetech", "poppy_torso"])
def test_a_late_reply_taken_for_a_position_at_set_up_moves_no_servo_outside_its_limits(robot_name: str) -> None:
    robot = load_robot(robot_name)
    index = len(robot.joints) - 2  # a hand or forearm joint
    joint = robot.joints[index]
    low, high = (int(t[index]) for t in TickMap.from_robot(robot).joint_limits_ticks())
    with ServoEmulator(robot) as emulator:
        bus = open_on_emulator(robot, emulator)
        stale = max(0, low - (high - low))  # as far outside the joint's range as the range is wide
        try:
            late = LateReplyOnce(bus, joint.servo.id, stale)
            bus.enable_torque(True)
            servo = emulator.servo(joint.servo.id)
            limits = (servo.get("min_position_limit"), servo.get("max_position_limit"))
        finally:
            bus.close()
    assert late.served
    goals = servo.goals
    assert goals.count == 0 or low <= goals.min_ticks <= goals.max_ticks <= high, (joint.name, goals, (low, high))
    assert limits == (low, high) or robot.bus.protocol == "feetech", limits  # never widened to the stale reading
