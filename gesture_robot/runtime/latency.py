"""Latency, jitter and deadline-miss statistics, in fixed memory.

Why fixed memory: the daemon runs for hours, so samples go into preallocated rings (the most
recent `capacity` values) and percentiles are computed over those on demand, from the stats
printer or the API, never inside the control loop.

Figures (all seconds inside, milliseconds when reported):
- jitter: how late each control cycle started after its absolute deadline;
- processing latency: for each bus write, the time since the newest audio sample that
  influenced the command was captured (this is latency *beyond* the model's lookahead). A pose
  moves commands from the cycle after it is handed over (the controller interpolates from the
  previous frame towards it), and poses come at the model's 20 fps while writes come at the
  control rate, so the writes between two poses carry the same newest audio and age by a
  control period each: at 100 Hz the figure spans the pipeline's own delay plus 10 to 50 ms,
  and its p99 cannot be below ~50 ms however fast the features, the model and the playout are
  (measured with the MFCC demo model: features + model + pipe 2-3 ms, then waiting for the
  next control cycle 0-10 ms);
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
    latency_p50_ms: float
    latency_p99_ms: float
    latency_max_ms: float
    lookahead_ms: float
    failed_writes: int
    speaking: bool
    resting_reason: str

    def to_dict(self) -> dict[str, float | int | bool | str]:
        return {k: (None if isinstance(v, float) and v != v else v) for k, v in asdict(self).items()}

    def line(self) -> str:
        return (f"cycles {self.cycles}  missed {self.missed_deadlines} ({self.miss_fraction:.3%})  "
                f"jitter p50 {self.jitter_p50_ms:.3f} p99 {self.jitter_p99_ms:.3f} max {self.jitter_max_ms:.3f} ms  "
                f"latency beyond lookahead p50 {self.latency_p50_ms:.1f} p99 {self.latency_p99_ms:.1f} ms "
                f"(lookahead {self.lookahead_ms:.0f} ms)  failed writes {self.failed_writes}  "
                f"{'speech' if self.speaking else 'silence'}"
                f"{'' if not self.resting_reason else '  resting: ' + self.resting_reason}")


class RuntimeStats:
    """Counters the control loop updates every cycle (cheap) and readers snapshot (rarely)."""

    def __init__(self, lookahead_s: float, capacity: int = 60_000):
        self.lookahead_s = lookahead_s
        self.jitter = RollingSamples(capacity)
        self.latency = RollingSamples(capacity)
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

    def record_write(self, ok: bool, latency_s: float | None) -> None:
        with self._lock:
            if not ok:
                self.failed_writes += 1
            elif latency_s is not None:
                self.latency.add(latency_s)

    def snapshot(self) -> StatsSnapshot:
        with self._lock:
            total = self.cycles + self.missed
            return StatsSnapshot(
                cycles=self.cycles, missed_deadlines=self.missed,
                miss_fraction=self.missed / total if total else 0.0,
                jitter_p50_ms=self.jitter.percentile_ms(50), jitter_p99_ms=self.jitter.percentile_ms(99),
                jitter_max_ms=self.jitter.max_ms(),
                latency_p50_ms=self.latency.percentile_ms(50), latency_p99_ms=self.latency.percentile_ms(99),
                latency_max_ms=self.latency.max_ms(), lookahead_ms=self.lookahead_s * 1e3,
                failed_writes=self.failed_writes, speaking=self.speaking, resting_reason=self.resting_reason)
