"""Praat's pitch of overlapping pieces of one signal, each pitch frame analysed once (`PiecePitch`).

Why: the segmented prosody stream (`prosody.ProsodyStream`, scope "segments") hands Praat every
segment with its margins. For the published recipe's streaming twin that is 2.5 s of audio per
0.5 s segment, so each pitch frame was analysed five times, and Praat's `To Pitch` was most of
the steadied stream's cost (`gesture-robot bench --only steadied`).

What Praat computes (Praat 6.1, `Sound_to_Pitch.cpp`, `Sound_to_Pitch_any`, the AC method that
`To Pitch` runs; `Sampled.cpp`, `Sampled_shortTermAnalysis`):
- frames on a grid fitted symmetrically in the sound: n = floor((duration - window) / step) + 1
  frames, the first at mid - n step / 2 + step / 2, with window = 3 periods of the pitch floor;
- per frame, its candidates (frequency, strength) from the samples around the frame's left
  sample (`Sampled_xToLowIndex` of its time) alone, and its intensity: the frame's local peak
  over the sound's global peak (max |x - mean|), clipped at 1;
- a Viterbi path over all frames (`Pitch_pathFinder`), which reads each frame's candidates and
  intensity, and puts the chosen candidate first.
So a frame's candidates are the same in every piece of the signal that puts a frame on the same
absolute left sample; only its intensity depends on the piece. `PiecePitch` keeps the frames it
has seen (as Praat's binary Pitch file writes them), has Praat analyse only the end of a new piece
whose frames it has not seen (the piece less a whole number of steps at its start, so that its
grid falls on the same samples: checked, frame by frame), rescales every frame's intensity to the
new piece's global peak, and has Praat run its own path finder over the joined frames with `To
Pitch`'s settings. The values then equal one `To Pitch` of the whole piece, up to the rounding of
the rescaled intensities (a local peak recovered as intensity x the old global peak, then divided
by the new one). Where anything does not line up (a grid that does not fall on seen samples, an
intensity clipped at a smaller global peak, silence, a piece too short for Praat), the piece is
analysed whole, as before.
"""

from __future__ import annotations

import math
import os
import shutil
import struct
import tempfile
import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from gesture_robot.audio.praat_settings import PraatSettings

#: Praat's `To Pitch` (Sound_to_Pitch -> Sound_to_Pitch_ac): 3 periods of the pitch floor per window,
#: and the path finder's silence threshold, voicing threshold, octave cost, octave-jump cost and
#: voiced/unvoiced cost.
PERIODS_PER_WINDOW = 3.0
PATH_FINDER = dict(
    silence_threshold=0.03, voicing_threshold=0.45, octave_cost=0.01, octave_jump_cost=0.35, voiced_unvoiced_cost=0.14
)
#: Praat's binary Pitch file: its magic, the class "Pitch 1", then xmin, xmax (>d), nx (>i4),
#: dx, x1, ceiling (>d), maxnCandidates (>i2); per frame intensity (>d), nCandidates (>i4) and
#: that many (frequency, strength) pairs (>d each).
_MAGIC = b"ooBinaryFile" + bytes([7]) + b"Pitch 1"
_HEADER = struct.Struct(">ddidddh")
_FRAME_HEAD = struct.Struct(">di")
_INTENSITY = struct.Struct(">d")
_CANDIDATE_BYTES = 16


@dataclass(frozen=True)
class PitchGrid:
    """Praat's frame grid (`Sampled_shortTermAnalysis`) on `n_samples` from absolute sample `start_sample`."""

    start_sample: int
    n_samples: int
    first_time: float  # the analysis's x1, seconds
    n_frames: int
    left_samples: np.ndarray  # absolute sample index (0-based) of each frame's left (or nearest) sample


