"""Speech-like audio for the synthetic corpus: phrases of random English words with pauses.

Two voices, both deterministic for a seed:
- "espeak-ng" (when the program is installed): each phrase is spoken by espeak-ng with a voice,
  rate and pitch drawn per take, one word in four wrapped in SSML <emphasis>;
- "synthetic" (always available): a harmonic source (harmonics 1/k up to 4 kHz) on a falling
  intonation contour, shaped into syllables by raised-cosine envelopes and two vowel formant
  resonators, with a short noise burst for each syllable's consonant; stressed syllables are
  6 dB louder, 20 % higher and 30 % longer (the cues of lexical stress in English).
Phrases are separated by pauses of 0.8-1.6 s, long enough that a speaker's hands return to rest.
Each phrase gets a loudness of its own (0.45-1.0 of full level) so gesture amplitude has
something to follow. A -70 dB noise floor keeps pauses from being digital silence.
"""

from __future__ import annotations

import io
import logging
import shutil
import subprocess
from dataclasses import dataclass, field

import numpy as np
import soundfile as sf
from scipy.signal import lfilter, resample_poly

from gesture_robot.errors import AudioError

log = logging.getLogger(__name__)

SAMPLE_RATE = 22050  # espeak-ng's native output rate
VOICES: tuple[str, ...] = ("espeak-ng", "synthetic")
_ESPEAK_VOICES = ("en-us+m3", "en-gb+m1", "en-us+f3", "en-gb-x-rp+m5", "en-us+f2", "en-gb+m7")
_WORDS = tuple("""
about after again always answer because before better bring build call change children city
clear close come could country course different does during early easy enough every example
family feel find first follow found friend give going good great group hand happen hard head
help here home house idea important keep kind know large later learn leave life light little
long look make many market maybe mean might money morning mother move music never next night
nothing number often only open other paper people place plan point problem question quite
really reason remember right river school second should show simple small something sometimes
start story study system table thing think through today together travel under until very
village wait water week where while without woman word work world would write year young
""".split())
# (F1, F2) of five vowels, Hz, adult male averages (Peterson & Barney 1952).
_VOWEL_FORMANTS_HZ = ((730, 1090), (270, 2290), (300, 870), (530, 1840), (570, 840))


@dataclass
class SpeechAudio:
    """samples: (n,) float32 mono in [-1, 1] at sample_rate. phrase_intervals_s: where each phrase
    was placed (start, end) in s; texts: what each phrase says (syllable counts for "synthetic")."""

    samples: np.ndarray
    sample_rate: int
    voice: str
    phrase_intervals_s: list[tuple[float, float]] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)
    speaker: str = ""


def espeak_available() -> bool:
    return shutil.which("espeak-ng") is not None


def resolve_voice(voice: str) -> str:
    """The voice to use: "auto" gives "espeak-ng" when it is installed and speaks, else
    "synthetic" (logged); other names are checked. AudioError for an unknown voice or an explicitly asked, missing espeak-ng."""
    if voice == "auto":
        if espeak_available():
            try:
                espeak_phrase("hello", _ESPEAK_VOICES[0], 160, 50)
                return "espeak-ng"
            except AudioError as exc:
                log.warning("espeak-ng is installed but failed (%s); using the synthetic voice", exc)
        else:
            log.info("espeak-ng not found: using the synthetic voice")
        return "synthetic"
    if voice not in VOICES:
        raise AudioError(f"unknown voice '{voice}'; choose one of {', '.join(VOICES)} or auto")
    if voice == "espeak-ng" and not espeak_available():
        raise AudioError("espeak-ng is not installed (apt-get install espeak-ng); use --voice synthetic")
    return voice


def random_phrase(rng: np.random.Generator) -> str:
    """3-8 random words, one in four emphasised with SSML."""
    words = [str(w) for w in rng.choice(_WORDS, size=int(rng.integers(3, 9)))]
    return " ".join(f"<emphasis>{w}</emphasis>" if rng.random() < 0.25 else w for w in words)


def espeak_phrase(text: str, voice: str, words_per_minute: int, pitch: int) -> np.ndarray:
    """(n,) float32 at SAMPLE_RATE: espeak-ng speaking SSML `text`. AudioError if it fails."""
    command = ["espeak-ng", "-m", "-v", voice, "-s", str(words_per_minute), "-p", str(pitch), "--stdout",
               f"<speak>{text}</speak>"]
    try:
        result = subprocess.run(command, capture_output=True, check=True, timeout=30)
        samples, rate = sf.read(io.BytesIO(result.stdout), dtype="float32")
    except (OSError, subprocess.SubprocessError, RuntimeError) as exc:
        raise AudioError(f"espeak-ng could not speak a phrase ({exc}); use --voice synthetic") from None
    if samples.ndim > 1:
        samples = samples.mean(axis=1)
    if rate != SAMPLE_RATE:
        samples = resample_poly(samples, SAMPLE_RATE, rate).astype(np.float32)
    nonzero = np.flatnonzero(np.abs(samples) > 1e-4)
    return samples[nonzero[0]:nonzero[-1] + 1] if len(nonzero) else samples


