"""Features + model stage: audio blocks in, 3D poses out, one per model frame (20 fps).

`GesturePipeline` is pure (no threads, no clock): it is the same object in the live daemon's
model process (`model_process`), in `--fast` runs and in tests.

Timing: pose k is centred on feature frame k and is only complete once frame k + future_frames
exists, so it leaves here `lookahead_s` after its own audio. Each `PoseFrame` carries the
capture time of the newest audio sample that was fed in before it was computed, so the control
loop can account for latency beyond that lookahead. A chunk holding several blocks (the model
stage fell behind, or a fast run) is fed in `STAMP_SECONDS` pieces, each stamped with its own
newest sample's time, so a pose completed early in the chunk is not credited with audio that
arrived after it could have been computed (that would hide latency). Speech activity is attached per pose at the
pose's own frame (not at the newest audio), so the robot rests when the gesture's own speech is
silent, not `lookahead_s` early.
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass

import numpy as np

from gesture_robot.audio.vad import SpeechActivity
from gesture_robot.model.protocol import PoseModel

log = logging.getLogger(__name__)

#: Granularity of the audio capture times that poses carry: a microphone block at the shipped
#: config's [audio] block_seconds.
STAMP_SECONDS = 0.01


@dataclass(frozen=True)
class PoseFrame:
    """One model output frame.

    positions: (J, 3) float32 in the model's skeleton frame and units.
    frame_index: model frame number since the start (20 fps).
    newest_audio_s: monotonic capture time of the newest audio sample that influenced it.
    speaking: speech activity at this pose's own frame.
    computed_s: monotonic time the model stage had it ready to send (NaN where not stamped).
    received_s: monotonic time the daemon took it off the pipe (NaN where not stamped).
    audio_level_db: RMS level of the audio at this pose's own frame, dB re full scale (the console plots it).
    The two stamps split pose latency into its stages (`latency.POSE_LATENCY_PARTS`).
    """

    positions: np.ndarray
    frame_index: int
    newest_audio_s: float
    speaking: bool
    computed_s: float = float("nan")
    received_s: float = float("nan")
    audio_level_db: float = float("nan")


#: The level reported for digital silence (dB re full scale).
SILENCE_LEVEL_DB = -120.0


def level_db(samples: np.ndarray) -> float:
    """RMS level of `samples` in dB re full scale (floored at SILENCE_LEVEL_DB)."""
    # A dot product, not np.mean of squares: one call instead of several, 100 times a second live.
    values = np.asarray(samples, dtype=np.float64).reshape(-1)
    mean_square = float(np.dot(values, values)) / values.size if values.size else 0.0
    return max(SILENCE_LEVEL_DB, 10.0 * np.log10(mean_square)) if mean_square > 0 else SILENCE_LEVEL_DB


class GesturePipeline:
    """StreamingExtractor -> PoseStreamer (per analysis phase, averaged: `SteadiedPoseStream`),
    plus speech activity per model frame.

    `analysis_phases`: None takes the recipe's (steadied where the recipe asks for it); 1 is the
    plain single analysis (`--exact`)."""

    def __init__(
        self,
        model: PoseModel,
        input_sample_rate: int,
        vad_aggressiveness: int = 2,
        silence_to_rest_seconds: float = 0.6,
        analysis_phases: int | None = None,
    ):
        from gesture_robot.model.steadied import SteadiedPoseStream

        self.model = model
        self.input_sample_rate = int(input_sample_rate)
        self.poses = SteadiedPoseStream(model, self.input_sample_rate, analysis_phases)
        self.bandwidth = model.bandwidth_guard(stream_rate=self.input_sample_rate)
        self.activity = SpeechActivity(
            self.input_sample_rate, vad_aggressiveness, silence_to_rest_seconds=silence_to_rest_seconds
        )
        self.lookahead_s = model.future_frames / model.fps
        self.stamp_samples = max(1, int(round(STAMP_SECONDS * self.input_sample_rate)))
        self._speaking_by_frame: deque[bool] = deque()
        self._level_by_frame: deque[float] = deque()
        self._frames_in = 0
        self._poses_out = 0
        #: Input samples per pose (the model's frame period), and where the piece of a push that
        #: completed the newest pose began (None before the first): `samples_to_next_pose`.
        self._pose_period_samples = int(self.input_sample_rate / model.fps)
        self._samples_in = 0
        self._last_pose_piece_start: int | None = None

    def push(self, samples: np.ndarray, newest_audio_s: float) -> list[PoseFrame]:
        """Feed (n,) float32 samples at `input_sample_rate` whose last one was captured at monotonic
        time `newest_audio_s`; return the poses they completed."""
        out: list[PoseFrame] = []
        n = samples.size
        for begin in range(0, n, self.stamp_samples):
            end = min(n, begin + self.stamp_samples)
            out += self._push_piece(samples[begin:end], newest_audio_s - (n - end) / self.input_sample_rate)
        return out

    def samples_to_next_pose(self) -> int:
        """How many more input samples the next pose can need at the least: the live model stage
        reads the blocks before those together (`model_child._next_read`: fewer wake-ups than
        one per audio block), and no pose comes later than fed block by block. Poses complete one frame period
        apart, so the next one cannot complete before a period after the start of the push that
        completed the newest (that push held its last sample; a push is fed in pieces of
        `STAMP_SECONDS`, so the piece that did); 1 before the first pose."""
        if self._last_pose_piece_start is None:
            return 1
        return max(1, self._last_pose_piece_start + self._pose_period_samples + 1 - self._samples_in)

    def _push_piece(self, samples: np.ndarray, newest_audio_s: float) -> list[PoseFrame]:
        if samples.size == 0:
            return []
        speaking = self.activity.push(samples)
        self.bandwidth.push(samples)
        new_frames, positions = self.poses.push(samples)
        if len(positions):
            self._last_pose_piece_start = self._samples_in
        self._samples_in += samples.size
        level = level_db(samples)
        self._speaking_by_frame.extend([speaking] * new_frames)
        self._level_by_frame.extend([level] * new_frames)
        self._frames_in += new_frames
        out = []
        for pose in positions:
            frame_speaking = self._speaking_by_frame.popleft() if self._speaking_by_frame else speaking
            frame_level = self._level_by_frame.popleft() if self._level_by_frame else level
            out.append(
                PoseFrame(
                    np.asarray(pose, dtype=np.float32),
                    self._poses_out,
                    newest_audio_s,
                    frame_speaking,
                    audio_level_db=frame_level,
                )
            )
            self._poses_out += 1
        return out
