"""Timed words: what every source of words (a TTS engine, the aligner, a JSON file, a recogniser)
hands the gesture planner, and the checks that turn bad input into one-line errors.

A word's `start_s` / `end_s` are seconds from the start of its utterance's audio (say, speak,
render) or, for live words (`POST /words`), on the daemon's monotonic clock.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesture_robot.errors import ConfigError
from gesture_robot.paths import shown
from gesture_robot.words import MAX_TEXT_CHARS

#: The most words one JSON of timed words (or one POST /words) may hold.
MAX_WORDS = 2000

WORD_PATTERN = re.compile(r"[\w'’*-]+", re.UNICODE)


@dataclass(frozen=True)
class TimedWord:
    """One spoken word: as written (case and marks kept: emphasis reads them) and when (s)."""

    text: str
    start_s: float
    end_s: float

    @property
    def key(self) -> str:
        """The word as the lexicon matches it: lower case, without emphasis marks or quotes."""
        return normalise(self.text)


@dataclass(frozen=True)
class Utterance:
    """Synthesised speech: mono float32 samples in [-1, 1], its rate, and its timed words."""

    text: str
    voice: str
    samples: np.ndarray
    sample_rate: int
    words: tuple[TimedWord, ...]
    word_times_from: str  # "engine" or "alignment"

    @property
    def duration_s(self) -> float:
        return self.samples.size / self.sample_rate


def normalise(word: str) -> str:
    return word.strip("*_\"'’.,;:!?()").replace("’", "'").lower()


def text_words(text: str) -> list[str]:
    """The words of a text in order, as written (punctuation dropped, marks such as *this* kept)."""
    return [w for w in WORD_PATTERN.findall(text) if normalise(w)]


def check_text(raw: object, where: str) -> str:
    """The text of a say/speak request, or a ConfigError naming `where`: not a string, not UTF-8,
    empty, too long, or without a single word."""
    if isinstance(raw, bytes):
        try:
            raw = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ConfigError(where, None, f"is not UTF-8 text (byte {exc.start})", "save the text as UTF-8") from None
    if not isinstance(raw, str):
        raise ConfigError(where, None, f"must be a string, not {type(raw).__name__}", 'give the words, e.g. "Hello"')
    try:
        raw.encode("utf-8")
    except UnicodeEncodeError as exc:  # a command line's undecodable bytes (surrogate escapes)
        raise ConfigError(where, None, f"is not UTF-8 text (character {exc.start})", "give the text in UTF-8") from None
    text = raw.strip()
    if not text:
        raise ConfigError(where, None, "is empty", "give the words to say")
    if len(text) > MAX_TEXT_CHARS:
        raise ConfigError(
            where, None, f"is {len(text)} characters, more than {MAX_TEXT_CHARS}", "split it into shorter utterances"
        )
    if not text_words(text):
        raise ConfigError(where, None, "has no words (only punctuation or symbols)", "give the words to say")
    return text


def read_text_file(path: Path) -> str:
    """A transcript file's text (`render --text`), with the same checks as a request's."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise ConfigError(shown(path), None, f"cannot be read ({exc.strerror})", "give a readable text file") from None
    if path.suffix.lower() == ".json":
        return data.decode("utf-8", errors="replace")
    return check_text(data, shown(path))


def check_words(raw: object, where: str, *, not_before_s: float | None = None) -> list[TimedWord]:
    """Timed words from JSON (`[{"word": "no", "start_s": 1.2, "end_s": 1.5}, ...]`), checked:
    each a word with finite times, end not before start, in order of start; `not_before_s`:
    words that ended before it are refused (live words in the past)."""
    if not isinstance(raw, list) or not raw:
        raise ConfigError(
            where,
            "words",
            "must be a non-empty list of {word, start_s, end_s}",
            'e.g. [{"word": "no", "start_s": 1.2, "end_s": 1.5}]',
        )
    if len(raw) > MAX_WORDS:
        raise ConfigError(where, "words", f"holds {len(raw)} words, more than {MAX_WORDS}", "send fewer at a time")
    words: list[TimedWord] = []
    for i, item in enumerate(raw):
        key = f"words[{i}]"
        if not isinstance(item, dict) or set(item) - {"word", "start_s", "end_s", "conf"} or "word" not in item:
            raise ConfigError(
                where,
                key,
                "must be {word, start_s, end_s} (conf optional)",
                'e.g. {"word": "no", "start_s": 1.2, "end_s": 1.5}',
            )
        word, start, end = item["word"], item.get("start_s"), item.get("end_s")
        if not isinstance(word, str) or not normalise(word):
            raise ConfigError(where, f"{key}.word", "must be a non-empty string", 'e.g. "no"')
        start, end = _seconds(start, where, f"{key}.start_s"), _seconds(end, where, f"{key}.end_s")
        if end < start:
            raise ConfigError(where, f"{key}.end_s", f"{end} is before its start_s {start}", "swap or fix them")
        if words and start < words[-1].start_s:
            raise ConfigError(
                where,
                f"{key}.start_s",
                f"{start} is before the previous word's {words[-1].start_s}",
                "send the words in the order they are spoken",
            )
        if not_before_s is not None and end < not_before_s:
            raise ConfigError(
                where,
                f"{key}.end_s",
                f"{end:.3f} is in the past (now {not_before_s:.3f} on the daemon's monotonic clock)",
                "send words as they are recognised, stamped with time.monotonic() of this machine",
            )
        words.append(TimedWord(word, start, end))
    return words


def _seconds(value: object, where: str, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(where, key, f"must be a finite number of seconds, not {value!r}", "give the time as a number")
    return float(value)


def read_words_json(path: Path) -> list[TimedWord]:
    """A JSON file of timed words, taken as is (after `check_words`)."""
    try:
        raw = json.loads(Path(path).read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(
            shown(path),
            None,
            f"is not a readable UTF-8 JSON file ({exc})",
            'write [{"word": ..., "start_s": ..., "end_s": ...}, ...]',
        ) from None
    if isinstance(raw, dict) and "words" in raw:
        raw = raw["words"]
    return check_words(raw, shown(path))
