"""A present-position read in the control cycle gives up when the next goal is due.

In 60 s of the daemon on nao_dynamixel (load 12), every one of the 14 cycles that started late
(the gaps in the goal stream that were the loop's own) followed a cycle whose sync read of the
present positions took 14-31 ms, a period being 10: a reply that came late, or not at all, was
waited for until the packet timeout and then asked for again. The read now waits no later than
two write slips before the next goal is due (`ControlLoop._read_deadline_s`, the port's
`read_deadline_s`); the servos it did not hear from by then get NaN and are not counted silent
for it (their replies had less than their own time). Here one servo answers 25 ms late, every
read, both vendors, the real SDKs on a pty against the emulator.

Judged from the port's own packet timer, not from how long anything took: every wait for
replies the loop's reads started gives up (the SDKs' receivers stop at `isPacketTimeout`) no
later than its deadline, and that deadline is two slips before the cycle's next goal is due. A
busy machine can make a cycle late; it cannot make a read wait past its deadline. (After
`sdk_bus.CUT_READS_BEFORE_FULL` reads that did not hear the slow servo, one read waits for it in
full, with no deadline, so that a servo that really stopped answering is still found silent:
those are the design's, and left out here.)
"""

from __future__ import annotations

import pytest
from bus_helpers import open_on_emulator
from e2e_helpers import wait_for
from fault_helpers import as_hardware, received_limit_check
from test_reconnect import IN_PROCESS_JITTER_S, PERIOD_S, LoopThread

from gesture_robot.description import load_robot
from gesture_robot.robot.serial_port import TimedPortMixin
from gesture_robot.sim.emulator import ServoEmulator

#: How late the slow servo's every reply comes (s): longer than a period, inside the test bus's
#: packet timeout (its 25 ms margin), so without a deadline each read would wait for it.
LATE_REPLY_S = 0.025
#: Reads cut short the run lasts for (35-40 a second here; the 2 s run this replaced asserted 50):
#: without the deadline each of them would have left a gap, and the slow servo counted silent.
CUT_SHORT = 40
#: Float rounding of the port's millisecond timer (s), nothing more.
ROUNDING_S = 1e-9


class ReplyWaits:
    """Every wait for replies `port` starts (`setPacketTimeout`, which every read calls once its
    request is out): (when it started, when it gives up, its read deadline or None), s on
    time.monotonic(), the port's own arithmetic."""

    def __init__(self, port: TimedPortMixin):
        self.port, self.set_timeout = port, port.setPacketTimeout
        self.waits: list[tuple[float, float, float | None]] = []
        port.setPacketTimeout = self  # type: ignore[method-assign]

    def __call__(self, packet_length: int) -> None:
        self.set_timeout(packet_length)
        start_ms, timeout_ms = self.port.packet_start_time, self.port.packet_timeout
        self.waits.append((start_ms / 1e3, (start_ms + timeout_ms) / 1e3, self.port.read_deadline_s))


@pytest.mark.parametrize("robot_name", ["nao_dynamixel", "nao_feetech"])
def test_a_late_reply_does_not_hold_up_the_next_goal_nor_make_its_servo_silent(
    robot_name, short_gil_slices, tmp_path
) -> None:
    robot = load_robot(robot_name)
    slow = robot.joints[3].servo.id
    with ServoEmulator(robot, link_path=tmp_path / "ttyEMU") as emulator:
        as_hardware(emulator)
        bus = open_on_emulator(robot, emulator)
        try:
            bus.enable_torque(True)
            run = LoopThread(robot, bus, bus.read_positions())
            replies = ReplyWaits(bus._port)
            emulator.faults.late_ids[slow] = LATE_REPLY_S
            with run:
                cut_short = wait_for(lambda: bus.stats.reads_cut_short >= CUT_SHORT, 30.0)
            emulator.faults.late_ids.clear()
            check = received_limit_check(
                emulator, robot, arrival_jitter_s=IN_PROCESS_JITTER_S, sent_s=run.wire_stamps()
            )
        finally:
            bus.close()
    rows = run.loop.recorder.rows()
    cycle_starts_s = rows["t"] + run.loop.recorder.origin_s
    slip_s = run.loop.writes.send_slip_s
    timed = [(start, ends, deadline) for start, ends, deadline in replies.waits if deadline is not None]
    # Without the deadline no read had one: each waited its whole timeout for the slow reply. (A
    # read whose request would wait past its deadline for the slow servo's late reply to the read
    # before is not sent at all, `TimedPortMixin._drain_stale`: cut short, with no wait here.)
    assert timed, len(replies.waits)
    past_deadline = [
        (start, ends, deadline) for start, ends, deadline in timed if ends > max(deadline, start) + ROUNDING_S
    ]
    assert not past_deadline, past_deadline[:5]
    # Each deadline is its cycle's: two slips before that cycle's next goal is due.
    cycle_of = [cycle_starts_s[cycle_starts_s <= start].max() for start, _, _ in timed]
    after_due = [
        d - (c + PERIOD_S - 2 * slip_s)
        for (_, _, d), c in zip(timed, cycle_of)
        if d > c + PERIOD_S - 2 * slip_s + ROUNDING_S
    ]
    assert not after_due, after_due[:5]
    assert cut_short, bus.stats  # the reads gave up at their deadline (none without it)
    assert not bus.stats.not_responding, bus.stats  # the slow servo was never taken for a silent one
    assert check.ok, check.summary()
