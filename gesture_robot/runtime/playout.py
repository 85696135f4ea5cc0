"""Playout of 20 fps poses on the control clock: a small adaptive jitter buffer.

Why: the model stage may deliver poses in bursts (a feature extractor may finish several frames
at once: 0.25 s of frames at a time for segmented prosody), while the robot must move through
them at the model's rate. Pose k is due at `anchor + k / fps`. A pose that arrives after its due
time pushes the anchor later by exactly its lateness (the buffer grows to the burst size); when
every pose of the last `shrink_window_s` arrived with slack to spare, the anchor moves earlier by
that spare slack (the buffer shrinks back), so one hiccup does not add latency for the rest of
the run.

Poses arrive, and are handed on, only at control cycles, so every slack is a whole number of
control periods give or take the cycles' start jitter. `tolerance_s` (well under a period,
well over that jitter) absorbs the jitter: a pose due within it counts as due now and one late by
less than it as on time. Without it, a pose whose due time fell a few microseconds after its
arrival cycle would wait a whole period for the next one, on every pose.
"""

from __future__ import annotations

import logging
from collections import deque

from gesture_robot.runtime.pipeline import PoseFrame

log = logging.getLogger(__name__)


class PosePlayout:
    def __init__(self, fps: float, tolerance_s: float = 0.001, shrink_window_s: float = 5.0):
        self.frame_s = 1.0 / fps
        self.tolerance_s = tolerance_s
        self.shrink_window_s = shrink_window_s
        self.anchor_s: float | None = None
        self._pending: deque[PoseFrame] = deque()
        self._window_start_s = 0.0
        self._window_min_slack_s = float("inf")
        self._delay = 0.0

    def due_s(self, frame_index: int) -> float:
        return self.anchor_s + frame_index * self.frame_s

    @property
    def delay_s(self) -> float:
        """How long poses currently wait, at most, beyond their arrival (the buffer size)."""
        return self._delay

    def arrive(self, pose: PoseFrame, now_s: float) -> None:
        if self.anchor_s is None:
            self.anchor_s = now_s - pose.frame_index * self.frame_s
            self._window_start_s = now_s
        slack = self.due_s(pose.frame_index) - now_s
        if slack < -self.tolerance_s:
            self.anchor_s -= slack
            self._delay -= slack
            log.debug("pose %d arrived %.0f ms late: playout delay now %.0f ms", pose.frame_index,
                      -slack * 1e3, self._delay * 1e3)
            slack = 0.0
        self._window_min_slack_s = min(self._window_min_slack_s, slack)
        self._pending.append(pose)

    def _maybe_shrink(self, now_s: float) -> None:
        if now_s - self._window_start_s < self.shrink_window_s:
            return
        spare = self._window_min_slack_s
        if self.tolerance_s < spare != float("inf"):
            self.anchor_s -= spare
            self._delay = max(0.0, self._delay - spare)
        self._window_start_s = now_s
        self._window_min_slack_s = float("inf")

    def due(self, now_s: float) -> list[PoseFrame]:
        """Poses whose time has come, oldest first (usually zero or one per control cycle)."""
        if self.anchor_s is None:
            return []
        self._maybe_shrink(now_s)
        out = []
        while self._pending and self.due_s(self._pending[0].frame_index) <= now_s + self.tolerance_s:
            out.append(self._pending.popleft())
        return out

    def clear(self) -> None:
        self._pending.clear()
