"""A small corpus of real files, WAV + BVH on the Trinity skeleton, where motion follows speech.

`write_corpus(folder, takes=12, seconds=30, seed=0)` (`CorpusOptions`' fields) writes, for k = 0 .. takes - 1:

    synth_000.wav   mono 16-bit PCM at 22,050 Hz: phrases with pauses spoken by one speaker drawn
                    from the installed TTS engines (espeak-ng, flite, festival; or synthetic),
                    with room noise, reverberation and level augmentation (synth_voice.py)
    synth_000.bvh   the Trinity 46-joint skeleton (cm, Y up, facing -Z) at `fps` (60, as Trinity)
    manifest.csv    name,audio,bvh (a dataset manifest for `discover_pairs`)
    corpus.json     seed, voice, rates, and per take the speaker, the augmentation, the speech
                    intervals and beat times (s), found on the clean speech

The motion is gesture units with phases, handedness, gesture space and stroke shapes for a
speaker style drawn per take (`--gestures units`, synth_phases.py), or the first corpus' beats
on both arms (`--gestures beats`).

Each take draws from its own generator seeded with (seed, k), so a take depends only on the seed
and its index: `--takes 4` writes the first four takes of `--takes 12` exactly. The same seed, voice
and espeak-ng version give byte-identical files.
"""

from __future__ import annotations

import csv
import json
import logging
import os
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import soundfile as sf
from tqdm import tqdm

from gesture_robot.errors import ConfigError
from gesture_robot.motion.bvh_write import write_bvh
from gesture_robot.motion.speech_events import speech_events
from gesture_robot.motion.synth_choices import CorpusOptions
from gesture_robot.motion.synth_gestures import STRUCTURES, GestureStyle, gesture_bvh
from gesture_robot.motion.synth_phases import SpeakerStyle
from gesture_robot.motion.synth_voice import choose_speakers, resolve_voice, synth_speech
from gesture_robot.motion.trinity_skeleton import DEFAULT_HEIGHT_CM, trinity_joints

log = logging.getLogger(__name__)

CORPUS_INFO_FILE = "corpus.json"
MANIFEST_FILE = "manifest.csv"


@dataclass
class TakeInfo:
    name: str
    seconds: float
    speaker: str
    texts: list[str]
    speech_intervals_s: list[list[float]]
    beat_times_s: list[float]
    augmentation: dict[str, object] = field(default_factory=dict)
    gesture_style: dict[str, object] = field(default_factory=dict)


@dataclass
class CorpusInfo:
    """What `write_corpus` wrote (also saved as corpus.json)."""

    seed: int
    voice: str  # the engines the takes' speakers are drawn from, '+'-joined
    fps: float
    sample_rate: int
    skeleton: str = "trinity46"
    units: str = "cm"
    up_axis: str = "Y"
    facing: str = "-Z"
    gestures: str = "units"
    speakers: list[str] = field(default_factory=list)
    augmentation: bool = True
    pause_sounds: bool = True
    takes: list[TakeInfo] = field(default_factory=list)


def _write_wav(path: Path, samples: np.ndarray, sample_rate: int) -> None:
    temporary = path.with_name(f".{path.name}.tmp")
    sf.write(temporary, samples, sample_rate, subtype="PCM_16", format="WAV")
    os.replace(temporary, path)


def write_take(
    folder: Path,
    name: str,
    seconds: float,
    rng: np.random.Generator,
    voice: str,
    fps: float,
    height_cm: float,
    gestures: str = "units",
    speakers: list[str] | None = None,
    augmentation: bool = True,
    pause_sounds: bool = True,
) -> tuple[TakeInfo, int]:
    """One WAV + BVH pair; returns its info and the audio sample rate. The motion follows the
    clean speech (before noise and reverberation), as a speaker's gestures follow their speech."""
    audio = synth_speech(seconds, rng, voice, speakers, augmentation, pause_sounds)
    events = speech_events(audio.clean if audio.clean is not None else audio.samples, audio.sample_rate)
    speaker_style = SpeakerStyle.draw(rng) if gestures == "units" else None
    bvh = gesture_bvh(
        trinity_joints(height_cm), events, fps, rng, GestureStyle(structure=gestures, speaker=speaker_style)
    )
    _write_wav(folder / f"{name}.wav", audio.samples, audio.sample_rate)
    write_bvh(folder / f"{name}.bvh", bvh)
    info = TakeInfo(
        name=name,
        seconds=seconds,
        speaker=audio.speaker,
        texts=audio.texts,
        speech_intervals_s=[[round(float(a), 3), round(float(b), 3)] for a, b in events.speech_intervals_s],
        beat_times_s=[round(float(t), 3) for t in events.beat_times_s],
        augmentation=audio.augmentation,
        gesture_style=asdict(speaker_style) if speaker_style else {},
    )
    return info, audio.sample_rate


def write_corpus(
    folder: str | Path, options: CorpusOptions | None = None, *, height_cm: float = DEFAULT_HEIGHT_CM, **settings: Any
) -> CorpusInfo:
    """Write the corpus into `folder` (created; same-named takes are replaced). See module doc.

    `options` (default: `CorpusOptions()`, the one home of the defaults), with `settings` (its
    fields by name: `takes=2, seed=3`) over it."""
    options = replace(options or CorpusOptions(), **settings)
    _check(options)
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(
            folder,
            None,
            f"cannot create the corpus folder ({exc.strerror or exc})",
            "give a folder path you may write to",
        ) from None
    resolved_voice = resolve_voice(options.voice)
    drawn_from = resolved_voice
    if resolved_voice != "synthetic":
        pool = choose_speakers(resolved_voice, options.speakers)  # a pattern that matches nothing fails before any work
        drawn_from = "+".join(dict.fromkeys(s.engine for s in pool))  # the engines --speakers leaves
    info = CorpusInfo(
        seed=options.seed,
        voice=drawn_from,
        fps=options.fps,
        sample_rate=0,
        gestures=options.gestures,
        speakers=list(options.speakers or []),
        augmentation=options.augmentation,
        pause_sounds=options.pause_sounds,
    )
    for index in tqdm(range(options.takes), desc="synth-corpus", unit="take", disable=not options.progress):
        take, info.sample_rate = write_take(
            folder,
            f"synth_{index:03d}",
            options.seconds,
            np.random.default_rng([options.seed, index]),
            resolved_voice,
            options.fps,
            height_cm,
            options.gestures,
            options.speakers,
            options.augmentation,
            options.pause_sounds,
        )
        info.takes.append(take)
    with (folder / MANIFEST_FILE).open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(["name", "audio", "bvh"])
        writer.writerows([t.name, f"{t.name}.wav", f"{t.name}.bvh"] for t in info.takes)
    (folder / CORPUS_INFO_FILE).write_text(json.dumps(asdict(info), indent=1), encoding="utf-8")
    return info


def _check(options: CorpusOptions) -> None:
    if options.takes < 1:
        raise ValueError(f"takes must be at least 1, got {options.takes}")
    if not (options.seconds >= 4.0):
        raise ValueError(f"seconds must be at least 4 (one phrase and its pauses), got {options.seconds}")
    if not (options.fps > 0):
        raise ValueError(f"fps must be positive, got {options.fps}")
    if options.gestures not in STRUCTURES:
        raise ValueError(f"gestures must be one of {', '.join(STRUCTURES)}, got {options.gestures!r}")
