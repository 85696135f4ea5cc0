"""A goal write held up between its deadline check and the wire (the thread preempted or stopped
right there: a window no check can close) makes nothing after it unsafe at the servos.

The write's own bytes leave late and cannot be called back; the port stamps the moment its write
returns, so the control loop knows it may have left that late: it marks the row late, tells the
limiter it left then, and sends nothing more until the servos surely stand at it
(`GoalWrites._after_late_write`). Before that, the next cycle, already due, planned its step as 12
ms after the held-up goal and sent it a fraction of a millisecond after that goal really reached
the servos. The hold-up is injected into the real port's write (the bytes still go through the
real pty to the emulator), at a known cycle, whatever the machine does.

Held up past the hold gap (45 ms: a SIGSTOP inside the write), the goal reaches servos that
stopped at the goal before: the servo-side judge took its step for one from rest (acceleration
6.9x allowed, jerk 30.7x, on several joints at one instant, the signature of two nao_feetech
breaches on a loaded machine) and now leaves its own acceleration and jerk out, as for any late
goal (tests/test_late_write_judge.py makes the same event on a virtual clock).
"""

from __future__ import annotations

import threading
import time

import numpy as np
from fault_helpers import received_limit_check
from test_control_loop_timing import IN_PROCESS_JITTER_S, PERIOD_S, _loop, dynamixel  # noqa: F401 (fixture)

from gesture_robot.robot.serial_port import TimedPortMixin
from gesture_robot.runtime.clocks import MonotonicClock
from gesture_robot.runtime.scheduler import DeadlineScheduler, raise_thread_priority

#: How long the write is held up inside the wire write, and at which cycle (the homing move from
#: 0.8 rad away is fast then).
HELD_UP_S = 0.012
HELD_AT_CYCLE = 15
#: A hold-up past the limiter's hold gap (3 periods) after the goal before.
HELD_UP_S_PAST_THE_GAP = 0.045


#: Protocol 2.0's Sync Write instruction (the goal write) and where a packet carries it.
SYNC_WRITE, INSTRUCTION_AT = 0x83, 7


class HeldUpWrite:
    """The bus's own port, whose next goal write (a Sync Write) after `arm()` waits `held_up_s`
    between the port's deadline check and its write(2) (`TimedPortMixin._write_now`), as a
    preemption there would; all else passes through. A cycle that sends no goal (skipped after a
    late one on a busy machine) leaves the hold-up to the next goal write, never to a read."""

    def __init__(self, port: TimedPortMixin, held_up_s: float = HELD_UP_S):
        self._write_now = port._write_now
        self._armed = False
        self.held_up_s = held_up_s
        port._write_now = self.write_now  # type: ignore[method-assign]

    def arm(self) -> None:
        self._armed = True

    def write_now(self, fd: int, data: bytes) -> int:
        if self._armed and len(data) > INSTRUCTION_AT and data[INSTRUCTION_AT] == SYNC_WRITE:
            self._armed = False
            time.sleep(self.held_up_s)
        return self._write_now(fd, data)


def _run(loop, scheduler: DeadlineScheduler, held: HeldUpWrite, cycles: int) -> None:
    raise_thread_priority()
    for _ in range(cycles):
        tick = scheduler.wait_next()
        if tick.index == HELD_AT_CYCLE:
            held.arm()  # the cycle's first write is its goal write
        loop.run_cycle(tick.started_s)


def _held_up_run(dynamixel, held_up_s: float):  # noqa: F811
    """80 cycles of the real control loop on the emulator, the goal write of `HELD_AT_CYCLE` held
    up `held_up_s` inside the wire write: (robot, emulator, loop, record, the held row)."""
    robot, emulator, bus = dynamixel
    present = bus.read_positions()
    bus.enable_torque(True)
    held = HeldUpWrite(bus._port, held_up_s)
    clock = MonotonicClock()
    loop = _loop(robot, bus, clock, present)
    thread = threading.Thread(target=_run, args=(loop, DeadlineScheduler(clock, PERIOD_S), held, 80))
    thread.start()
    thread.join(timeout=30)
    bus.read_positions()  # every goal handled by the emulator
    rows = loop.recorder.rows()
    record = {**rows, "origin_s": np.float64(loop.recorder.origin_s)}
    held_rows = np.flatnonzero(rows["sent_end_t"] - rows["sent_t"] >= held_up_s)
    assert held_rows.size == 1 and rows["late"][held_rows[0]], held_rows  # (the machine may add late ones)
    return robot, emulator, loop, record, int(held_rows[0])


def test_a_write_held_up_inside_the_wire_write_is_marked_late_and_nothing_after_it_breaks_a_limit(dynamixel) -> None:  # noqa: F811
    robot, emulator, loop, record, held_row = _held_up_run(dynamixel, HELD_UP_S)
    rows = record
    after = rows["sent_t"][held_row + 1 :][rows["sent"][held_row + 1 :]]
    assert after[0] - rows["sent_end_t"][held_row] > 3 * PERIOD_S  # the servos stood before the next goal
    assert loop.writes.writes_skipped_after_late >= 2
    # From the held-up goal's own arrival on (its own step left late: what no host can bound),
    # every goal keeps every limit where the servos are.
    since_s = rows["sent_t"][held_row] + loop.recorder.origin_s
    check = received_limit_check(emulator, robot, arrival_jitter_s=IN_PROCESS_JITTER_S, since_s=since_s, record=record)
    assert check.goals_checked > 50 * len(robot.joints) and check.ok, check.summary()


def test_a_write_held_up_past_the_hold_gap_reaches_a_stopped_servo_and_is_judged_as_late(dynamixel) -> None:  # noqa: F811
    """Held up 45 ms (a SIGSTOP of the daemon inside the wire write: the nao_feetech soak and
    starved-run breaches), the goal reaches servos that stopped at the goal before, and its step
    of the going motion reads as a step from rest. The judge leaves its own acceleration and jerk
    out (its write began one period after the one before: only the hold-up made it late) and
    judges every other goal of the run in full, the ones after the hold included."""
    robot, emulator, loop, record, held_row = _held_up_run(dynamixel, HELD_UP_S_PAST_THE_GAP)
    sent = np.flatnonzero(record["sent"])
    before = sent[sent < held_row][-1]
    assert record["sent_t"][held_row] - record["sent_t"][before] < loop.controller.limiter.hold_gap_s
    assert record["sent_end_t"][held_row] - record["sent_t"][before] > loop.controller.limiter.hold_gap_s
    check = received_limit_check(emulator, robot, arrival_jitter_s=IN_PROCESS_JITTER_S, record=record)
    assert check.goals_checked > 50 * len(robot.joints) and check.ok, check.summary()
    assert check.late_own_steps >= 1, check.summary()
