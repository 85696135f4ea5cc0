"""Speech from the installed TTS engines, with the time of every word taken from the engine.

- espeak-ng: its library in this process (`words.espeak`) reports each word's position in the
  text and in the audio; no file round trip, so `say` starts quickly.
- festival: a Scheme script synthesises the utterance and prints every item of its Word
  relation with its `word_start` / `word_end` features (the segment times festival computed).
- flite: the CLI has no word times (`-pw` prints the words only): its words are timed by
  aligning its audio with an espeak-ng rendering of the same text (`words.align`), and the
  utterance says so (`word_times_from`).

A voice is written `ENGINE` or `ENGINE:NAME` (`espeak-ng:en-us`, `festival:kal_diphone`,
`flite:slt`); `DEFAULT_VOICE` is espeak-ng's English.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

from gesture_robot.errors import ConfigError
from gesture_robot.words import DEFAULT_VOICE
from gesture_robot.words.espeak import espeak_engine
from gesture_robot.words.timed_words import TimedWord, Utterance, normalise

ENGINES = ("espeak-ng", "festival", "flite")
#: How long an external engine may take for one utterance (s): festival starts in about 0.5 s
#: and synthesises faster than real time, so a 5000-character text fits well inside this.
ENGINE_TIMEOUT_S = 60.0


def parse_voice(voice: str | None) -> tuple[str, str]:
    """(engine, voice name) of a voice string; a ConfigError for an engine not installed."""
    voice = voice or DEFAULT_VOICE
    engine, _, name = voice.partition(":")
    if engine not in ENGINES:
        raise ConfigError(
            None,
            "voice",
            f"unknown TTS engine {engine!r} in {voice!r}",
            f"use one of {', '.join(ENGINES)} (e.g. {DEFAULT_VOICE})",
        )
    program = {"espeak-ng": "espeak-ng", "festival": "festival", "flite": "flite"}[engine]
    if engine != "espeak-ng" and shutil.which(program) is None:
        raise ConfigError(
            None,
            "voice",
            f"{engine} is not installed",
            f"install it (apt-get install {program}) or use {DEFAULT_VOICE}",
        )
    return engine, name


def check_voice(voice: str | None) -> None:
    """Refuse an unknown voice before anything starts (the command line checks it before the
    bus opens): espeak-ng's are looked up in the library, flite's in its list, festival's by
    selecting it in a festival run (about 0.3 s)."""
    engine, name = parse_voice(voice)
    if engine == "espeak-ng":
        espeak_engine().select(name or "en")
    elif engine == "flite" and name:
        _check_flite_voice(name)
    elif engine == "festival" and name:
        _check_festival_voice(name)


def _check_flite_voice(name: str) -> None:
    listed = _run(["flite", "-lv"], "flite").split(":", 1)[-1].split()
    if name not in listed:  # flite says the default voice instead of an unknown one
        raise ConfigError(None, "voice", f"flite has no voice {name!r}", f"use one of {', '.join(listed)}")


def _check_festival_voice(name: str) -> None:
    if not re.fullmatch(r"[A-Za-z0-9_]+", name):
        raise ConfigError(None, "voice", f"festival voice {name!r} is not a voice name", "e.g. festival:kal_diphone")
    with tempfile.TemporaryDirectory(prefix="gesture-robot-festival-") as folder:
        script = Path(folder) / "voice.scm"
        script.write_text(f"(voice_{name})\n", encoding="utf-8")
        _run(["festival", "-b", str(script)], "festival")  # an unknown voice: a ConfigError naming it


def synthesize(text: str, voice: str | None = None) -> Utterance:
    """Say `text` (already checked: `timed_words.check_text`) with `voice`; word times from the engine."""
    engine, name = parse_voice(voice)
    if engine == "espeak-ng":
        return espeak_engine().synthesize(text, name or "en", voice or DEFAULT_VOICE)
    if engine == "festival":
        return _festival(text, name, voice or engine)
    return _flite(text, name, voice or engine)


def _scheme_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _run(command: list[str], engine: str) -> str:
    try:
        done = subprocess.run(
            command, check=False, capture_output=True, timeout=ENGINE_TIMEOUT_S, stdin=subprocess.DEVNULL
        )
    except subprocess.TimeoutExpired:
        raise ConfigError(
            None, "text", f"{engine} took longer than {ENGINE_TIMEOUT_S:.0f} s", "give a shorter text"
        ) from None
    out = done.stdout.decode("utf-8", errors="replace")
    errors = done.stderr.decode("utf-8", errors="replace")
    if done.returncode != 0 or "unbound variable" in errors:
        unbound = re.search(r"unbound variable : voice_(\S+)", errors)
        if unbound:
            raise ConfigError(
                None,
                "voice",
                f"festival has no voice {unbound.group(1)!r}",
                "list them in festival with (voice.list), e.g. festival:kal_diphone",
            )
        last = (errors.strip().splitlines() or ["no message"])[-1]
        raise ConfigError(None, "voice", f"{engine} failed ({last})", "check the voice name, or use " + DEFAULT_VOICE)
    return out


def _festival(text: str, name: str, voice: str) -> Utterance:
    from gesture_robot.audio import load_audio

    with tempfile.TemporaryDirectory(prefix="gesture-robot-festival-") as folder:
        wav = Path(folder) / "speech.wav"
        script = Path(folder) / "say.scm"
        select = f"(voice_{name})\n" if name else ""
        if name and not re.fullmatch(r"[A-Za-z0-9_]+", name):
            raise ConfigError(
                None, "voice", f"festival voice {name!r} is not a voice name", "e.g. festival:kal_diphone"
            )
        script.write_text(
            select + f"(set! utt (Utterance Text {_scheme_string(text)}))\n(utt.synth utt)\n"
            f"(utt.save.wave utt {_scheme_string(str(wav))} 'riff)\n"
            "(mapcar (lambda (w) (format t \"WORD\\t%s\\t%f\\t%f\\n\" (item.name w) (item.feat w \"word_start\") "
            "(item.feat w \"word_end\"))) (utt.relation.items utt 'Word))\n",
            encoding="utf-8",
        )
        out = _run(["festival", "-b", str(script)], "festival")
        if not wav.exists():
            raise ConfigError(
                None,
                "voice",
                f"festival has no voice {name!r}" if name else "festival said nothing",
                "list them in festival with (voice.list), e.g. festival:kal_diphone",
            )
        samples, rate = load_audio(wav)
    words = []
    for line in out.splitlines():
        parts = line.split("\t")
        if len(parts) == 4 and parts[0] == "WORD" and normalise(parts[1]):
            words.append(TimedWord(parts[1], float(parts[2]), float(parts[3])))
    return Utterance(text, voice, samples, rate, tuple(words), "engine")


def _flite(text: str, name: str, voice: str) -> Utterance:
    from gesture_robot.audio import load_audio
    from gesture_robot.words.align import align_words

    if name:
        _check_flite_voice(name)
    with tempfile.TemporaryDirectory(prefix="gesture-robot-flite-") as folder:
        wav = Path(folder) / "speech.wav"
        _run(["flite", *(["-voice", name] if name else []), "-t", text, "-o", str(wav)], "flite")
        samples, rate = load_audio(wav)
    aligned = align_words(samples, rate, text)
    return Utterance(text, voice, samples, rate, aligned.words, "alignment")
