"""A reply that came late to the read before it is not taken for a servo's position at set-up.

A status packet names its servo, not the register it answers, so a reply that arrived after its
read gave up (line noise, a busy machine) can be collected by the next read of the same length.
Seen in a busy CI run (tests/test_bus_hostile.py, 20 kB/s of noise, two busy loops): the hand's
Profile Acceleration read-back (118) was collected as its Present Position while it stood at
2244; the bus set its goal there, widened its position limits to reach it and turned torque on,
a jump of half a turn. The set-up now reads the position twice and sets up only a servo whose two
reads agree (`servo_setup.PRESENT_AGREE_RAD`). Here the late reply is handed to the first read
(the real SDKs on a pty against the emulator, every vendor's set-up path); the servos' side
shows no goal outside the joint limits and no widened limits.

The same hazard in the control cycle's present-position reads, which give up at their deadline
and are followed by the next cycle's read of the same register: the late reply of a read given
up is waited out before the next request (`TimedPortMixin._drain_stale`), so it is not taken for
that read's answer."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest
from bus_helpers import MARGIN_MS, open_on_emulator
from fault_helpers import as_hardware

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


#: The id of a packet from every servo at once (a Fast Sync Read's status), both protocols.
BROADCAST_ID = 0xFE
#: How late the chosen servo answers (s): after the cut read has given up (`GIVE_UP_S`), well
#: inside the read's own packet timeout (at least the test bus's margin, `MARGIN_MS`).
LATE_S = 0.01
#: The per-cycle read gives up this soon after it starts (s): before the late reply comes.
GIVE_UP_S = 0.001
#: How far the servo is turned between the two reads (ticks): its late reply says where it was.
TURN_TICKS = 300
#: A try makes the event only where the first read missed the late reply and the emulator sent
#: that reply inside the read's own timeout (a stalled emulator thread may not); tries at most.
TRIES = 20


class Emitted:
    """Every packet the emulator puts on the wire: (time.monotonic(), bytes)."""

    def __init__(self, emulator: ServoEmulator):
        self.write, self.packets = emulator._write, []
        emulator._write = self  # type: ignore[method-assign]

    def __call__(self, data: bytes) -> None:
        self.packets.append((time.monotonic(), data))
        self.write(data)

    def first_from(self, servo_id: int, id_index: int, after_s: float) -> float | None:
        """When the first status packet of `servo_id` after `after_s` went out (None: none yet); a
        Fast Sync Read's one packet (broadcast id) carries every servo's reply."""
        ids = (servo_id, BROADCAST_ID)
        return next((t for t, data in list(self.packets) if t > after_s and data[id_index] in ids), None)


def _cut_read_then_full_read(bus: SdkServoBus, emulator: ServoEmulator, emitted: Emitted, servo_id: int, index: int):
    """One try: a read given up before `servo_id`'s late reply, the servo turned, then a full read.
    (the two reads' positions of `index`, ticks where the servo stood, whether the event was made)."""
    stood = emulator.present_ticks()[servo_id]
    emulator.turn_by_hand(servo_id, stood)  # stands still where it is, so the turn below is all
    emulator.faults.late_ids[servo_id] = LATE_S
    started_s = time.monotonic()
    first = bus.read_positions(not_after_s=started_s + GIVE_UP_S)
    emulator.turn_by_hand(servo_id, stood + TURN_TICKS)
    second = bus.read_positions()
    emulator.faults.late_ids.clear()
    late_reply_s = emitted.first_from(servo_id, bus.status_layout.id_index, started_s)
    made = bool(np.isnan(first[index])) and late_reply_s is not None and late_reply_s - started_s < MARGIN_MS / 1e3
    return first[index], second[index], stood, made


@pytest.mark.parametrize("robot_name", ["nao_dynamixel", "nao_feetech", "poppy_torso"])
def test_a_late_reply_to_a_read_given_up_is_not_taken_for_the_next_reads(robot_name: str, short_gil_slices) -> None:
    """A present-position read given up at its deadline (the control cycle's) before one servo's
    reply came, that servo turned, the next read: it reports where the servo is now, not the
    late reply of the read before (same servo, same length). Before, the late reply arrived
    after the next read's request and was collected as its answer. Now an exchange that ended
    before its replies had their time leaves the line to them until its own packet timeout
    (`TimedPortMixin.replies_incomplete`), and the next request waits that out and clears the
    input (`_drain_stale`). The real SDKs on a pty against the emulator."""
    robot = load_robot(robot_name)
    index = 0  # first in a sync read, first read one by one: its request always goes out
    servo_id = robot.joints[index].servo.id
    tick_map = TickMap.from_robot(robot)
    with ServoEmulator(robot) as emulator:
        as_hardware(emulator)
        emitted = Emitted(emulator)
        bus = open_on_emulator(robot, emulator)
        try:
            for _ in range(TRIES):
                first, second, stood, made = _cut_read_then_full_read(bus, emulator, emitted, servo_id, index)
                if made:
                    break
        finally:
            bus.close()
    assert made, "the first read never missed the late reply"
    ticks = np.full(len(robot.joints), np.nan)
    ticks[index] = stood + TURN_TICKS
    now_rad = tick_map.ticks_to_angles(ticks)[index]
    ticks[index] = stood
    stood_rad = tick_map.ticks_to_angles(ticks)[index]
    tick_rad = abs(now_rad - stood_rad) / TURN_TICKS
    assert np.isnan(first)
    assert abs(second - now_rad) <= 2 * tick_rad, (second, "now", now_rad, "stood", stood_rad)
