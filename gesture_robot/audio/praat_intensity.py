"""Praat's intensity of a long piece at a few times, analysing only the frames those times read.

Why: the segmented prosody stream hands Praat each 0.5 s segment with its 1 s margins (the
published recipe's streaming twin), and `To Intensity` computed every frame of the 2.5 s; the
segment's times read a fifth of them.

What Praat computes (Praat 6.1, `Sound_to_Intensity.cpp`; `Vector.cpp`, `Vector_getValueAtX`):
frames on the grid fitted symmetrically in the sound (`Sampled_shortTermAnalysis`, a window of
6.4 periods of the minimum pitch), each one the windowed mean square of the samples around the
sample nearest its time (the mean subtracted within the window): it depends on those samples
alone. `get_value` interpolates cubically between the 4 frames around a time, against the
grid's own first time and step. So `piece_intensity` has Praat analyse the piece less whole
steps at both ends (its grid then centres the kept frames on the same samples: checked, frame
by frame), puts those frames at their places in the whole piece's grid (Praat's binary
Intensity file), and lets Praat interpolate there: the values equal `To Intensity` of the whole
piece bit for bit. Where the frames do not line up, the whole piece is analysed, as before.
"""

from __future__ import annotations

import math
import os
import struct
import tempfile
from typing import TYPE_CHECKING, Any

import numpy as np

from gesture_robot.audio.praat_pitch import PitchGrid, frame_grid

if TYPE_CHECKING:
    from gesture_robot.audio.praat_settings import PraatSettings

#: `To Intensity`'s physical window: 2 x 3.2 periods of the minimum pitch (Sound_to_Intensity.cpp).
WINDOW_PERIODS = 6.4
#: Frames each side of a time that cubic interpolation reads (NUM_interpolate_sinc, depth 2), with one spare.
STENCIL_FRAMES = 3
#: Praat's binary Intensity file: magic, class "Intensity 2", then xmin, xmax (>d), nx (>i4),
#: dx, x1, ymin, ymax (>d), ny (>i4), dy, y1 (>d), and the nx values (>d).
_MAGIC = b"ooBinaryFile" + bytes([11]) + b"Intensity 2"
_HEADER = struct.Struct(">ddiddddidd")


def _to_intensity(sound: Any, settings: "PraatSettings") -> Any:
    return sound.to_intensity(minimum_pitch=settings.intensity_min_pitch_hz, time_step=settings.step_seconds)


def piece_intensity(
    sound: Any, samples: np.ndarray, sample_rate: int, start_sample: int, times_s: np.ndarray, settings: "PraatSettings"
) -> np.ndarray:
    """Intensity (dB, NaN undefined) at absolute times of the piece `sound`: float64 `samples` from
    absolute `start_sample`; equal to `To Intensity` of the whole piece, then `get_value`."""
    window = WINDOW_PERIODS / settings.intensity_min_pitch_hz
    grid = frame_grid(start_sample, samples.size, sample_rate, settings.step_seconds, window, nearest=True)
    intensity = _from_part(sound, samples, sample_rate, grid, times_s, settings) if grid.n_frames else None
    if intensity is None:
        intensity = _to_intensity(sound, settings)
    return np.array([intensity.get_value(t) for t in times_s], dtype=np.float64)


def _from_part(
    sound: Any, samples: np.ndarray, sample_rate: int, grid: PitchGrid, times_s: np.ndarray, settings: "PraatSettings"
) -> Any | None:
    """The whole piece's Intensity with only the frames around `times_s` analysed; None where they do not line up."""
    import parselmouth

    if times_s.size == 0:
        return None
    step = settings.step_seconds
    position = (times_s - grid.first_time) / step
    first = max(0, int(math.floor(position.min())) - STENCIL_FRAMES)
    last = min(grid.n_frames - 1, int(math.floor(position.max())) + STENCIL_FRAMES + 1)
    if first == 0 and last == grid.n_frames - 1:
        return None  # nothing to leave out
    skip_start = int(round(first * step * sample_rate))
    skip_end = int(round((grid.n_frames - 1 - last) * step * sample_rate))
    part_start, part_size = grid.start_sample + skip_start, samples.size - skip_start - skip_end
    window = WINDOW_PERIODS / settings.intensity_min_pitch_hz
    part = frame_grid(part_start, part_size, sample_rate, step, window, nearest=True)
    if not np.array_equal(part.left_samples, grid.left_samples[first : last + 1]):
        return None
    part_sound = parselmouth.Sound(
        samples[skip_start : skip_start + part_size],
        sampling_frequency=sample_rate,
        start_time=part_start / sample_rate,
    )
    analysed = _to_intensity(part_sound, settings)
    if analysed.nx != part.n_frames or analysed.x1 != part.first_time:
        return None
    values = np.zeros(grid.n_frames)  # frames no time reads stay 0
    values[first : last + 1] = analysed.values[0]
    header = _HEADER.pack(sound.xmin, sound.xmax, grid.n_frames, step, grid.first_time, 1.0, 1.0, 1, 1.0, 1.0)
    handle, path = tempfile.mkstemp(prefix="gesture-robot-intensity-", suffix=".bin", dir=_memory_folder())
    try:
        with os.fdopen(handle, "wb") as file:
            file.write(_MAGIC + header + values.astype(">f8").tobytes())
        return parselmouth.read(path)
    finally:
        os.unlink(path)


def _memory_folder() -> str | None:
    """/dev/shm where there is one (Praat reads only files), else the temporary folder."""
    return "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None
