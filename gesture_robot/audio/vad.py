"""Speech activity for the daemon: webrtcvad per 30 ms frame, with onset and hang-over times.

Why: the robot must gesture while someone speaks and blend to rest in silence, but a single
voiced frame (a cough, a door) must not start a gesture and a short pause between words must not
end one. webrtcvad (the WebRTC voice activity detector) only takes 16-bit mono audio at 8, 16,
32 or 48 kHz in 10, 20 or 30 ms frames (its documented limits), so input at any other rate is
first brought to 16 kHz here.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Protocol, TypedDict, Unpack

import numpy as np

from gesture_robot.errors import AudioError

log = logging.getLogger(__name__)

VAD_SAMPLE_RATE = 16_000
VAD_FRAME_SECONDS = 0.03
_VAD_FRAME_SAMPLES = int(VAD_SAMPLE_RATE * VAD_FRAME_SECONDS)
# Frames quieter than this RMS (about -60 dBFS) count as silence without asking webrtcvad, which
# can call low-level hiss "speech" at the more permissive modes.
SILENCE_RMS = 1e-3


class VoiceDetector(Protocol):
    """webrtcvad's `Vad`: is a 10/20/30 ms frame of 16-bit PCM speech."""

    def is_speech(self, frame: bytes, sample_rate: int) -> bool: ...


