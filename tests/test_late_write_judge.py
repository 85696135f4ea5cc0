"""The servo-side judge and a goal write held up inside the wire write (the record marks it late).

A soak round (20 rounds on main 29c96bf, round 1, nao_feetech quiet, load ~4) failed in the
SIGTERM phase: acceleration 4.5x allowed (raw 9.17x) on HeadYaw and 4.44x on LShoulderPitch,
RShoulderPitch and RElbowYaw at 11.0297 s. The joints were moving at their velocity limit (8.27
rad/s, the move in from where the power loss had left them), and one goal write passed its
deadline check at 11.0151 s but returned at 11.0298 s: held up 15 ms inside the wire write, its
bytes reached the servo 24 ms after the previous goal instead of 10. The control loop did what
the design says of such a write (`GoalWrites._after_late_write`): it marked the row late, counted
it as sent at its return and sent nothing for the hold gap and its edge (the next goal 36 ms
later, a step from rest of 0.1 mrad). The judge's 4.5x was that goal's own step: a goal arriving
late reads as the stream slowing down (3.6 rad/s over 24 ms after 8.3 rad/s), which is what no
host can bound (ARCHITECTURE.md, "what the host cannot bound" (1)); a goal 31 ms late instead
would have been judged a hold. The judge now judges a late write's own goal for position and
velocity only, and everything after it in full. The case is made here on a virtual clock
(`ServoEmulator.receive` with the stamps), so it happens every run.
"""

from __future__ import annotations

import numpy as np
from fault_helpers import HeadYawWire, LimitCheck, received_limit_check

PERIOD_S = 0.01
#: The cycle whose write is held up inside the wire write, and for how long (the soak's 15 ms).
HELD_AT, HELD_UP_S = 50, 0.0147
#: How long after the held-up write returned the host sends again: the design's hold gap (3
#: periods) and its edge (`GoalWrites.quiet_until_s`), as in the soak (36 ms).
QUIET_AFTER_S = 0.036


def _judged(
    late_marked: bool = True,
    next_after_s: float = QUIET_AFTER_S,
    arrived_late: bool = True,
    held_up_s: float = HELD_UP_S,
    began_after_s: float = PERIOD_S,
) -> LimitCheck:
    """HeadYaw in a smooth move (peak 3 rad/s at the held-up cycle; 9.4 rad/s^2, 59 rad/s^3,
    inside nao_dynamixel's 8.27, 20, 400), one write per cycle; the write of cycle `HELD_AT`
    reaches the servo `HELD_UP_S` late, just before its return. The host sends again
    `next_after_s` after that return: holding the late goal (after the hold gap, as the design
    does), or, sooner, going on with the move as planned (what the design forbids).
    `arrived_late` False: its bytes reached the servo at once (only the write's return was late),
    and the goal is a double step. `held_up_s`: how long it was held up; `began_after_s`: how long
    after the write before it the held-up write began (its deadline check)."""
    wire = HeadYawWire(100.0)
    planned_s = 100.1 + PERIOD_S * np.arange(HELD_AT + 1)
    planned_s[-1] = planned_s[-2] + began_after_s
    phase = (planned_s - planned_s[0]) / 1.0  # a 1 s move of 1.5 rad: v = 1.5 (1 - cos 2 pi phase)
    angles = wire.start_rad + 1.5 * (phase - np.sin(2 * np.pi * phase) / (2 * np.pi))
    if not arrived_late:
        angles[-1] += angles[-1] - angles[-2]
    returned_s = planned_s[-1] + held_up_s
    after_s = returned_s + next_after_s + PERIOD_S * np.arange(20)
    if next_after_s >= QUIET_AFTER_S:
        after_angles = np.full(after_s.size, angles[-1])  # held where the late goal left it
    else:
        after_angles = angles[-1] + 3.0 * (after_s - planned_s[-1])  # the move going on at 3 rad/s
    sends_s = np.concatenate((planned_s, after_s))
    held_stamp_s = returned_s - 1e-4 if arrived_late else planned_s[-1]
    stamps_s = np.concatenate((planned_s[:-1], [held_stamp_s], after_s)) + 2e-4
    all_angles = np.concatenate((angles, after_angles))
    commanded = wire.receive_goals(all_angles, stamps_s)
    ends_s = sends_s + 1e-4
    ends_s[HELD_AT] = returned_s
    late = np.zeros(sends_s.size, dtype=bool)
    late[HELD_AT] = late_marked
    record = {
        "sent": np.ones(sends_s.size, dtype=bool),
        "sent_t": sends_s - 100.0,
        "sent_end_t": ends_s - 100.0,
        "late": late,
        "origin_s": np.float64(100.0),
        "commanded": commanded,
    }
    return received_limit_check(wire.emulator, wire.robot, record=record)


