"""Control cycles aligned with the poses' arrivals: the wait for a cycle taken out of pose latency.

Why: poses come at the model's frame rate, each soon after the audio block that completes it
(the audio is paced by its own clock: a file in real time, a sound card), and the control loop
runs on its own grid of absolute deadlines. A pose waits in the queue from its arrival to the next
cycle's start: anywhere from nothing to a whole control period, and the same for every pose of a
run, since both clocks tick at steady rates (measured 1.8 ms in one run and 8.0 ms in the next,
`bench --only runtime`, 100 Hz). Moving the cycles' phase to just after the poses' usual arrival
makes that wait a fraction of a millisecond.

How: the arrival phase of each pose (its receipt time modulo the control period, relative to the
cycle that took it) is collected for a window of poses; the arrivals form a cluster on that
circle (found after its largest empty gap); the cycles move to `quantile` of the cluster plus
`margin_s`. The scheduler moves its grid a little per cycle (`DeadlineScheduler.shift`), so no
cycle is much shorter or longer than a period; the phases measured while it moves are dropped.
Where arrivals spread over most of a period (a loaded machine), no phase would help and the
grid stays. The grid keeps following in later windows (a sound card's clock drifts against the
machine's).
"""

from __future__ import annotations

import logging

import numpy as np

from gesture_robot.runtime.scheduler import DeadlineScheduler

log = logging.getLogger(__name__)

#: Poses per window: 5 s at 20 fps; the first window is short (half a second), so the grid is in
#: place before most poses of a run have waited.
WINDOW_POSES = 100
FIRST_WINDOW_POSES = 10
#: The share of arrivals a cycle should find already there, and the extra wait allowed behind them.
#: A pose that misses its cycle waits a whole period, so the pose latency's p99 stays below a period
#: only while fewer than 1 % miss: 99.5 %, not 98 % (with which up to 2 % missed by design).
ARRIVAL_QUANTILE = 0.995
MARGIN_S = 0.0005
#: A shift smaller than this is not worth a move; a cluster wider than this share of the period
#: is not one.
DEADBAND_S = 0.0002
MAX_SPREAD_SHARE = 0.6


def cycle_shift_s(
    phases_s: np.ndarray, period_s: float, quantile: float = ARRIVAL_QUANTILE, margin_s: float = MARGIN_S
) -> float:
    """How far to move the cycle grid (s, in (-period/2, period/2]; positive = later) so that
    cycles start just after `quantile` of arrivals whose phases after a cycle start are
    `phases_s` (each in [0, period)); 0.0 where they spread over more than `MAX_SPREAD_SHARE`."""
    phases = np.sort(np.mod(np.asarray(phases_s, dtype=float), period_s))
    if phases.size == 0:
        return 0.0
    gaps = np.diff(np.append(phases, phases[0] + period_s))
    start = phases[(int(np.argmax(gaps)) + 1) % phases.size]  # the cluster begins after the widest gap
    relative = np.mod(phases - start, period_s)
    end = float(np.quantile(relative, quantile))
    if end > MAX_SPREAD_SHARE * period_s:
        return 0.0
    shift = float(np.mod(start + end + margin_s, period_s))
    if shift > period_s / 2:
        shift -= period_s
    return shift if abs(shift) > DEADBAND_S else 0.0


class CycleAligner:
    """Collects arrival phases for the control loop and says, once per window, how far to move."""

    def __init__(self, period_s: float, window_poses: int = WINDOW_POSES, first_window_poses: int = FIRST_WINDOW_POSES):
        # Made before the loop runs live: numpy's first quantile imports numpy.ma (10-50 ms,
        # holding the GIL), which would otherwise stall the control thread at its first window.
        cycle_shift_s(np.zeros(2), period_s)
        self.period_s = period_s
        self.window_poses = window_poses
        self._window = first_window_poses
        self._phases: list[float] = []
        self.shifts = 0  # moves asked for (a figure for the log)

    def arrived(self, received_s: float, cycle_s: float) -> None:
        """A pose received at `received_s` was taken by the cycle that started at `cycle_s`."""
        self._phases.append((received_s - cycle_s) % self.period_s)

    def drop(self) -> None:
        """Forget the phases collected (the grid is moving: they no longer hold)."""
        self._phases.clear()

    def shift_s(self) -> float:
        """The move of the grid once a window is full (then a new window starts); 0.0 otherwise."""
        if len(self._phases) < self._window:
            return 0.0
        shift = cycle_shift_s(np.array(self._phases), self.period_s)
        self._phases.clear()
        self._window = self.window_poses
        if shift:
            self.shifts += 1
        return shift

    def steer(self, scheduler: DeadlineScheduler) -> None:
        """After a cycle: move the scheduler's grid where a full window says; the phases measured
        while it moves are dropped."""
        if scheduler.shifting:
            self.drop()
            return
        shift_s = self.shift_s()
        if shift_s:
            log.debug("control cycles move %+.2f ms to just after the poses' arrivals", shift_s * 1e3)
            scheduler.shift(shift_s)
