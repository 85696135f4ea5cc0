"""Reading speech files: WAV, FLAC, OGG (Vorbis/Opus) and MP3 at any rate, mono or stereo.

libsndfile (through soundfile) decodes all four formats; it has read MP3 since version 1.1.0.
Where the local libsndfile cannot decode a file (an older build without MP3, or another
container), the ffmpeg binary that ships with imageio-ffmpeg decodes it instead. Samples come
back as mono float32 in [-1, 1]: integer formats are scaled by their full scale (int16 by 1/32768,
as soundfile and Praat do, so x * 32768 gives back the exact int16 values), channels averaged.
"""

from __future__ import annotations

import logging
import subprocess
from pathlib import Path

import numpy as np
import soundfile

from gesture_robot.audio.resample import resample
from gesture_robot.errors import AudioError
from gesture_robot.paths import shown

log = logging.getLogger(__name__)

SUPPORTED = "WAV, FLAC, OGG or MP3"
#: Lowest sample rate accepted: 8 kHz, telephone speech (ITU-T G.711), the least a speech file is
#: stored at. Lower rates hold no speech band, and resampling 1 Hz to 16 kHz would allocate
#: 16000 samples per input sample (23.8 GiB for a 10-minute file).
MIN_SAMPLE_RATE = 8000
#: Highest sample rate accepted: 384 kHz, the highest rate audio interfaces record at.
MAX_SAMPLE_RATE = 384_000


def load_audio(path: str | Path, target_sample_rate: int | None = None) -> tuple[np.ndarray, int]:
    """(samples (N,) float32 mono in [-1, 1], sample_rate Hz); resampled if a target rate is given.

    Raises `AudioError` naming the file when it is missing, unreadable, empty or holds NaN/inf.
    """
    path = Path(path)
    where = shown(path)
    if not path.exists():
        raise AudioError(f"{where}: no such audio file; check the path")
    if not path.is_file():
        raise AudioError(f"{where}: is not a file; give a {SUPPORTED} file")
    samples, sample_rate = _decode(path)
    if not MIN_SAMPLE_RATE <= sample_rate <= MAX_SAMPLE_RATE:
        raise AudioError(f"{where}: sample rate {sample_rate} Hz is outside {MIN_SAMPLE_RATE}..{MAX_SAMPLE_RATE} Hz; "
                         "re-export it at 16000 Hz or 44100 Hz")
    samples = _to_mono(samples)
    check_samples(samples, where)
    peak = float(np.max(np.abs(samples)))
    if peak > 1.0:
        log.warning("%s: float samples reach %.3f, clipped to [-1, 1]", where, peak)
        samples = np.clip(samples, -1.0, 1.0)
    if target_sample_rate is not None and int(target_sample_rate) != sample_rate:
        log.debug("%s: resampling %d Hz -> %d Hz", where, sample_rate, target_sample_rate)
        samples = resample(samples, sample_rate, int(target_sample_rate))
        sample_rate = int(target_sample_rate)
    return np.asarray(samples, dtype=np.float32), sample_rate


def check_samples(samples: np.ndarray, where: str) -> None:
    """Refuse empty or non-finite audio with a message that names its origin."""
    if samples.size == 0:
        raise AudioError(f"{where}: holds no audio samples (zero length); give a file with speech in it")
    bad = int(np.count_nonzero(~np.isfinite(samples)))
    if bad:
        raise AudioError(f"{where}: {bad} of {samples.size} samples are NaN or infinite; "
                         "the file is damaged, re-export it")


def _decode(path: Path) -> tuple[np.ndarray, int]:
    where = shown(path)
    # Opened by Python, not by libsndfile: a name that is not UTF-8 still opens (soundfile
    # would encode it strictly and fail), and a permission problem says so.
    try:
        stream = open(path, "rb")
    except PermissionError:
        raise AudioError(f"{where}: permission denied; make it readable (chmod a+r) or run as a user "
                         "who may read it") from None
    except OSError as exc:
        raise AudioError(f"{where}: cannot be opened ({exc.strerror})") from None
    try:
        with stream:
            samples, sample_rate = soundfile.read(stream, dtype="float32", always_2d=True)
        return samples, int(sample_rate)
    except (soundfile.LibsndfileError, RuntimeError, TypeError) as exc:
        sndfile_problem = str(exc)
    log.info("%s: libsndfile cannot decode it (%s); trying ffmpeg", where, sndfile_problem)
    try:
        return _decode_with_ffmpeg(path)
    except AudioError as exc:
        raise AudioError(f"{where}: cannot read audio ({sndfile_problem}; {exc}); give a {SUPPORTED} file") from None


def _decode_with_ffmpeg(path: Path) -> tuple[np.ndarray, int]:
    """Decode through imageio-ffmpeg's bundled ffmpeg to float32, keeping rate and channels."""
    try:
        import imageio_ffmpeg
        exe = imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError) as exc:
        raise AudioError(f"no ffmpeg fallback ({exc})") from None
    probe = subprocess.run([exe, "-hide_banner", "-i", str(path)], capture_output=True, text=True)
    rate, channels = _parse_stream_info(probe.stderr)
    if rate is None:
        raise AudioError("ffmpeg finds no audio stream in it")
    decoded = subprocess.run([exe, "-v", "error", "-i", str(path), "-f", "f32le", "-acodec", "pcm_f32le",
                              "-ac", str(channels), "-ar", str(rate), "-"], capture_output=True)
    if decoded.returncode != 0:
        raise AudioError(f"ffmpeg failed: {decoded.stderr.decode(errors='replace').strip()[:200]}")
    samples = np.frombuffer(decoded.stdout, dtype="<f4").reshape(-1, channels)
    return samples, rate


def _parse_stream_info(ffmpeg_banner: str) -> tuple[int | None, int]:
    """Sample rate and channel count from ffmpeg's 'Stream #0:0: Audio: mp3, 44100 Hz, stereo' line."""
    for line in ffmpeg_banner.splitlines():
        if "Audio:" not in line:
            continue
        fields = [f.strip() for f in line.split("Audio:", 1)[1].split(",")]
        rate = next((int(f.split()[0]) for f in fields if f.endswith(" Hz")), None)
        layout = fields[2] if len(fields) > 2 else "mono"
        channels = {"mono": 1, "stereo": 2}.get(layout.split("(")[0], 1)
        return rate, channels
    return None, 1


def _to_mono(samples: np.ndarray) -> np.ndarray:
    """Average channels: (N, C) -> (N,) float32."""
    if samples.ndim == 1:
        return samples.astype(np.float32, copy=False)
    if samples.shape[1] == 1:
        return samples[:, 0].astype(np.float32, copy=False)
    return samples.mean(axis=1, dtype=np.float64).astype(np.float32)
