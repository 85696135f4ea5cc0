"""A present-position read in the control cycle gives up when the next goal is due.

In 60 s of the daemon on nao_dynamixel (load 12), every one of the 14 cycles that started late
(the gaps in the goal stream that were the loop's own) followed a cycle whose sync read of the
present positions took 14-31 ms, a period being 10: a reply that came late, or not at all, was
waited for until the packet timeout and then asked for again. The read now waits no later than
two write slips before the next goal is due (`ControlLoop._read_deadline_s`, the port's
`read_deadline_s`); the servos it did not hear from by then get NaN and are not counted silent
for it (their replies had less than their own time). Here one servo answers 25 ms late, every
read, both vendors, the real SDKs on a pty against the emulator.
"""

from __future__ import annotations

import numpy as np
import pytest
from bus_helpers import open_on_emulator
from e2e_helpers import wait_for
from fault_helpers import as_hardware
from test_goal_stream_gaps import GAP_ALLOWED_S
from test_reconnect import LoopThread

from gesture_robot.description import load_robot
from gesture_robot.sim.emulator import ServoEmulator

#: How late the slow servo's every reply comes (s): longer than a period, inside the test bus's
#: packet timeout (its 25 ms margin), so without a deadline each read would wait for it.
LATE_REPLY_S = 0.025
#: Reads cut short the run lasts for (35-40 a second here; the 2 s run this replaced asserted 50):
#: without the deadline each of them would have left a gap, and the slow servo counted silent.
CUT_SHORT = 40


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
            start = bus.read_positions()
            emulator.faults.late_ids[slow] = LATE_REPLY_S
            with LoopThread(robot, bus, start):
                cut_short = wait_for(lambda: bus.stats.reads_cut_short >= CUT_SHORT, 30.0)
            emulator.faults.late_ids.clear()
            arrivals_s = np.unique(emulator.received_goals().of(robot.joints[0].servo.id)[0])
        finally:
            bus.close()
    gaps = np.diff(arrivals_s[arrivals_s > arrivals_s[0] + 0.2])  # once the loop runs
    # Without the deadline every cycle waited for the slow reply (a gap at every goal); a shared
    # machine's own stalls may still leave one here and there: at most a quarter.
    assert (gaps > GAP_ALLOWED_S).sum() <= gaps.size // 4, np.round(gaps[gaps > GAP_ALLOWED_S] * 1e3, 1)
    assert cut_short, bus.stats  # the reads gave up at their deadline (none without it)
    assert not bus.stats.not_responding, bus.stats  # the slow servo was never taken for a silent one
