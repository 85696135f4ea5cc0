"""Each control cycle's goal write: planned for the moment it leaves, sent, and the limiter told
what really happened; a write that would reach the servos too soon or at the limiter's hold
edge is skipped, and each kind of skip is counted.

Apart from the control loop (`runtime.control_loop`, which decides what the robot should do and
records it) because this is the part that keeps the limiter's picture of the servos true: it
alone talks to the bus's write path, and what it counts is what the timing tests read.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gesture_robot.robot.bus import WRITE_BUDGET_SHARE, ServoBus
from gesture_robot.runtime.clocks import Clock, MonotonicClock

if TYPE_CHECKING:
    from gesture_robot.control import GestureController
    from gesture_robot.description import RobotDescription

log = logging.getLogger(__name__)

#: No write leaves sooner than this fraction of the control period after the previous one: a
#: cycle whose turn comes too soon after a late write is skipped (the limiter bounds any step by
#: the real elapsed time, but a servo and its encoder cannot resolve steps that close).
MIN_WRITE_GAP_SHARE = 0.5
#: How much later than the host's send a goal may reach a servo (s): one full-speed USB frame
#: (1 ms, USB 2.0 section 5.8: bulk transfers to the adapter go out in 1 ms frames) plus a
#: thread wake-up at the receiving end.
DELIVERY_JITTER_S = 0.002
#: What became of a cycle's command (`GoalWrites.send`).
SENT, REFUSED, TOO_SOON, AT_HOLD_EDGE = "sent", "refused", "too soon", "at the hold edge"
AFTER_LATE = "after a late write"
#: The outcomes that send nothing and leave the limiter as it was (the cycle is skipped).
SKIPPED = (TOO_SOON, AT_HOLD_EDGE, AFTER_LATE)


@dataclass(frozen=True)
class WriteResult:
    """One cycle's write: `outcome` (SENT | REFUSED | TOO_SOON | AT_HOLD_EDGE | AFTER_LATE), the
    command (the previous one where nothing was sent), when it left (or the write returned, or was
    planned), whether it may have left late (its write returned more than `late_after_s` after
    its plan), where the limiter was re-seeded this cycle (rad, NaN for joints not read; None: no
    re-seed), and when the write returned (`left_by_s`: the bytes left between `written_s` and it;
    None where the bus has no wire stamps)."""

    outcome: str
    commanded: np.ndarray
    written_s: float
    late: bool
    reseed_rad: np.ndarray | None = None
    left_by_s: float | None = None


class GoalWrites:
    """Plans, sends and accounts each cycle's goals for `controller` on `bus`, on `clock`."""

    def __init__(self, robot: RobotDescription, bus: ServoBus, controller: GestureController, clock: Clock):
        self.robot = robot
        self.bus = bus
        self.controller = controller
        self.clock = clock
        period_s = controller.control_period_s
        self.min_write_gap_s = MIN_WRITE_GAP_SHARE * period_s
        #: A command planned longer ago than this is planned again before it is written (the thread
        #: was preempted while planning); one that left this late is reported to the limiter.
        self.send_slip_s = WRITE_BUDGET_SHARE * period_s
        #: The port starts a write at most one slip after its plan (its deadline check); one whose
        #: wire write returned more than a further slip after that was held up inside the write and
        #: may have left that late (`_after_late_write`). Within it, the bytes left at most two
        #: slips after the plan: a few microseconds in the write itself are no hold-up.
        self.late_after_s = 2 * self.send_slip_s
        #: A write this close to the limiter's hold gap after the previous one is not sent (`_at_hold_edge`):
        #: where each goal left (up to two slips after its plan) and its delivery jitter.
        self.hold_edge_s = min(self.late_after_s + DELIVERY_JITTER_S, 0.5 * period_s)
        self.last_sent_s: float | None = None  # when the last command left (clock base)
        self.last_refused_s: float | None = None  # when a command was last not sent (clock base)
        #: After a write that may have left late, nothing is sent before this (`_write`).
        self.quiet_until_s: float | None = None
        self.writes_skipped_too_soon = 0
        self.writes_skipped_at_hold_edge = 0
        self.writes_skipped_after_late = 0
        self.replanned_writes = 0
        self.late_writes = 0  # left more than send_slip_s after their plan

    def send(self, now_s: float, last_commanded: np.ndarray) -> WriteResult:
        """Plan the command for the moment it leaves, send it, tell the limiter what happened.

        TOO_SOON: the cycle came less than `min_write_gap_s` after the previous write (a late
        cycle's successor); REFUSED: the bus did not send it (re-seed pending, port lost, lock
        busy), and the limiter forgets it, so the next step is bounded from what the servos really
        got; AT_HOLD_EDGE: it would leave about the limiter's hold gap after the previous write
        (`_at_hold_edge`). The skips return `last_commanded`."""
        seed = self.bus.take_reseed()  # may wait for a reconnect's set-up: before planning
        plan_s = max(now_s, self.clock.now())
        reseed_rad = self._reseed(seed, plan_s) if seed is not None else None
        if self.quiet_until_s is not None and plan_s < self.quiet_until_s:
            self.writes_skipped_after_late += 1
            return WriteResult(AFTER_LATE, last_commanded, plan_s, False, reseed_rad)
        if self.last_sent_s is not None and plan_s - self.last_sent_s < self.min_write_gap_s:
            self.writes_skipped_too_soon += 1
            return WriteResult(TOO_SOON, last_commanded, plan_s, False, reseed_rad)
        if self._skip_at_hold_edge(plan_s):
            return WriteResult(AT_HOLD_EDGE, last_commanded, plan_s, False, reseed_rad)
        commanded = self.controller.step(plan_s)
        if self.clock.now() - plan_s > self.send_slip_s:
            # Preempted while planning: the command would leave late for the time it was planned
            # for; plan it again for now (once: the write follows at once).
            replanned = self._replan()
            if replanned is None:
                return WriteResult(AT_HOLD_EDGE, last_commanded, self.clock.now(), False, reseed_rad)
            commanded, plan_s = replanned
        dropped_before = self.bus.stats.stale_writes
        result = self._write(commanded, plan_s, reseed_rad)
        if result.outcome == REFUSED and self.bus.stats.stale_writes > dropped_before:
            # Held up on its way to the wire, so the bus dropped it (it never sends late): planned
            # again for now and written at once, so the servos do not wait a whole cycle for a goal.
            replanned = self._replan()
            if replanned is None:
                return WriteResult(AT_HOLD_EDGE, last_commanded, self.clock.now(), False, reseed_rad)
            result = self._write(*replanned, reseed_rad)
        return result

    def _replan(self) -> tuple[np.ndarray, float] | None:
        """The command planned again for now, the limiter's last step undone first: (command, its
        plan time), or None where now is at the hold edge (that cycle sends nothing)."""
        self.controller.limiter.not_sent()
        plan_s = self.clock.now()
        if self._skip_at_hold_edge(plan_s):
            return None
        self.replanned_writes += 1
        return self.controller.step(plan_s), plan_s

    def _reseed(self, seed: np.ndarray, plan_s: float) -> np.ndarray:
        """Re-seed the controller from where the bus found the servos (back after a reconnect);
        where the limiter now starts, NaN for the joints not read."""
        self.controller.reseed(seed, plan_s)
        known = np.isfinite(seed)
        log.info(
            "motion re-seeded from where the servos are (%s)",
            "all joints" if known.all() else ", ".join(np.array(self.robot.joint_names)[known]),
        )
        return np.where(known, self.controller.limiter.position, np.nan)

    def _write(self, commanded: np.ndarray, plan_s: float, reseed_rad: np.ndarray | None) -> WriteResult:
        # A command must leave within the slip of the time it was planned for (the bus sends
        # nothing later; on the machine's clock only, the one the bus stamps with).
        on_machine_clock = isinstance(self.clock, MonotonicClock)
        not_after_s = plan_s + self.send_slip_s if on_machine_clock else None
        ok = self.bus.write_goals(commanded, not_after_s=not_after_s)
        written_s = self.clock.now()
        if not ok:
            self.controller.limiter.not_sent()
            self.last_refused_s = written_s
            return WriteResult(REFUSED, commanded, written_s, False, reseed_rad)
        # When the bytes left: between the bus's own stamps just before and just after the wire
        # write where it has a wire and shares our clock (the thread may be held up after the
        # write returned; that does not make the command late).
        stamped = self.bus.last_goal_sent_s if on_machine_clock else None
        ended = self.bus.last_goal_sent_end_s if on_machine_clock else None
        sent_s = written_s if stamped is None else stamped
        left_by_s = sent_s if ended is None else max(sent_s, ended)
        late = left_by_s - plan_s > self.late_after_s
        if late:
            self._after_late_write(left_by_s)
        # The too-soon rule counts from when the bytes may have left at the latest, not from the
        # plan: a write that left within its slip after the plan (or was held up inside the write
        # itself) would otherwise let the next one follow closer than the gap.
        self.last_sent_s = left_by_s
        return WriteResult(SENT, commanded, sent_s, late, reseed_rad, left_by_s if ended is not None else None)

    def _after_late_write(self, left_by_s: float) -> None:
        """The write was held up between its deadline check and the wire (preempted, SIGSTOP: a
        window no check can close), so its bytes left at some moment up to `left_by_s`, perhaps
        late for the step it carries. Its own arrival cannot be undone; what follows it can be
        made safe: the limiter counts it as sent at `left_by_s`, and nothing more is sent until
        the servos surely stand at it (the limiter's hold gap and its edge after `left_by_s`), so
        the next step is one from rest wherever in that window the bytes really left. Without
        this the next goal was planned from a velocity the servo never had."""
        self.controller.limiter.sent_at(left_by_s)
        self.late_writes += 1
        self.quiet_until_s = left_by_s + self.controller.limiter.hold_gap_s + self.hold_edge_s

    def _skip_at_hold_edge(self, plan_s: float) -> bool:
        """`_at_hold_edge`, counted in `writes_skipped_at_hold_edge` when it holds (that cycle sends nothing)."""
        if not self._at_hold_edge(plan_s):
            return False
        self.writes_skipped_at_hold_edge += 1
        return True

    def _at_hold_edge(self, plan_s: float) -> bool:
        """Would a command planned for `plan_s` leave within `hold_edge_s` of the limiter's hold gap
        after the previous one? The limiter bounds a step after more than the gap as a step from
        rest (the servo reached its last goal and stopped) and a shorter one as a continuing
        motion; near the gap which of the two the servo really does depends on when each goal
        reached it, known only to within a write's slip after its plan and its delivery jitter.
        A moving joint's next step cannot fit both (a continuing step judged from rest reads as
        up to 20x the acceleration limit, measured at servos back from a power loss, whose set-up
        held the bus for two cycles), so that cycle sends nothing: the servos stand at their
        last goals, and a later cycle's step is clearly one from rest."""
        limiter = self.controller.limiter
        if limiter.last_sent_s is None:
            return False
        return abs(plan_s - limiter.last_sent_s - limiter.hold_gap_s) <= self.hold_edge_s
