"""Words in the daemon: `--say TEXT` / `POST /say`, `/speak` with a transcript, `POST /words`.

Why here: `words` (TTS, alignment, the lexicon, the overlay) sits beside model and retarget and
knows nothing of the runtime; this is where it meets speak mode and the control loop.

- say: the text is synthesised in this process (libespeak-ng in-process, so the first sound
  comes quickly), written to a WAV in a private folder for the speech preparer, and said as speak
  mode says a file; the engine's word times place the lexical gestures over the model's poses,
  computed with the whole utterance known.
- speak with a transcript: the transcript is aligned with the file on a thread of its own while
  the file's poses are prepared; a transcript that does not match is logged and the file is
  gestured to from its audio alone.
- live words: `LiveWordGestures` keeps their gestures, and the control loop's retargeter lays
  them over each live pose at the moment it is handed over (`WordRetargeter`).
"""

from __future__ import annotations

import itertools
import logging
import shutil
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gesture_robot.control.controller import BLEND_SECONDS
from gesture_robot.runtime.speak import GestureLayer
from gesture_robot.words.lexicon import load_lexicon
from gesture_robot.words.overlay import LiveWordGestures
from gesture_robot.words.plan import UtteranceGestures, WordTimes, words_for_recording
from gesture_robot.words.timed_words import TimedWord, Utterance, check_text, check_words

if TYPE_CHECKING:
    from gesture_robot.runtime.control_loop import PoseRetargeter

log = logging.getLogger(__name__)


class DaemonWords:
    """The daemon's lexicon and overlays for one model skeleton; a private folder for say's WAVs."""

    def __init__(self, lexicon_path: Path | None, joint_names: tuple[str, ...], fps: float):
        self.gestures = UtteranceGestures(load_lexicon(lexicon_path), joint_names)
        self.live = LiveWordGestures(self.gestures.lexicon, self.gestures.skeleton)
        self.fps = fps
        self._folder = Path(tempfile.mkdtemp(prefix="gesture-robot-say-"))
        self._numbers = itertools.count(1)
        #: Transcripts being aligned (`transcript_layer`); two, so a /speak that replaces one
        #: being aligned need not wait for it.
        self._aligner = ThreadPoolExecutor(max_workers=2, thread_name_prefix="transcript-align")
        _warm_tts()

    def layer(self, words: WordTimes, lead_s: float = 0.0) -> GestureLayer:
        """The words' gestures over an utterance's poses; called for say's first part and again
        for the whole (the hits are logged once). `lead_s` (`with_lead`): the silence before the
        voice counts as speech, so the blend out of rest is done by the first stroke."""
        calls = itertools.count()

        def lay(
            positions: np.ndarray, speaking: np.ndarray, samples: np.ndarray, rate: int
        ) -> tuple[np.ndarray, np.ndarray]:
            laid, speaking, _ = self.gestures.apply(
                positions, self.fps, speaking, words, samples, rate, log_hits=next(calls) == 0
            )
            speaking[: round(lead_s * self.fps)] = True
            return laid, speaking

        return lay

    def transcript_layer(self, path: Path, text: str, where: str) -> GestureLayer:
        """For `/speak {"path", "text"}`: the transcript is aligned with the file on a thread of
        its own, from now on, while the speech preparer computes the poses; the layer waits for
        it. Why: one after the other, the sound waited for both (6 s of speech at load 15: the
        alignment 0.8 s, the poses 0.4 s), and the alignment held the request's own thread."""
        from gesture_robot.runtime.speech_prep import read_utterance

        text = check_text(text, f"{where} text")
        aligned = self._aligner.submit(lambda: words_for_recording(*read_utterance(path), text, where))

        def lay(
            positions: np.ndarray, speaking: np.ndarray, samples: np.ndarray, rate: int
        ) -> tuple[np.ndarray, np.ndarray]:
            laid, speaking, _ = self.gestures.apply(positions, self.fps, speaking, aligned.result(), samples, rate)
            return laid, speaking

        return lay

    def say(self, text: str, voice: str | None) -> tuple[Path, GestureLayer, float]:
        """Synthesise `text`: (the WAV to say, its gesture layer, synthesis seconds)."""
        import soundfile

        from gesture_robot.words.tts import synthesize

        started = time.perf_counter()
        utterance, lead_s = with_lead(synthesize(check_text(text, "say text"), voice), self.gestures)
        number = next(self._numbers)
        # The preparer reads the file while its first part plays; the one before may still be
        # read (its rest, if it was replaced just now): older ones are done with.
        (self._folder / f"say-{number - 2}.wav").unlink(missing_ok=True)
        path = self._folder / f"say-{number}.wav"
        soundfile.write(path, utterance.samples, utterance.sample_rate, subtype="PCM_16")
        log.info(
            "say (%s, %d words, %.1f s%s): %s",
            utterance.voice,
            len(utterance.words),
            utterance.duration_s,
            f", the voice {lead_s:.2f} s after its first gesture starts" if lead_s else "",
            text if len(text) <= 80 else text[:77] + "...",
        )
        return (
            path,
            self.layer(WordTimes(utterance.words, text, utterance.word_times_from), lead_s),
            time.perf_counter() - started,
        )

    def add_live_words(self, raw: object) -> dict[str, int]:
        """`POST /words`: timed words on this machine's monotonic clock (time.monotonic())."""
        now = time.monotonic()
        return self.live.add(check_words(raw, "/words", not_before_s=now - LATE_WORDS_LIMIT_S), now)

    def close(self) -> None:
        self._aligner.shutdown(wait=False, cancel_futures=True)
        shutil.rmtree(self._folder, ignore_errors=True)


