"""The choices and options of the synthetic corpus: motion structures (`synth-corpus --gestures`),
voices (`--voice`) and `CorpusOptions`, the one home of every `synth-corpus` default and its help.

A module of its own, without numpy or scipy, so that the CLI builds its parser from these
(`gesture_robot.option_fields`) without importing the generators (synth_gestures and
synth_voice pull in scipy.signal).
"""

from __future__ import annotations

from dataclasses import dataclass

from gesture_robot.option_fields import option

#: "units": gesture units with phases (synth_phases); "beats": beats on both arms (the first corpus).
STRUCTURES: tuple[str, ...] = ("units", "beats")

#: Text-to-speech engines synth_voice drives when installed, and the synthetic voice it always has.
ENGINES: tuple[str, ...] = ("espeak-ng", "flite", "festival")
VOICES: tuple[str, ...] = ENGINES + ("synthetic",)


def speaker_patterns(text: str) -> list[str]:
    """--speakers' comma-separated patterns, blanks dropped."""
    return [part.strip() for part in text.split(",") if part.strip()]


@dataclass(frozen=True)
class CorpusOptions:
    """What `write_corpus` writes (`motion.synth_corpus`, whose docstring says what each does)."""

    takes: int = option(12, "number of takes (default {default})", metavar="N")
    seconds: float = option(30.0, "length of each take, >= 4 (default {default})", metavar="S")
    seed: int = option(0, "random seed (default {default})", metavar="K")
    voice: str = option(
        "auto",
        "speech source (default {default}: every installed TTS engine; synthetic without one)",
        choices=("auto",) + VOICES,
    )
    #: fnmatch patterns on "engine:voice" ('!' excludes); None: every speaker.
    speakers: list[str] | None = option(
        None,
        "comma-separated engine:voice patterns to draw speakers from, '!' to "
        "exclude (e.g. 'espeak-ng:en-us+*,flite:*' or '!festival:*'; default: all)",
        metavar="PATTERNS",
        parse=speaker_patterns,
    )
    gestures: str = option(
        "units",
        "motion structure: units (phases, handedness, space, shapes) or beats (default {default})",
        choices=STRUCTURES,
    )
    augmentation: bool = option(True, "clean speech: no room noise, reverberation or level", flag="--no-augment")
    #: Room tone, hum, breaths, clicks and cut pauses in the pauses (`recording_noise.py`).
    pause_sounds: bool = option(
        True, "no room tone, hum, breaths, clicks or cut silence in the pauses (the corpus before them)"
    )
    fps: float = option(60.0, "BVH frame rate (default {default}, as Trinity's mocap)")
    progress: bool = option(True, "", cli=False)  # the command's -q