def frame_grid(
    start_sample: int, n_samples: int, sample_rate: int, step_seconds: float, window_seconds: float, nearest: bool
) -> PitchGrid:
    """Frames fitted symmetrically in the sound, computed in Praat's order of operations; each frame's
    sample is `Sampled_xToLowIndex` of its time (`To Pitch`) or, `nearest`, `Sampled_xToNearestIndex`
    (`To Intensity`, whose frame is centred on it)."""
    dx = 1.0 / sample_rate
    x1 = start_sample / sample_rate + 0.5 * dx  # parselmouth's Sound(start_time=...): xmin + dx / 2
    duration = dx * n_samples
    n_frames = math.floor((duration - window_seconds) / step_seconds) + 1 if duration >= window_seconds else 0
    mid = x1 - 0.5 * dx + 0.5 * duration
    first_time = mid - 0.5 * (n_frames * step_seconds) + 0.5 * step_seconds
    times = first_time + np.arange(n_frames) * step_seconds  # Sampled_indexToX
    position = (times - x1) / dx
    index = np.floor(position + 0.5) if nearest else np.floor(position)  # Melder_iround, Melder_ifloor
    return PitchGrid(start_sample, n_samples, first_time, n_frames, start_sample + index.astype(np.int64))


def pitch_grid(start_sample: int, n_samples: int, sample_rate: int, settings: "PraatSettings") -> PitchGrid:
    """The grid `To Pitch` puts on such a sound (its window: 3 periods of the pitch floor)."""
    window = PERIODS_PER_WINDOW / settings.pitch_floor_hz
    return frame_grid(start_sample, n_samples, sample_rate, settings.step_seconds, window, nearest=False)


def global_peak(samples: np.ndarray) -> float:
    """Praat's global peak of a sound: max |x - mean|, the mean summed sample by sample as Praat does."""
    if samples.size == 0:
        return 0.0
    mean = float(np.add.accumulate(samples)[-1]) / samples.size
    return float(np.max(np.abs(samples - mean)))


@dataclass(frozen=True)
class _Frame:
    """One analysed frame: its candidates as Praat wrote them, and what its intensity tells of its local peak."""

    body: bytes  # nCandidates (>i4) and the candidates
    local_peak: float  # intensity x the global peak it was divided by; if clipped, that global peak
    clipped: bool  # intensity was 1: the local peak is at least `local_peak`

    def intensity(self, peak: float) -> float | None:
        """Its intensity against a piece with global peak `peak`; None where that cannot be known."""
        if self.clipped:
            return 1.0 if peak <= self.local_peak else None
        return 1.0 if self.local_peak > peak else self.local_peak / peak


