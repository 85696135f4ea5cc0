"""A goal write held up between its deadline check and the wire (the thread preempted or stopped
right there: a window no check can close) makes nothing after it unsafe at the servos.

The write's own bytes leave late and cannot be called back; the port stamps the moment its write
returns, so the control loop knows it may have left that late: it marks the row late, tells the
limiter it left then, and sends nothing more until the servos surely stand at it
(`GoalWrites._after_late_write`). Before that, the next cycle, already due, planned its step as 12
ms after the held-up goal and sent it a fraction of a millisecond after that goal really reached
the servos. The hold-up is injected into the real port's write (the bytes still go through the
real pty to the emulator), at a known cycle, whatever the machine does.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from fault_helpers import received_limit_check
from test_control_loop_timing import IN_PROCESS_JITTER_S, PERIOD_S, _loop, dynamixel  # noqa: F401 (fixture)

from gesture_robot.runtime.clocks import MonotonicClock
from gesture_robot.runtime.scheduler import DeadlineScheduler, raise_thread_priority

#: How long the write is held up inside the wire write, and at which cycle (the homing move from
#: 0.8 rad away is fast then).
HELD_UP_S = 0.012
HELD_AT_CYCLE = 15


class HeldUpSerial:
    """The bus's own serial port, whose next write after `arm()` waits `HELD_UP_S` before its bytes
    go out (after the port's deadline check, as a preemption there would); all else passes through."""

    def __init__(self, serial: object):
        self._serial = serial
        self._armed = False

    def arm(self) -> None:
        self._armed = True

    def write(self, data: bytes) -> int:
        if self._armed:
            self._armed = False
            time.sleep(HELD_UP_S)
        return self._serial.write(data)  # type: ignore[attr-defined]

    def __getattr__(self, name: str) -> object:
        return getattr(self._serial, name)


def _run(loop, scheduler: DeadlineScheduler, held: HeldUpSerial, cycles: int) -> None:
    raise_thread_priority()
    for _ in range(cycles):
        tick = scheduler.wait_next()
        if tick.index == HELD_AT_CYCLE:
            held.arm()  # the cycle's first write is its goal write
        loop.run_cycle(tick.started_s)


def test_a_write_held_up_inside_the_wire_write_is_marked_late_and_nothing_after_it_breaks_a_limit(dynamixel) -> None:
    robot, emulator, bus = dynamixel
    present = bus.read_positions()
    bus.enable_torque(True)
    held = HeldUpSerial(bus._port.ser)
    bus._port.ser = held
    clock = MonotonicClock()
    loop = _loop(robot, bus, clock, present)
    thread = threading.Thread(target=_run, args=(loop, DeadlineScheduler(clock, PERIOD_S), held, 80))
    thread.start()
    thread.join(timeout=30)
    bus.read_positions()  # every goal handled by the emulator
    rows = loop.recorder.rows()
    record = {**rows, "origin_s": np.float64(loop.recorder.origin_s)}
    held_rows = np.flatnonzero(rows["sent_end_t"] - rows["sent_t"] >= HELD_UP_S)
    assert held_rows.size == 1 and rows["late"][held_rows[0]], held_rows  # (the machine may add late ones)
    held_row = int(held_rows[0])
    after = rows["sent_t"][held_row + 1 :][rows["sent"][held_row + 1 :]]
    assert after[0] - rows["sent_end_t"][held_row] > 3 * PERIOD_S  # the servos stood before the next goal
    assert loop.writes.writes_skipped_after_late >= 2
    # From the held-up goal's own arrival on (its own step left late: what no host can bound),
    # every goal keeps every limit where the servos are.
    since_s = rows["sent_t"][held_row] + loop.recorder.origin_s
    check = received_limit_check(emulator, robot, arrival_jitter_s=IN_PROCESS_JITTER_S, since_s=since_s, record=record)
    assert check.goals_checked > 50 * len(robot.joints) and check.ok, check.summary()
