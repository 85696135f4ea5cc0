"""Features + model stage: audio blocks in, 3D poses out, one per model frame (20 fps).

`GesturePipeline` is pure (no threads, no clock): it is the same object in the live daemon, in
`--fast` runs and in tests. `FeaturesThread` runs it on live audio and hands poses to the
control loop through a bounded queue.

Timing: pose k is centred on feature frame k and is only complete once frame k + future_frames
exists, so it leaves here `lookahead_s` after its own audio. Each `PoseFrame` carries the
capture time of the newest audio sample that was fed in before it was computed, so the control
loop can account for latency beyond that lookahead. Speech activity is attached per pose at the
pose's own frame (not at the newest audio), so the robot rests when the gesture's own speech is
silent, not `lookahead_s` early.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

from gesture_robot.audio.sources import SpeechSource
from gesture_robot.audio.vad import SpeechActivity
from gesture_robot.runtime.watchdog import Watchdog

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PoseFrame:
    """One model output frame.

    positions: (J, 3) float32 in the model's skeleton frame and units.
    frame_index: model frame number since the start (20 fps).
    newest_audio_s: monotonic capture time of the newest audio sample that influenced it.
    speaking: speech activity at this pose's own frame.
    """

    positions: np.ndarray
    frame_index: int
    newest_audio_s: float
    speaking: bool


class GesturePipeline:
    """StreamingExtractor -> PoseStreamer, plus speech activity per model frame."""

    def __init__(self, model, input_sample_rate: int, vad_aggressiveness: int = 2,
                 silence_to_rest_seconds: float = 0.6):
        from gesture_robot.audio import StreamingExtractor

        self.model = model
        self.input_sample_rate = int(input_sample_rate)
        self.extractor = StreamingExtractor(model.recipe, self.input_sample_rate)
        self.streamer = model.streamer()
        self.activity = SpeechActivity(self.input_sample_rate, vad_aggressiveness,
                                       silence_to_rest_seconds=silence_to_rest_seconds)
        self.lookahead_s = model.future_frames / model.fps
        self._speaking_by_frame: deque[bool] = deque()
        self._frames_in = 0
        self._poses_out = 0

    def push(self, samples: np.ndarray, newest_audio_s: float) -> list[PoseFrame]:
        """Feed (n,) float32 samples at `input_sample_rate`; return the poses they completed."""
        if samples.size == 0:
            return []
        speaking = self.activity.push(samples)
        features = self.extractor.push(samples)
        if features.shape[0] == 0:
            return []
        self._speaking_by_frame.extend([speaking] * features.shape[0])
        self._frames_in += features.shape[0]
        positions = self.streamer.push(features)
        out = []
        for pose in positions:
            frame_speaking = self._speaking_by_frame.popleft() if self._speaking_by_frame else speaking
            out.append(PoseFrame(np.asarray(pose, dtype=np.float32), self._poses_out, newest_audio_s,
                                 frame_speaking))
            self._poses_out += 1
        return out


class FeaturesThread(threading.Thread):
    """Reads the source, runs the pipeline, puts `PoseFrame`s into `poses` (bounded: when the
    control loop falls behind, the oldest pose is dropped — a stale gesture is worth nothing).

    Beats the watchdog's "model" stage every iteration, so a pipeline step taking longer than the
    model limit (200 ms) makes the robot rest until it catches up.
    """

    def __init__(self, source: SpeechSource, pipeline: GesturePipeline, poses: "queue.Queue[PoseFrame]",
                 watchdog: Watchdog, stop: threading.Event):
        super().__init__(name="features+model", daemon=True)
        self.source = source
        self.pipeline = pipeline
        self.poses = poses
        self.watchdog = watchdog
        self.stop_event = stop
        self.dropped_poses = 0
        self.error: BaseException | None = None

    def _offer(self, pose: PoseFrame) -> None:
        while True:
            try:
                self.poses.put_nowait(pose)
                return
            except queue.Full:
                try:
                    self.poses.get_nowait()
                    self.dropped_poses += 1
                except queue.Empty:
                    pass

    def run(self) -> None:
        import torch

        torch.set_num_threads(1)
        self.watchdog.arm("model")
        try:
            while not self.stop_event.is_set():
                self.watchdog.beat("model")
                self.source.supervise()
                chunk = self.source.read(timeout_s=0.02)
                for pose in self.pipeline.push(chunk.samples, chunk.newest_sample_time_s):
                    self._offer(pose)
                if self.source.finished:
                    log.info("speech source finished")
                    break
        except Exception as exc:  # a crash here must make the robot rest, not die mid-gesture
            self.error = exc
            log.exception("features/model stage failed: the robot rests")
        finally:
            self.watchdog.disarm("model")