class PiecePitch:
    """`values(samples, start_sample, times)`: Praat pitch (Hz, NaN unvoiced) of a piece at absolute times.

    Pieces of one signal, in order; frames are kept from one piece to the next and let go once a
    piece starts beyond them.
    """

    def __init__(self, settings: "PraatSettings", sample_rate: int):
        self.settings = settings
        self.sample_rate = int(sample_rate)
        self._frames: dict[int, _Frame] = {}
        self._pitch_header: tuple[float, int] | None = None  # (ceiling, maxnCandidates) as Praat writes them
        memory = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None
        self._folder = tempfile.mkdtemp(prefix="gesture-robot-pitch-", dir=memory)  # Praat reads files only
        self._path = os.path.join(self._folder, "pitch.bin")
        weakref.finalize(self, shutil.rmtree, self._folder, True)
        self.frames_analysed = 0  # Praat pitch frames computed (what the sharing saves)

    def values(self, sound: Any, samples: np.ndarray, start_sample: int, times_s: np.ndarray) -> np.ndarray:
        """`sound`: the piece as a parselmouth.Sound (float64 `samples` from absolute `start_sample`)."""
        grid = pitch_grid(start_sample, samples.size, self.sample_rate, self.settings)
        peak = global_peak(samples)
        import parselmouth

        pitch = None
        if grid.n_frames and peak > 0.0:
            try:
                pitch = self._joined(sound, samples, grid, peak)
            except parselmouth.PraatError:  # whatever Praat refuses in the joining, the plain analysis decides
                pitch = None
        if pitch is None:
            pitch = self._analysed(sound, grid, peak)
        self._frames = {left: frame for left, frame in self._frames.items() if left >= start_sample}
        return np.array([pitch.get_value_at_time(t) for t in times_s], dtype=np.float64)

    def _analysed(self, sound: Any, grid: PitchGrid, peak: float) -> Any:
        """`To Pitch` of the whole piece (the plain analysis); its frames are kept when its grid is the one computed."""
        pitch = self._to_pitch(sound)
        if grid.n_frames and peak > 0.0 and pitch.nx == grid.n_frames and pitch.x1 == grid.first_time:
            self._keep(pitch, grid.left_samples, peak)
        return pitch

    def _joined(self, sound: Any, samples: np.ndarray, grid: PitchGrid, peak: float) -> Any | None:
        """The piece's pitch from kept frames and an analysis of its unseen end; None where they do not line up."""
        import parselmouth

        missing = [i for i, left in enumerate(grid.left_samples) if int(left) not in self._frames]
        if missing:
            if not self._analyse_end(samples, grid, missing[0]):
                return None
        bodies = []
        for left in grid.left_samples:
            frame = self._frames.get(int(left))
            intensity = None if frame is None else frame.intensity(peak)
            if frame is None or intensity is None:
                return None
            bodies.append(_INTENSITY.pack(intensity) + frame.body)
        assert self._pitch_header is not None, "frames are kept only with their file's header"
        ceiling, max_candidates = self._pitch_header
        header = _HEADER.pack(
            sound.xmin, sound.xmax, grid.n_frames, self.settings.step_seconds, grid.first_time, ceiling, max_candidates
        )
        with open(self._path, "wb") as file:
            file.write(_MAGIC + header + b"".join(bodies))
        pitch = parselmouth.read(self._path)
        pitch.path_finder(**PATH_FINDER, ceiling=ceiling)
        return pitch

    def _analyse_end(self, samples: np.ndarray, grid: PitchGrid, first_missing: int) -> bool:
        """Analyse the piece less whole steps at its start, so that its frames fall on the grid's samples.

        The end's first sample is replaced by a peak larger than any frame's local peak, so that no
        kept frame's intensity is clipped (its local peak is then known); frames whose analysis
        reaches that sample (the first window's worth) are not kept.
        """
        import parselmouth

        step_samples = self.settings.step_seconds * self.sample_rate
        guard = math.ceil(PERIODS_PER_WINDOW / self.settings.pitch_floor_hz * self.sample_rate) + 2
        first = first_missing - math.ceil(guard / step_samples) - 1
        for frames_skipped in range(first, max(0, first - 3), -1):
            skip = int(round(frames_skipped * step_samples))
            start = grid.start_sample + skip
            end_grid = pitch_grid(start, samples.size - skip, self.sample_rate, self.settings)
            if not np.array_equal(end_grid.left_samples, grid.left_samples[frames_skipped:]):
                continue
            end = samples[skip:].copy()
            end[0] = 4.0 * float(np.max(np.abs(end))) + 1.0  # |x - local mean| <= 2 max |x| < this peak
            sound = parselmouth.Sound(end, sampling_frequency=self.sample_rate, start_time=start / self.sample_rate)
            pitch = self._to_pitch(sound)
            if pitch.nx != end_grid.n_frames or pitch.x1 != end_grid.first_time:
                return False
            self._keep(pitch, end_grid.left_samples, global_peak(end), from_sample=start + guard)
            return True
        return False

    def _to_pitch(self, sound: Any) -> Any:
        settings = self.settings
        pitch = sound.to_pitch(
            time_step=settings.step_seconds,
            pitch_floor=settings.pitch_floor_hz,
            pitch_ceiling=settings.pitch_ceiling_hz,
        )
        self.frames_analysed += pitch.nx
        return pitch

    def _keep(self, pitch: Any, left_samples: np.ndarray, peak: float, from_sample: int = 0) -> None:
        """Read a Pitch's frames (through Praat's binary file); keep those from `from_sample` on by left sample."""
        pitch.save_as_binary_file(self._path)
        with open(self._path, "rb") as file:
            data = file.read()
        offset = len(_MAGIC)
        _, _, n_frames, _, _, ceiling, max_candidates = _HEADER.unpack_from(data, offset)
        offset += _HEADER.size
        self._pitch_header = (ceiling, max_candidates)
        for left in left_samples[:n_frames]:
            intensity, n_candidates = _FRAME_HEAD.unpack_from(data, offset)
            end = offset + _FRAME_HEAD.size + n_candidates * _CANDIDATE_BYTES
            offset, start = end, offset
            if left < from_sample:
                continue
            clipped = intensity >= 1.0
            frame = _Frame(data[start + _INTENSITY.size : end], peak if clipped else intensity * peak, clipped)
            seen = self._frames.get(int(left))
            if seen is None or (seen.clipped and (not clipped or frame.local_peak > seen.local_peak)):
                self._frames[int(left)] = frame  # the same candidates: keep what says most of the local peak
