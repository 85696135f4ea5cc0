"""Latency, jitter and deadline-miss statistics, in fixed memory.

Why fixed memory: the daemon runs for hours, so samples go into preallocated rings (the most
recent `capacity` values) and percentiles are computed over those on demand, from the stats
printer or the API, never inside the control loop.

Figures (all seconds inside, milliseconds when reported):
- jitter: how late each control cycle started after its absolute deadline;
- pose latency (the headline): for each pose, from the capture time of the newest audio sample
  it depends on to the first bus write that it moves. A pose moves commands from the cycle after
  it is handed over (the controller interpolates from the previous frame towards it), so this is
  the features + model + pipe + playout delay plus the wait for that cycle (at most one control
  period). It is latency *beyond* the model's lookahead, which is the model's own and counted
  apart (`lookahead_ms`);
- write staleness (secondary): for each bus write, the age of the newest audio behind it. Poses
  come at the model's frame rate and writes at the control rate, so the writes between two
  poses carry the same newest audio and grow older by a period each: the figure spans pose
  latency plus up to one frame period (50 ms at 20 fps), however fast the pipeline is. It says
  how old the audio behind the robot's posture is at any moment, not how fast a pose gets out;
- deadline misses: cycles skipped because an earlier one overran a whole period.
"""

from __future__ import annotations

import threading
from dataclasses import asdict, dataclass

import numpy as np


class RollingSamples:
    """The last `capacity` float samples; `add` does no allocation."""

    def __init__(self, capacity: int = 60_000):
        self._values = np.full(capacity, np.nan)
        self._count = 0

    def add(self, value: float) -> None:
        self._values[self._count % self._values.size] = value
        self._count += 1

    @property
    def count(self) -> int:
        return self._count

    def values(self) -> np.ndarray:
        n = min(self._count, self._values.size)
        return self._values[:n] if self._count <= self._values.size else self._values.copy()

    def percentile_ms(self, q: float) -> float:
        v = self.values()
        v = v[np.isfinite(v)]
        return float(np.percentile(v, q) * 1e3) if v.size else float("nan")

    def max_ms(self) -> float:
        v = self.values()
        v = v[np.isfinite(v)]
        return float(v.max() * 1e3) if v.size else float("nan")


@dataclass
class StatsSnapshot:
    """What `--stats` prints and `GET /stats` returns."""

    cycles: int
    missed_deadlines: int
    miss_fraction: float
    jitter_p50_ms: float
    jitter_p99_ms: float
    jitter_max_ms: float
    pose_latency_p50_ms: float
    pose_latency_p99_ms: float
    pose_latency_max_ms: float
    write_staleness_p50_ms: float
    write_staleness_p99_ms: float
    write_staleness_max_ms: float
    lookahead_ms: float
    failed_writes: int
    speaking: bool
    resting_reason: str

    def to_dict(self) -> dict[str, float | int | bool | str]:
        return {k: (None if isinstance(v, float) and v != v else v) for k, v in asdict(self).items()}

    def line(self) -> str:
        return (f"cycles {self.cycles}  missed {self.missed_deadlines} ({self.miss_fraction:.3%})  "
                f"jitter p50 {self.jitter_p50_ms:.3f} p99 {self.jitter_p99_ms:.3f} max {self.jitter_max_ms:.3f} ms  "
                f"pose latency p50 {self.pose_latency_p50_ms:.1f} p99 {self.pose_latency_p99_ms:.1f} ms  "
                f"write staleness p50 {self.write_staleness_p50_ms:.1f} p99 {self.write_staleness_p99_ms:.1f} ms "
                f"(beyond lookahead {self.lookahead_ms:.0f} ms)  failed writes {self.failed_writes}  "
                f"{'speech' if self.speaking else 'silence'}"
                f"{'' if not self.resting_reason else '  resting: ' + self.resting_reason}")


class RuntimeStats:
    """Counters the control loop updates every cycle (cheap) and readers snapshot (rarely)."""

    def __init__(self, lookahead_s: float, capacity: int = 60_000):
        self.lookahead_s = lookahead_s
        self.jitter = RollingSamples(capacity)
        self.pose_latency = RollingSamples(capacity)
        self.write_staleness = RollingSamples(capacity)
        self.cycles = 0
        self.missed = 0
        self.failed_writes = 0
        self.speaking = False
        self.resting_reason = ""
        self._lock = threading.Lock()

    def record_cycle(self, lateness_s: float, skipped: int) -> None:
        with self._lock:
            self.cycles += 1
            self.missed += skipped
            self.jitter.add(max(0.0, lateness_s))

    def record_write(self, ok: bool, staleness_s: float | None) -> None:
        """One bus write: whether it went out, and the age of the newest audio behind it."""
        with self._lock:
            if not ok:
                self.failed_writes += 1
            elif staleness_s is not None:
                self.write_staleness.add(staleness_s)

    def record_pose_latency(self, latency_s: float) -> None:
        """A pose's first write: seconds from its newest audio's capture to that write."""
        with self._lock:
            self.pose_latency.add(latency_s)

    def snapshot(self) -> StatsSnapshot:
        with self._lock:
            total = self.cycles + self.missed
            return StatsSnapshot(
                cycles=self.cycles, missed_deadlines=self.missed,
                miss_fraction=self.missed / total if total else 0.0,
                jitter_p50_ms=self.jitter.percentile_ms(50), jitter_p99_ms=self.jitter.percentile_ms(99),
                jitter_max_ms=self.jitter.max_ms(),
                pose_latency_p50_ms=self.pose_latency.percentile_ms(50),
                pose_latency_p99_ms=self.pose_latency.percentile_ms(99),
                pose_latency_max_ms=self.pose_latency.max_ms(),
                write_staleness_p50_ms=self.write_staleness.percentile_ms(50),
                write_staleness_p99_ms=self.write_staleness.percentile_ms(99),
                write_staleness_max_ms=self.write_staleness.max_ms(), lookahead_ms=self.lookahead_s * 1e3,
                failed_writes=self.failed_writes, speaking=self.speaking, resting_reason=self.resting_reason)