def _syllable(rng: np.random.Generator, f0_hz: np.ndarray, stressed: bool) -> np.ndarray:
    """One syllable: consonant burst + voiced vowel, (len(f0_hz),) float64."""
    n = len(f0_hz)
    phase = 2 * np.pi * np.cumsum(f0_hz) / SAMPLE_RATE
    n_harmonics = int(4000 / f0_hz.max())
    source = sum(np.sin(k * phase) / k for k in range(1, n_harmonics + 1))
    voiced = np.zeros(n)
    for formant_hz, bandwidth_hz in zip(_VOWEL_FORMANTS_HZ[int(rng.integers(len(_VOWEL_FORMANTS_HZ)))], (90, 110)):
        radius = np.exp(-np.pi * bandwidth_hz / SAMPLE_RATE)
        theta = 2 * np.pi * formant_hz / SAMPLE_RATE
        voiced += lfilter([1 - radius], [1, -2 * radius * np.cos(theta), radius ** 2], source)
    attack, release = int(0.3 * n), int(0.4 * n)
    envelope = np.ones(n)
    envelope[:attack] = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, attack))
    envelope[n - release:] = 0.5 + 0.5 * np.cos(np.linspace(0, np.pi, release))
    burst_n = int(0.03 * SAMPLE_RATE)
    burst = np.zeros(n)
    burst[:burst_n] = rng.normal(0, 0.15, burst_n) * np.hanning(burst_n)
    gain = 2.0 if stressed else 1.0
    return gain * voiced * envelope / (np.abs(voiced).max() + 1e-9) + burst


def synthetic_phrase(rng: np.random.Generator, f0_start_hz: float) -> tuple[np.ndarray, int]:
    """A phrase of 4-12 syllables, (n,) float32 at SAMPLE_RATE, and its syllable count."""
    n_syllables = int(rng.integers(4, 13))
    pieces = []
    for k in range(n_syllables):
        stressed = rng.random() < 0.3
        seconds = rng.uniform(0.14, 0.26) * (1.3 if stressed else 1.0)
        n = int(seconds * SAMPLE_RATE)
        declination = 1.0 - 0.2 * k / max(n_syllables - 1, 1)  # pitch falls over a phrase
        f0 = f0_start_hz * declination * (1.2 if stressed else 1.0) * (1 + 0.03 * np.sin(np.linspace(0, 3, n)))
        pieces.append(_syllable(rng, f0, stressed))
        pieces.append(np.zeros(int(rng.uniform(0.01, 0.05) * SAMPLE_RATE)))
    return np.concatenate(pieces).astype(np.float32), n_syllables


def synth_speech(seconds: float, rng: np.random.Generator, voice: str = "auto") -> SpeechAudio:
    """`seconds` of phrases and pauses, starting and ending in silence.

    voice: "espeak-ng", "synthetic" or "auto" (espeak-ng when installed). Deterministic for the
    state of `rng`.
    """
    voice = resolve_voice(voice)
    total = int(round(seconds * SAMPLE_RATE))
    out = rng.normal(0.0, 10 ** (-70 / 20), total)
    speaker = (str(rng.choice(_ESPEAK_VOICES)) if voice == "espeak-ng" else f"f0 {rng.uniform(95, 210):.0f} Hz")
    words_per_minute, pitch = int(rng.integers(140, 176)), int(rng.integers(35, 66))
    f0_hz = float(speaker.split()[1]) if voice == "synthetic" else 0.0
    audio = SpeechAudio(samples=np.zeros(0, np.float32), sample_rate=SAMPLE_RATE, voice=voice, speaker=speaker)
    cursor = int(rng.uniform(0.4, 0.9) * SAMPLE_RATE)
    end_margin = int(0.3 * SAMPLE_RATE)
    misses = 0
    while misses < 6 and cursor + int(0.8 * SAMPLE_RATE) < total - end_margin:
        if voice == "espeak-ng":
            text = random_phrase(rng)
            phrase = espeak_phrase(text, speaker, words_per_minute, pitch)
        else:
            phrase, n_syllables = synthetic_phrase(rng, f0_hz * rng.uniform(0.95, 1.1))
            text = f"{n_syllables} syllables"
        level = rng.uniform(0.45, 1.0)
        if cursor + len(phrase) > total - end_margin:
            misses += 1  # too long for the time left: draw another (shorter) phrase
            continue
        out[cursor:cursor + len(phrase)] += 0.8 * level * phrase / (np.abs(phrase).max() + 1e-9)
        audio.phrase_intervals_s.append((cursor / SAMPLE_RATE, (cursor + len(phrase)) / SAMPLE_RATE))
        audio.texts.append(text.replace("<emphasis>", "*").replace("</emphasis>", "*"))
        cursor += len(phrase) + int(rng.uniform(0.8, 1.6) * SAMPLE_RATE)
    if not audio.phrase_intervals_s:
        raise AudioError(f"{seconds:.1f} s is too short for one phrase; give at least 4 seconds")
    audio.samples = np.clip(out, -1.0, 1.0).astype(np.float32)
    return audio
