"""Bench rows of the words' gestures: `say` from command to first sound, and the stroke and
alignment figures of `evaluate --words` on utterances synthesised here.

Command to first sound walks the daemon's own say path with its own parts: the text synthesised
in-process (`runtime.say.DaemonWords.say`), its first part prepared in the features/model
stage's loop (a real `ModelProcess` as `say` starts it, its speech preparer warm, as in a daemon
whose first request has been served), the words' gestures laid over and retargeted, and the
sound started by `SpeakMode.start` (the rest is prepared while it plays); the figure ends at the
monotonic time the player's first callback says its first sample reaches the sound card
(`heard_start_s`). Without an output device the row says so and has no value.
"""

from __future__ import annotations

import logging
import queue
import tempfile
import time
from pathlib import Path

import numpy as np

from gesture_robot.bench import BenchOptions, BenchRow

log = logging.getLogger(__name__)

AREA = "words"
#: The issue's goal: say to first sound for a 10-word sentence.
FIRST_SOUND_GOAL_S = 0.3
#: Ten words; their lexicon word ("you", 1.2 s in) leaves its preparation room, so no lead
#: delays the sound (`runtime.say`, SAY_LEAD_MAX_S).
TEN_WORDS = "The train leaves at nine, so you should hurry now."


def first_sound_seconds(repeats: int) -> tuple[list[float], str]:
    """Seconds from `say` to the first sample heard, per repeat; a note on what was measured."""
    from gesture_robot.audio.devices import resolve_device
    from gesture_robot.config import load_config
    from gesture_robot.description import load_robot
    from gesture_robot.errors import AudioError
    from gesture_robot.retarget import Retargeter
    from gesture_robot.runtime.clocks import MonotonicClock
    from gesture_robot.runtime.model_process import ModelProcess, ModelSpec, SourceSpec
    from gesture_robot.runtime.say import DaemonWords
    from gesture_robot.runtime.speak import SpeakMode
    from gesture_robot.runtime.speech_prep import FIRST_PART_S
    from gesture_robot.runtime.watchdog import Watchdog

    try:  # no sound card: nothing to time, so the model process is not started for nothing
        resolve_device(None, "output")
    except AudioError as exc:
        return [], f"no sound output here ({str(exc).splitlines()[0]})"
    config = load_config()
    spec = ModelSpec(
        config.model.path or None,
        config.audio.vad_aggressiveness,
        config.audio.silence_to_rest_seconds,
        config.model.torch_threads,
        logging.WARNING,
        sampling=config.model.sampling,
        speak_requests=True,
    )
    stage = ModelProcess(spec, SourceSpec(live=False), queue.Queue(), Watchdog(MonotonicClock(), {}), 0.2)
    stage.start()
    stage.go()
    words = DaemonWords(None, tuple(stage.joint_names), stage.fps)
    retarget = Retargeter.for_skeleton(load_robot("nao_sim"), stage.joint_names)
    speaker = SpeakMode(
        stage.prepare_speech, lambda q: retarget.sequence(q)[0], stage.fps, None, None, stage.prepare_speech_parts
    )
    times: list[float] = []
    try:
        for k in range(repeats + 1):  # the first warms the preparer (its model loaded) and the caches
            asked = time.monotonic()
            path, layer, _ = words.say(TEN_WORDS, None)
            try:
                request = speaker.start(path, layer, first_part_s=FIRST_PART_S)
            except AudioError as exc:
                return [], f"no sound output here ({str(exc).splitlines()[0]})"
            player = request.player
            while player.heard_start_s is None:
                time.sleep(0.0005)
            if k:
                times.append(player.heard_start_s - asked)
            while not request.complete:
                time.sleep(0.01)
            speaker.stop()
    finally:
        speaker.stop()
        stage.stop()
        words.close()
    return times, f"espeak-ng, demo model, first part {FIRST_PART_S:.1f} s, warm speech preparer, best of {repeats}"


def run(options: BenchOptions) -> list[BenchRow]:
    from gesture_robot.config import load_config
    from gesture_robot.description import load_robot
    from gesture_robot.model import load_model
    from gesture_robot.words.evaluate import WITH_WORDS, WITHOUT_WORDS, evaluate_words, words_corpus
    from gesture_robot.words.lexicon import load_lexicon

    times, note = first_sound_seconds(1 if options.quick else 5)
    best = float(min(times)) if times else float("nan")
    rows = [
        BenchRow(
            AREA,
            "say: command to first sound, 10 words",
            best,
            "s",
            goal=f"<= {FIRST_SOUND_GOAL_S} s",
            met=bool(best <= FIRST_SOUND_GOAL_S) if times else None,
            note=note + (f"; median {np.median(times):.3f} s" if times else ""),
        )
    ]
    texts = WITH_WORDS[:1] if options.quick else WITH_WORDS + WITHOUT_WORDS
    with tempfile.TemporaryDirectory(prefix="gesture-robot-bench-words-") as folder:
        corpus = words_corpus(Path(folder), texts=texts)
        result = evaluate_words(corpus, load_model(None), load_robot(options.robot), load_config(), load_lexicon())
    errors = [abs(s.error_s) for s in result.strokes]
    rows.append(
        BenchRow(
            AREA,
            "strokes: apex at the servos within 150 ms of the word",
            result.landed_share * 100,
            "%",
            goal=">= 90 %",
            met=bool(result.landed_share >= 0.9),
            note=f"{len(result.strokes)} lexicon hits, median |error| {np.median(errors) * 1e3:.0f} ms",
        )
    )
    align = float(np.median(result.alignment_errors_s)) if result.alignment_errors_s else float("nan")
    rows.append(
        BenchRow(
            AREA,
            "alignment: median |aligned - engine| word start",
            align * 1e3,
            "ms",
            goal="<= 60 ms",
            met=bool(align <= 0.060),
            note=f"festival speech aligned with espeak-ng, {len(result.alignment_errors_s)} words",
        )
    )
    return rows