def _load_vad_backend() -> Callable[[int], VoiceDetector]:
    """The webrtcvad C extension. webrtcvad 2.0.10's Python wrapper imports `pkg_resources`
    (only for its version string), which setuptools >= 81 no longer ships; the C module it wraps
    is complete on its own, so fall back to it."""
    try:
        import webrtcvad

        def make_vad(mode: int) -> VoiceDetector:
            vad: VoiceDetector = webrtcvad.Vad(mode)
            return vad

        return make_vad
    except ModuleNotFoundError as exc:
        if exc.name != "pkg_resources":
            raise AudioError(f"webrtcvad is not installed ({exc}); pip install webrtcvad") from exc
        import _webrtcvad

        class _Vad:
            def __init__(self, mode: int):
                self._handle = _webrtcvad.create()
                _webrtcvad.init(self._handle)
                _webrtcvad.set_mode(self._handle, mode)

            def is_speech(self, frame: bytes, sample_rate: int) -> bool:
                return bool(_webrtcvad.process(self._handle, sample_rate, frame, len(frame) // 2))

        return _Vad


class _LinearResampler:
    """Streaming linear interpolation to 16 kHz: accurate enough for a speech/no-speech
    decision, stateless across blocks except for the last sample and the fractional phase."""

    def __init__(self, input_sample_rate: int):
        self.step = input_sample_rate / VAD_SAMPLE_RATE  # input samples per output sample
        self._phase = 0.0  # next output position, in input samples
        self._previous = np.zeros(1, dtype=np.float32)

    def push(self, block: np.ndarray) -> np.ndarray:
        if self.step == 1.0:
            return block
        joined = np.concatenate([self._previous, block])  # index 0 is the previous block's last sample
        positions = np.arange(self._phase, joined.size - 1, self.step)
        out = np.interp(positions, np.arange(joined.size), joined).astype(np.float32)
        self._phase = (positions[-1] + self.step - (joined.size - 1)) if positions.size else self._phase - block.size
        self._previous = joined[-1:]
        return out


class ActivityOptions(TypedDict, total=False):
    """`SpeechActivity`'s keyword options, as `speech_per_frame` and `SpeechPerFrame` pass them on
    (the defaults stay in `SpeechActivity`)."""

    aggressiveness: int
    onset_seconds: float
    silence_to_rest_seconds: float


class SpeechActivity:
    """Turns audio blocks into a speech / no-speech state with onset and hang-over.

    push(block (n,) float32 at `input_sample_rate`) -> bool: the state after this block.
    `onset_seconds` of (nearly) continuous voiced frames switch speech on; `silence_to_rest_seconds`
    of unvoiced frames switch it off.
    """

    def __init__(
        self,
        input_sample_rate: int,
        aggressiveness: int = 2,
        onset_seconds: float = 0.09,
        silence_to_rest_seconds: float = 0.6,
    ):
        if not 0 <= aggressiveness <= 3:
            raise AudioError(f"VAD aggressiveness must be 0..3, got {aggressiveness}")
        self._vad = _load_vad_backend()(aggressiveness)
        self._resampler = _LinearResampler(int(input_sample_rate))
        self._pending = np.zeros(0, dtype=np.float32)
        self._onset_frames = max(1, round(onset_seconds / VAD_FRAME_SECONDS))
        self._hangover_frames = max(1, round(silence_to_rest_seconds / VAD_FRAME_SECONDS))
        self._voiced_run = 0
        self._unvoiced_run = 0
        self.speaking = False
        self.voiced_frames = 0
        self.total_frames = 0

    def _frame_is_voiced(self, frame: np.ndarray) -> bool:
        if float(np.dot(frame, frame)) < SILENCE_RMS * SILENCE_RMS * frame.size:  # RMS below it (no np.mean: live)
            return False
        pcm = (np.clip(frame, -1.0, 1.0) * 32767.0).astype("<i2").tobytes()
        return bool(self._vad.is_speech(pcm, VAD_SAMPLE_RATE))

    def _update(self, voiced: bool) -> None:
        self.total_frames += 1
        self.voiced_frames += int(voiced)
        if voiced:
            self._voiced_run += 1
            self._unvoiced_run = 0
            if not self.speaking and self._voiced_run >= self._onset_frames:
                self.speaking = True
                log.debug("speech started")
        else:
            self._unvoiced_run += 1
            self._voiced_run = 0
            if self.speaking and self._unvoiced_run >= self._hangover_frames:
                self.speaking = False
                log.debug("speech ended")

    def push(self, block: np.ndarray) -> bool:
        resampled = self._resampler.push(np.asarray(block, dtype=np.float32).reshape(-1))
        self._pending = np.concatenate([self._pending, resampled])
        whole = self._pending.size // _VAD_FRAME_SAMPLES
        for i in range(whole):
            self._update(self._frame_is_voiced(self._pending[i * _VAD_FRAME_SAMPLES : (i + 1) * _VAD_FRAME_SAMPLES]))
        self._pending = self._pending[whole * _VAD_FRAME_SAMPLES :]
        return self.speaking


def speech_per_frame(
    samples: np.ndarray, sample_rate: int, n_frames: int, fps: float, **activity_options: Unpack[ActivityOptions]
) -> np.ndarray:
    """(n_frames,) bool: the daemon's speech state (webrtcvad + hang-over) at each model frame.

    Speak mode, plots and rendering use it to know or replay exactly when the live robot would
    gesture: outside these spans the controller blends to rest whatever the model outputs.
    `activity_options` go to `SpeechActivity` (the config's `aggressiveness`,
    `silence_to_rest_seconds`). `SpeechPerFrame` is the same, fed a block at a time.
    """
    tracker = SpeechPerFrame(sample_rate, fps, **activity_options)
    tracker.push(samples)
    return tracker.states(n_frames)


class VadSettings(Protocol):
    """The speech detector's two settings, as the config's [audio] table and a model stage's spec
    (`runtime.stage_messages.ModelSpec`) both hold them."""

    @property
    def vad_aggressiveness(self) -> int: ...

    @property
    def silence_to_rest_seconds(self) -> float: ...


def speech_per_frame_with(
    settings: VadSettings, samples: np.ndarray, sample_rate: int, n_frames: int, fps: float
) -> np.ndarray:
    """`speech_per_frame` with the detector set as `settings` say: what the daemon's live state
    would be at each of `n_frames` poses (say, speak, render and the words evaluation replay it)."""
    return speech_per_frame(
        samples,
        sample_rate,
        n_frames,
        fps,
        aggressiveness=settings.vad_aggressiveness,
        silence_to_rest_seconds=settings.silence_to_rest_seconds,
    )


class SpeechPerFrame:
    """`speech_per_frame` of a signal that arrives in blocks: `push(block)`, then `states(n_frames)`.

    Frame i covers samples [round(i * hop), round((i + 1) * hop)), so the frames never drift from
    the audio at rates that are no multiple of `fps`; each frame's audio goes to `SpeechActivity`
    as soon as it is complete, so only a frame's worth of samples is ever held (a file read
    block-wise, however long). Frames past the end of the audio keep the last state.
    """

    def __init__(self, sample_rate: int, fps: float, **activity_options: Unpack[ActivityOptions]):
        self._activity = SpeechActivity(sample_rate, **activity_options)
        self._hop = sample_rate / fps
        self._held = np.zeros(0, dtype=np.float32)
        self._held_start = 0  # sample index of `_held[0]`
        self._states: list[bool] = []

    def _bounds(self, frame: int) -> tuple[int, int]:
        return int(round(frame * self._hop)), int(round((frame + 1) * self._hop))

    def push(self, block: np.ndarray) -> None:
        self._held = np.concatenate([self._held, np.asarray(block, dtype=np.float32).reshape(-1)])
        while True:
            start, stop = self._bounds(len(self._states))
            if stop > self._held_start + self._held.size:
                return
            self._states.append(self._push_frame(start, stop))

    def _push_frame(self, start: int, stop: int) -> bool:
        audio = self._held[start - self._held_start : stop - self._held_start]
        self._held, self._held_start = self._held[stop - self._held_start :], stop
        return self._activity.push(audio) if audio.size else self._activity.speaking

    def states(self, n_frames: int) -> np.ndarray:
        """(n_frames,) bool; a frame the audio ends inside gets the audio it has."""
        while len(self._states) < n_frames:
            start, stop = self._bounds(len(self._states))
            self._states.append(self._push_frame(start, min(stop, self._held_start + self._held.size)))
        return np.array(self._states[:n_frames], dtype=bool)
