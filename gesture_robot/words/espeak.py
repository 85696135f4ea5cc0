"""espeak-ng in this process: its library (libespeak-ng, through ctypes) synthesises and reports a
WORD event per word with the word's position in the text and in the audio (ms) (speak_lib.h,
`espeak_EVENT`, `espeakEVENT_WORD`); no file round trip, so `say` starts quickly.

Its own module because two users stand on it: `words.tts` (espeak-ng is one of its engines, the
default) and `words.align` (its renderings are the reference a recording is aligned with, and
`words.tts` times flite's speech by that alignment); neither imports the other for it.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import threading

import numpy as np

from gesture_robot.errors import ConfigError
from gesture_robot.words import DEFAULT_VOICE
from gesture_robot.words.timed_words import WORD_PATTERN as _TEXT_WORD
from gesture_robot.words.timed_words import TimedWord, Utterance, normalise

# speak_lib.h (espeak-ng 1.51): enum values and the event record.
_AUDIO_OUTPUT_SYNCHRONOUS = 2
_ESPEAK_CHARS_UTF8 = 1
_EVENT_WORD, _EVENT_END, _EVENT_MSG_TERMINATED = 1, 5, 6
_EE_OK = 0


class _EventId(ctypes.Union):
    _fields_ = [("number", ctypes.c_int), ("name", ctypes.c_char_p), ("string", ctypes.c_char * 8)]


class _Event(ctypes.Structure):
    _fields_ = [
        ("type", ctypes.c_int),
        ("unique_identifier", ctypes.c_uint),
        ("text_position", ctypes.c_int),
        ("length", ctypes.c_int),
        ("audio_position", ctypes.c_int),
        ("sample", ctypes.c_int),
        ("user_data", ctypes.c_void_p),
        ("id", _EventId),
    ]


_SynthCallback = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int, ctypes.POINTER(_Event))


class _Espeak:
    """libespeak-ng in this process; one synthesis at a time (the library keeps global state)."""

    def __init__(self) -> None:
        path = ctypes.util.find_library("espeak-ng")
        if path is None:
            raise ConfigError(None, "voice", "libespeak-ng is not installed", "apt-get install libespeak-ng1")
        self._lib = ctypes.CDLL(path)
        self._lib.espeak_Initialize.restype = ctypes.c_int
        self._lib.espeak_Synth.argtypes = [
            ctypes.c_void_p,
            ctypes.c_size_t,
            ctypes.c_uint,
            ctypes.c_int,
            ctypes.c_uint,
            ctypes.c_uint,
            ctypes.c_void_p,
            ctypes.c_void_p,
        ]
        self._lib.espeak_SetVoiceByName.argtypes = [ctypes.c_char_p]
        self.sample_rate = int(self._lib.espeak_Initialize(_AUDIO_OUTPUT_SYNCHRONOUS, 0, None, 0))
        if self.sample_rate <= 0:
            raise ConfigError(
                None, "voice", "espeak-ng could not start (no espeak-ng-data?)", "reinstall espeak-ng-data"
            )
        self._lock = threading.Lock()
        self._chunks: list[np.ndarray] = []
        self._events: list[tuple[int, int, int, int]] = []
        self._callback = _SynthCallback(self._on_synth)  # kept referenced: the library calls it

        self._lib.espeak_SetSynthCallback(self._callback)

    def _on_synth(self, wav: ctypes._Pointer[ctypes.c_short], n_samples: int, events: ctypes._Pointer[_Event]) -> int:
        if n_samples > 0:
            self._chunks.append(np.ctypeslib.as_array(wav, shape=(n_samples,)).copy())
        i = 0
        while events[i].type != 0:  # espeakEVENT_LIST_TERMINATED
            e = events[i]
            self._events.append((e.type, e.text_position, e.length, e.audio_position))
            i += 1
        return 0

    def select(self, name: str) -> None:
        with self._lock:
            self._select(name)

    def _select(self, name: str) -> None:
        if self._lib.espeak_SetVoiceByName(name.encode("utf-8")) != _EE_OK:
            raise ConfigError(
                None,
                "voice",
                f"espeak-ng has no voice {name!r}",
                "list them with `espeak-ng --voices` (e.g. espeak-ng:en-us)",
            )

    def synthesize(self, text: str, name: str, voice: str) -> Utterance:
        data = text.encode("utf-8") + b"\0"
        with self._lock:
            self._select(name)
            self._chunks, self._events = [], []
            status = self._lib.espeak_Synth(data, len(data), 0, 1, 0, _ESPEAK_CHARS_UTF8, None, None)
            chunks, events = self._chunks, self._events
        if status != _EE_OK:
            raise ConfigError(None, "text", f"espeak-ng refused the text (status {status})", "give plain text")
        samples = (np.concatenate(chunks) if chunks else np.zeros(0, np.int16)).astype(np.float32) / 32768.0
        return Utterance(
            text,
            voice,
            samples,
            self.sample_rate,
            _espeak_words(text, events, samples.size / self.sample_rate),
            "engine",
        )


def _espeak_words(text: str, events: list[tuple[int, int, int, int]], duration_s: float) -> tuple[TimedWord, ...]:
    """Word events -> timed words of every word of the text. espeak-ng counts `text_position` in
    characters from 1; a word ends at the next word or clause boundary (END event). Words it
    speaks as one (it reads "I am" as one word) share their span in equal parts."""
    starts = {pos - 1: audio_ms / 1000.0 for kind, pos, length, audio_ms in events if kind == _EVENT_WORD and length}
    bounds = sorted(
        {audio_ms / 1000.0 for kind, _, _, audio_ms in events if kind in (_EVENT_WORD, _EVENT_END)} | {duration_s}
    )
    spans: list[tuple[list[str], float, float]] = []
    for match in _TEXT_WORD.finditer(text):
        if not normalise(match.group()):
            continue
        at = starts.get(match.start())
        if at is None and spans:
            spans[-1][0].append(match.group())
            continue
        at = 0.0 if at is None else at
        end = next((b for b in bounds if b > at + 1e-6), duration_s)
        spans.append(([match.group()], at, end))
    words: list[TimedWord] = []
    for written, start_s, end_s in spans:
        share = (end_s - start_s) / len(written)
        words.extend(TimedWord(w, start_s + k * share, start_s + (k + 1) * share) for k, w in enumerate(written))
    return tuple(words)


_ENGINE: _Espeak | None = None
_ENGINE_LOCK = threading.Lock()


def espeak_engine() -> _Espeak:
    """The one libespeak-ng of this process, started on first use."""
    global _ENGINE
    with _ENGINE_LOCK:
        if _ENGINE is None:
            _ENGINE = _Espeak()
        return _ENGINE


def espeak_synthesize(text: str, voice: str = DEFAULT_VOICE) -> Utterance:
    """espeak-ng's rendering of `text` in `voice` (`espeak-ng` or `espeak-ng:NAME`), word times
    from its events."""
    engine, _, name = voice.partition(":")
    if engine != "espeak-ng":
        raise ConfigError(None, "voice", f"{voice!r} is not an espeak-ng voice", f"give one such as {DEFAULT_VOICE}")
    return espeak_engine().synthesize(text, name or "en", voice)
