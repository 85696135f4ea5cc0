"""`gesture-robot evaluate FOLDER --words`: how well the words' gestures land, on a folder of
speech files with their transcripts.

Each audio file `NAME.wav` (any format `load_audio` reads) comes with `NAME.txt` (its
transcript, aligned with the recording) and/or `NAME.json` (its timed words, e.g. a TTS
engine's own: `words_corpus` writes such a folder). Figures:

- alignment: where both are given, the median distance between a word's aligned start and its
  start in the JSON (the engine's own times, for synthesised speech);
- strokes: the share of lexicon hits whose apex at the servos (`measure.stroke_timings`) lies
  within 150 ms of the word's onset, and the median distance;
- files without lexicon words: whether the poses are exactly the model's (the learned motion,
  and with it the six gesture figures of `evaluate FOLDER`, is untouched).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gesture_robot.errors import ConfigError
from gesture_robot.paths import shown
from gesture_robot.words import DEFAULT_VOICE
from gesture_robot.words.measure import StrokeTiming, hit_plans, played_commands, stroke_timings
from gesture_robot.words.plan import UtteranceGestures, WordTimes, words_for_recording
from gesture_robot.words.timed_words import read_words_json

if TYPE_CHECKING:
    from gesture_robot.config import DaemonConfig
    from gesture_robot.description import RobotDescription
    from gesture_robot.model.protocol import PoseModel
    from gesture_robot.words.lexicon import Lexicon

log = logging.getLogger(__name__)

AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".mp3")


@dataclass
class WordsEvaluation:
    files: int = 0
    alignment_errors_s: list[float] = field(default_factory=list)
    strokes: list[StrokeTiming] = field(default_factory=list)
    unmatched: list[str] = field(default_factory=list)  # transcripts that did not match
    plain_files: int = 0  # files without lexicon words
    plain_unchanged: int = 0

    @property
    def landed_share(self) -> float:
        return float(np.mean([s.lands for s in self.strokes])) if self.strokes else float("nan")

    def rows(self) -> list[tuple[str, str]]:
        errors = np.abs([s.error_s for s in self.strokes]) if self.strokes else np.array([np.nan])
        align = np.array(self.alignment_errors_s) if self.alignment_errors_s else np.array([np.nan])
        aligned = (
            f"{np.median(align) * 1e3:.0f} ms over {len(self.alignment_errors_s)} words (goal <= 60 ms)"
            if self.alignment_errors_s
            else "n/a (no file with both NAME.txt and NAME.json)"
        )
        return [
            ("files", f"{self.files}"),
            ("alignment: median |aligned - engine| word start", aligned),
            (
                "alignment: 90th percentile",
                f"{np.percentile(align, 90) * 1e3:.0f} ms" if self.alignment_errors_s else "n/a",
            ),
            (
                "strokes: apex at the servos within 150 ms of the word",
                f"{self.landed_share * 100:.0f} % of {len(self.strokes)} lexicon hits (goal >= 90 %)",
            ),
            ("strokes: median |apex - onset|", f"{np.median(errors) * 1e3:.0f} ms"),
            ("files without lexicon words: poses exactly the model's", f"{self.plain_unchanged} of {self.plain_files}"),
            ("transcripts that did not match (audio only)", ", ".join(self.unmatched) or "none"),
        ]


def speech_files(folder: Path) -> list[tuple[Path, Path | None, Path | None]]:
    """(audio, transcript .txt or None, timed words .json or None) for every audio file with either."""
    if not folder.is_dir():
        raise ConfigError(shown(folder), None, "is not a folder", "give a folder of NAME.wav + NAME.txt / NAME.json")
    found = []
    for audio in sorted(p for p in folder.iterdir() if p.suffix.lower() in AUDIO_SUFFIXES):
        text, words = audio.with_suffix(".txt"), audio.with_suffix(".json")
        if text.exists() or words.exists():
            found.append((audio, text if text.exists() else None, words if words.exists() else None))
    if not found:
        raise ConfigError(
            shown(folder),
            None,
            "has no audio file with a transcript (NAME.txt) or timed words (NAME.json)",
            "add them beside each audio file",
        )
    return found


def _retargeted(robot: RobotDescription, model: PoseModel, positions: np.ndarray) -> np.ndarray:
    """(T, n) robot angles of `positions` (T, J, 3), a fresh retargeting from rest, with the model's
    skeleton neutral as in the runtime (`Retargeter.for_model`)."""
    from gesture_robot.retarget import Retargeter

    return Retargeter.for_model(robot, model).sequence(positions)[0]


def evaluate_words(
    folder: Path, model: PoseModel, robot: RobotDescription, config: DaemonConfig, lexicon: Lexicon
) -> WordsEvaluation:
    from gesture_robot.audio import load_audio
    from gesture_robot.audio.vad import speech_per_frame_with

    result = WordsEvaluation()
    gestures = UtteranceGestures(lexicon, tuple(model.joint_names))
    audio_cfg, period_s = config.audio, config.control.control_period_s
    for audio, text, words_json in speech_files(folder):
        samples, rate = load_audio(audio)
        result.files += 1
        reference = read_words_json(words_json) if words_json else None
        if text is not None:
            words = words_for_recording(samples, rate, text, shown(audio))
            if words.reason:
                result.unmatched.append(audio.name)
            if reference is not None and words.words:
                result.alignment_errors_s += [
                    abs(a.start_s - r.start_s) for a, r in zip(words.words, reference) if a.key == r.key
                ]
        else:
            words = WordTimes(tuple(reference or ()), " ".join(w.text for w in reference or ()), "json")
        positions = model.generate(samples, rate)
        speaking = speech_per_frame_with(audio_cfg, samples, rate, positions.shape[0], model.fps)
        laid, speaking_laid, hits = gestures.apply(positions, model.fps, speaking, words, samples, rate)
        if not hits:
            result.plain_files += 1
            result.plain_unchanged += int(np.array_equal(laid, positions) and np.array_equal(speaking_laid, speaking))
            continue
        names = tuple(model.joint_names)
        plain_angles = _retargeted(robot, model, positions)
        laid_angles = _retargeted(robot, model, laid)
        plain = played_commands(robot, config, plain_angles, speaking_laid, model.fps, names)
        gestured = played_commands(robot, config, laid_angles, speaking_laid, model.fps, names)
        plans = hit_plans(
            positions,
            model.fps,
            hits,
            gestures.skeleton,
            partial(_retargeted, robot, model),
        )
        timings = stroke_timings(plans, model.fps, plain, gestured, period_s)
        for t in timings:
            log.info(
                "%s: %s on %r at %.2f s: apex %+.0f ms",
                audio.name,
                t.hit.gesture.name,
                t.hit.word,
                t.hit.onset_s,
                t.error_s * 1e3,
            )
        result.strokes += timings
    return result


#: Test utterances for the figures (`words_corpus`): lexicon words in dialogue sentences, and
#: sentences without any (the learned motion alone).
WITH_WORDS = (
    "Hello, I am glad you came. No, this is not it.",
    "First we take the big box, and then we put it over there. Do you see?",
    "I never said that you were wrong, but my answer is still no.",
    "Yes, all of it is here. I think you will like this small one.",
    "We tried everything, but nothing worked. Is that what you wanted?",
    "My friend told me a huge story about the weather in the mountains.",
)
WITHOUT_WORDS = (
    "The weather was mild and the garden looked green after the rain.",
    "Music drifted across the quiet street while people walked home slowly.",
)


def words_corpus(
    folder: Path,
    voice: str = DEFAULT_VOICE,
    texts: tuple[str, ...] = WITH_WORDS + WITHOUT_WORDS,
    reference_voice: str | None = "festival",
) -> Path:
    """Write NAME.wav + NAME.json (the engine's word times, as say uses them) for each text; with
    `reference_voice`, also that voice's rendering with NAME.txt, whose alignment (against
    espeak-ng) is measured against that engine's own times: on a voice other than the one it
    aligns with."""
    import json

    import soundfile

    from gesture_robot.words.tts import synthesize

    folder.mkdir(parents=True, exist_ok=True)
    for i, text in enumerate(texts):
        for tag, v in (("a", voice), ("b", reference_voice)):
            if v is None:
                continue
            u = synthesize(text, v)
            stem = folder / f"utt{i:02d}{tag}"
            soundfile.write(stem.with_suffix(".wav"), u.samples, u.sample_rate, subtype="PCM_16")
            if tag == "b":  # the other voice: its words are aligned, its engine's times the reference
                stem.with_suffix(".txt").write_text(text + "\n", encoding="utf-8")
            stem.with_suffix(".json").write_text(
                json.dumps(
                    [{"word": w.text, "start_s": round(w.start_s, 4), "end_s": round(w.end_s, 4)} for w in u.words]
                ),
                encoding="utf-8",
            )
    return folder
