"""Steadied inference: a model's output averaged over K sub-frame shifts of its feature analysis.

Why: the published IVA'19 recipe (`iva19_trinity`) computes each 20 fps frame from the first 512
samples (11.6 ms) of its 50 ms of audio (python_speech_features truncates the 2,940-sample window
to the FFT size, and every third 60 fps frame is kept). Which 11.6 ms that is depends on where
the audio happens to start, so delaying the audio by a couple of milliseconds changes the motion.
Running the analysis K times, shifted by fractions of a frame that cover the whole frame, and
averaging the K outputs removes that dependence (and the jitter it causes).

Shifts are centred on zero so that the ensemble adds no net delay: phase k reads the audio
`((k + 0.5) / K - 0.5) / fps` seconds later (K = 1: no shift, the plain analysis). A shifted
signal keeps the original length (zeros fill in at the edge it moves away from), so every phase
yields the same number of frames as the plain analysis, offline and streaming alike.

This is a layer above the feature extractor and the pose streamer: each phase is an ordinary
`StreamingExtractor` + `PoseStreamer` (offline: `extract_features` + `predict_features`) fed a
shifted copy of the audio, and only their poses meet here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from gesture_robot.model.gesture_model import GestureModel


#: `--exact`: one analysis, no shift: the authors' own pipeline, frame for frame.
EXACT_PHASES = 1


def phases_for(exact: bool) -> int | None:
    """The phase count a command asks for: 1 with `--exact`, else None (the recipe's own)."""
    return EXACT_PHASES if exact else None


def analysis_shifts_samples(phases: int, fps: float, sample_rate: int) -> list[int]:
    """The K shifts in samples at `sample_rate`: round(((k + 0.5) / K - 0.5) * sample_rate / fps)."""
    frame_samples = sample_rate / fps
    return [int(round(((k + 0.5) / phases - 0.5) * frame_samples)) for k in range(phases)]


def shifted(samples: np.ndarray, shift_samples: int) -> np.ndarray:
    """y[n] = x[n + shift] for n in 0..N-1, zero outside x: the analysis reads `shift` samples later."""
    if shift_samples == 0:
        return samples
    out = np.zeros_like(samples)
    if shift_samples > 0:
        out[:max(0, samples.size - shift_samples)] = samples[shift_samples:]
    else:
        out[-shift_samples:] = samples[:samples.size + shift_samples]
    return out


def mean_over_phases(per_phase: list[np.ndarray]) -> np.ndarray:
    """Average of the phases' poses (float64 sum, float32 result; one phase passes unchanged)."""
    if len(per_phase) == 1:
        return per_phase[0]
    return np.mean(np.stack(per_phase), axis=0, dtype=np.float64).astype(np.float32)


class StreamingShift:
    """`shifted` for a stream: push blocks, get the shifted signal's samples; `flush()` ends it.

    A positive shift drops the first `shift` samples and gives `shift` zeros at the end; a negative
    one starts with `-shift` zeros and holds back the newest `-shift` samples (dropped at the end).
    """

    def __init__(self, shift_samples: int):
        self.shift_samples = int(shift_samples)
        self.reset()

    def reset(self) -> None:
        self._to_skip = max(0, self.shift_samples)
        self._held = np.zeros(max(0, -self.shift_samples), dtype=np.float64)

    def push(self, block: np.ndarray) -> np.ndarray:
        block = np.asarray(block, dtype=np.float64)
        if self._to_skip:
            skipped = min(self._to_skip, block.size)
            self._to_skip -= skipped
            return block[skipped:]
        if self._held.size == 0:
            return block
        joined = np.concatenate([self._held, block])
        self._held = joined[block.size:]
        return joined[:block.size]

    def flush(self) -> np.ndarray:
        """The shifted signal's last samples (zeros for a positive shift); then starts over."""
        tail = np.zeros(max(0, self.shift_samples) - self._to_skip)
        self.reset()
        return tail


def steadied_positions(model: "GestureModel", samples: np.ndarray, sample_rate: int,
                       phases: int | None = None) -> np.ndarray:
    """Offline: positions (T, J, 3) averaged over `phases` shifted analyses (default: the recipe's).

    `phases=1` is the plain single analysis, `model.predict_features(extract_features(...))`.
    """
    from gesture_robot.audio import extract_features
    from gesture_robot.audio.extract import as_mono_samples

    phases = model.recipe.analysis_phases if phases is None else int(phases)
    mono = as_mono_samples(samples)
    return mean_over_phases([
        model.predict_features(extract_features(shifted(mono, shift), sample_rate, model.recipe))
        for shift in analysis_shifts_samples(phases, model.fps, int(sample_rate))])


class SteadiedPoseStream:
    """Streaming: audio blocks in, averaged poses out; one extractor + pose streamer per phase.

    `push(block) -> (new_feature_frames, poses (m, J, 3))`: a pose leaves once every phase has
    produced it; `new_feature_frames` counts frames every phase has reached (what a caller
    aligns speech activity with). `finish()` ends the signal and returns the remaining poses.
    For any block sizes the poses equal those of one push of the whole signal, and each phase's
    features equal `extract_features` of its shifted signal (for recipes that stream exactly).
    """

    def __init__(self, model: "GestureModel", input_sample_rate: int, phases: int | None = None):
        from gesture_robot.audio import StreamingExtractor

        self.phases = model.recipe.analysis_phases if phases is None else int(phases)
        self.shifts_samples = analysis_shifts_samples(self.phases, model.fps, int(input_sample_rate))
        self._shifts = [StreamingShift(shift) for shift in self.shifts_samples]
        self.extractors = [StreamingExtractor(model.recipe, int(input_sample_rate)) for _ in self._shifts]
        self._streamers = [model.streamer() for _ in self._shifts]
        self._pending = [np.zeros((0, model.n_joints, 3), np.float32) for _ in self._shifts]
        self._frames = [0] * self.phases
        self._frames_reported = 0

    @property
    def extra_latency_seconds(self) -> float:
        """Audio the latest-reading phase needs beyond the plain analysis (about half a frame)."""
        rate = self.extractors[0].input_sample_rate
        return max(0, max(self.shifts_samples)) / rate

    def push(self, block: np.ndarray) -> tuple[int, np.ndarray]:
        for k, (shift, extractor, streamer) in enumerate(zip(self._shifts, self.extractors, self._streamers)):
            features = extractor.push(shift.push(block))
            self._frames[k] += features.shape[0]
            self._queue(k, streamer.push(features))
        return self._take_frames(), self._take_poses()

    def finish(self) -> np.ndarray:
        """End of the signal: every phase's last poses, averaged; then ready for a new signal."""
        for k, (shift, extractor, streamer) in enumerate(zip(self._shifts, self.extractors, self._streamers)):
            features = np.concatenate([extractor.push(shift.flush()), extractor.flush()])
            self._queue(k, streamer.push(features))
            self._queue(k, streamer.finish())
        poses = self._take_poses()
        self._frames = [0] * self.phases
        self._frames_reported = 0
        return poses

    def _queue(self, phase: int, poses: np.ndarray) -> None:
        if poses.shape[0]:
            self._pending[phase] = np.concatenate([self._pending[phase], poses.astype(np.float32, copy=False)])

    def _take_frames(self) -> int:
        ready = min(self._frames) - self._frames_reported
        self._frames_reported += ready
        return ready

    def _take_poses(self) -> np.ndarray:
        ready = min(p.shape[0] for p in self._pending)
        out = mean_over_phases([p[:ready] for p in self._pending])
        self._pending = [p[ready:] for p in self._pending]
        return out