def test_the_late_goal_read_as_a_step_in_time_breaks_the_acceleration_limit() -> None:
    """The event is real: judged as an ordinary goal, the late one is the soak's breach."""
    unmarked = _judged(late_marked=False)
    assert not unmarked.ok and unmarked.worst["acceleration"] > 1.5, unmarked.summary()


def test_a_late_writes_own_step_is_not_judged_for_acceleration_when_the_host_then_holds() -> None:
    judged = _judged()
    assert judged.goals_checked >= 70 and judged.ok, judged.summary()
    assert judged.late_own_steps == 1 and judged.worst["velocity"] > 0.25, judged.summary()


def test_a_goal_sent_too_soon_after_a_late_write_still_breaks_the_limits() -> None:
    """What follows the late goal is judged in full: going on with the move 10 ms after the
    held-up write returned (no hold) carries the late step in its own acceleration."""
    too_soon = _judged(next_after_s=PERIOD_S)
    assert not too_soon.ok and too_soon.worst["acceleration"] > 1.5, too_soon.summary()


def test_a_late_marked_write_whose_goal_came_on_time_is_judged_in_full() -> None:
    """Only lateness the servo saw is left out: a write whose return was late but whose bytes
    came at once is an ordinary goal, and a double step in it breaks the limits."""
    on_time = _judged(arrived_late=False)
    assert not on_time.ok and on_time.late_own_steps == 0 and on_time.worst["acceleration"] > 1.5, on_time.summary()


#: A write held up past the hold gap: its goal reaches the servo 45 ms after the one before, a
#: servo that stopped there meanwhile (the nao_feetech soak and starved-run breaches: a SIGSTOP
#: of the daemon inside the wire write; acceleration up to 4.65x allowed, jerk 18.7x, at one
#: instant on the joints of one arm, the step of a going motion judged as a step from rest).
PAST_THE_GAP_S = 0.035


def test_a_write_held_up_past_the_hold_gap_is_a_step_from_rest_that_breaks_the_limits() -> None:
    """The event is real: unmarked, the late goal is a step from rest of 30 mrad in one period."""
    unmarked = _judged(late_marked=False, held_up_s=PAST_THE_GAP_S)
    assert not unmarked.ok and unmarked.worst["acceleration"] > 5, unmarked.summary()


def test_a_late_writes_own_step_past_the_hold_gap_is_not_judged_for_acceleration() -> None:
    """Its write began 10 ms after the one before, as a step of the going motion; only its
    hold-up inside the write made the servo stop first. Its own acceleration and jerk are what
    the host cannot bound; what follows it (the host holds it) is judged in full."""
    judged = _judged(held_up_s=PAST_THE_GAP_S)
    assert judged.goals_checked >= 70 and judged.ok, judged.summary()
    assert judged.late_own_steps == 1 and judged.worst["velocity"] > 0.25, judged.summary()


def test_a_late_write_that_began_after_the_hold_gap_is_judged_as_a_step_from_rest() -> None:
    """A write that began past the gap was planned from rest: its lateness explains nothing, and
    the step of a going motion in it breaks the limits, marked late or not."""
    from_rest = _judged(held_up_s=0.005, began_after_s=PAST_THE_GAP_S)
    assert not from_rest.ok and from_rest.late_own_steps == 0, from_rest.summary()
    assert from_rest.worst["acceleration"] > 5, from_rest.summary()


def test_a_goal_sent_too_soon_after_a_write_held_up_past_the_gap_still_breaks_the_limits() -> None:
    too_soon = _judged(held_up_s=PAST_THE_GAP_S, next_after_s=PERIOD_S)
    assert not too_soon.ok and too_soon.worst["acceleration"] > 1.5, too_soon.summary()
