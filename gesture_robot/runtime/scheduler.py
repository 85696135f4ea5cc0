"""A periodic loop on absolute deadlines: sleep until shortly before, then spin to the deadline.

Why absolute deadlines: deadline k is `start + k * period`, so errors never accumulate (a
relative `sleep(period)` drifts by every cycle's work time). Why sleep-then-spin: the OS wakes a
sleeping thread up to a few hundred microseconds late; sleeping until `spin_s` before the
deadline and busy-waiting the rest lands within microseconds, at the cost of `spin_s / period`
of one core (5 % for the default 0.5 ms at the default period).

A deadline is *missed* when a cycle starts after the next cycle's deadline had already passed
(the previous cycle overran a whole period). Missed cycles are skipped, not run in a burst: a
bus must never receive a backlog of stale goals at once.
"""

from __future__ import annotations

from dataclasses import dataclass

from gesture_robot.runtime.clocks import Clock


@dataclass(frozen=True)
class Tick:
    """One cycle: its index, its deadline and when it really started (seconds, clock base)."""

    index: int
    deadline_s: float
    started_s: float
    skipped: int          # deadlines missed (skipped) just before this one

    @property
    def lateness_s(self) -> float:
        return self.started_s - self.deadline_s


class DeadlineScheduler:
    """`wait_next()` blocks until the next deadline and returns its `Tick`."""

    def __init__(self, clock: Clock, period_s: float, spin_s: float = 0.0005,
                 start_s: float | None = None):
        if period_s <= 0:
            raise ValueError(f"period_s must be positive, got {period_s}")
        self.clock = clock
        self.period_s = float(period_s)
        self.spin_s = min(max(0.0, spin_s), self.period_s)
        self.start_s = clock.now() if start_s is None else float(start_s)
        self._next_index = 0
        self.missed = 0
        self.cycles = 0

    def deadline(self, index: int) -> float:
        return self.start_s + index * self.period_s

    def _skip_missed(self, now_s: float) -> int:
        """Move past deadlines that are already a whole period gone; return how many."""
        late_by = now_s - self.deadline(self._next_index)
        if late_by < self.period_s:
            return 0
        skipped = int(late_by // self.period_s)
        self._next_index += skipped
        return skipped

    def wait_next(self) -> Tick:
        skipped = self._skip_missed(self.clock.now())
        self.missed += skipped
        deadline_s = self.deadline(self._next_index)
        remaining = deadline_s - self.clock.now()
        if remaining > self.spin_s:
            self.clock.sleep(remaining - self.spin_s)
        while self.clock.now() < deadline_s:
            if not self.clock.can_spin:   # a virtual clock only moves when slept on
                self.clock.sleep(deadline_s - self.clock.now())
        tick = Tick(self._next_index, deadline_s, self.clock.now(), skipped)
        self._next_index += 1
        self.cycles += 1
        return tick