#: The longest say waits before its voice so that its first lexical gesture is made in full (s):
#: a hand to the chest on a first-word "I" needs its 0.65 s preparation (the lexicon's envelope).
SAY_LEAD_MAX_S = 0.7


def with_lead(utterance: Utterance, gestures: UtteranceGestures) -> tuple[Utterance, float]:
    """(the utterance with silence before its voice where its first lexical gesture needs it,
    that silence in s). Why: preparation cannot start before the utterance, and the controller
    blends out of rest over BLEND_SECONDS from the first frame counted as speech, so a stroke on
    the first word ("No, ...", "I think ...") would be squeezed and start from rest, weaker than
    the same word mid-sentence. The robot starts the gesture, the voice follows: only as long as
    the earliest hit needs (its preparation, at least the blend), at most SAY_LEAD_MAX_S."""
    hits = gestures.hits(WordTimes(utterance.words, utterance.text, utterance.word_times_from))
    need_s = max((max(-h.gesture.span_s[0], BLEND_SECONDS) - h.apex_s for h in hits), default=0.0)
    lead_s = float(np.clip(need_s, 0.0, SAY_LEAD_MAX_S))
    if lead_s < 1.0 / SAY_LEAD_STEP_HZ:
        return utterance, 0.0
    lead_s = round(lead_s * SAY_LEAD_STEP_HZ) / SAY_LEAD_STEP_HZ
    pad = np.zeros(round(lead_s * utterance.sample_rate), np.float32)
    words = tuple(TimedWord(w.text, w.start_s + lead_s, w.end_s + lead_s) for w in utterance.words)
    return replace(utterance, samples=np.concatenate([pad, utterance.samples]), words=words), lead_s


#: The lead is a whole number of model frames (20 fps), so the voice's frames stay on the grid.
SAY_LEAD_STEP_HZ = 20.0


#: A live word that ended longer ago than this is refused (its moment is gone: the reply says
#: so); a word that ended less long ago may still get a gesture that can be made late.
LATE_WORDS_LIMIT_S = 3.0


class WordRetargeter:
    """The control loop's retargeter with live words' gestures laid over each pose first (at the
    time it is handed over, `clock.now()`); everything else is the wrapped retargeter's."""

    def __init__(self, retargeter: PoseRetargeter, live: LiveWordGestures, now: Callable[[], float]):
        self._retargeter = retargeter
        self._live = live
        self._now = now

    def frame(self, positions: np.ndarray) -> np.ndarray:
        return self._retargeter.frame(self._live.frame(np.asarray(positions), self._now()))

    def __getattr__(self, name: str) -> object:
        return getattr(self._retargeter, name)


def _warm_tts() -> None:
    """Load libespeak-ng and the WAV writer now, so the first say does not wait for them; one
    that cannot load is said by the say that needs it (a daemon that never says still runs)."""
    import soundfile  # noqa: F401

    from gesture_robot.errors import ConfigError
    from gesture_robot.words.tts import check_voice

    try:
        check_voice(None)
    except ConfigError:
        pass
