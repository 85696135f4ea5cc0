"""`gesture-robot synth-corpus DIR`: write a small speech + motion corpus to train and test on."""

from __future__ import annotations

import argparse
from pathlib import Path

from gesture_robot.errors import ConfigError
from gesture_robot.motion.synth_choices import CorpusOptions
from gesture_robot.option_fields import add_option_arguments, options_from_arguments

DESCRIPTION = """\
Write a small corpus of real files (WAV + BVH) where the motion follows the speech with the
structure of human gesture (--gestures units, the default): gesture units spanning phrases, each
gesture with preparation, stroke, hold and retraction; strokes ending on stressed syllables;
right, left or both hands; centre or periphery of gesture space, low to high; beats, open-palm
presentations, sweeps and points; amplitude following loudness; rest in pauses; one speaker
style per take (handedness, shapes, size, tempo). --gestures beats gives the first corpus (beats
on both arms). Rules and sources: gesture_robot/motion/synth_phases.py.

Speech: random English phrases with pauses, each take spoken by one speaker drawn from every
installed text-to-speech engine (espeak-ng's accents and variants, flite's and festival's
voices; --speakers narrows the pool), else a synthetic voice (a harmonic source shaped into
syllables); with room noise, reverberation and level augmentation (--no-augment: clean speech).
The BVH files use the 46-joint Trinity skeleton
of the published IVA'19 model (cm, Y up, facing -Z), so models trained on the corpus retarget like
the published one. The same seed always gives the same corpus.

DIR receives synth_NNN.wav + synth_NNN.bvh per take, manifest.csv (name,audio,bvh) and corpus.json
(speaker, augmentation, speech intervals and beat times per take)."""

EPILOG = """\
examples:
  gesture-robot synth-corpus corpus/                    12 takes of 30 s (6 min of data)
  gesture-robot synth-corpus corpus/ --takes 2 --seconds 8   a tiny corpus for a quick test
  gesture-robot synth-corpus corpus/ --voice synthetic --seed 3   no TTS engine, another draw
  gesture-robot synth-corpus train/ --speakers '!flite:slt,!festival:*'   hold voices out for testing
  gesture-robot synth-corpus test/ --speakers 'flite:slt,festival:*' --seed 7   only those voices
  gesture-robot train corpus/ ...                       then train on it
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """DIR and the options of `CorpusOptions` (`motion/synth_choices.py`, the one home of their
    defaults and help)."""
    p.add_argument("dir", type=Path, metavar="DIR", help="output folder (created; same-named takes are replaced)")
    add_option_arguments(p, CorpusOptions)


def corpus_options(args: argparse.Namespace) -> CorpusOptions:
    """The corpus the command line asks for (CorpusOptions' defaults where a flag is not given);
    one line naming the flag for a value out of range."""
    options: CorpusOptions = options_from_arguments(CorpusOptions, args, progress=not args.quiet)
    if options.takes < 1:
        raise ConfigError(None, "--takes", f"must be at least 1, got {options.takes}")
    if not options.seconds >= 4.0:
        raise ConfigError(None, "--seconds", f"must be at least 4 (one phrase and its pauses), got {options.seconds}")
    if not options.fps > 0:
        raise ConfigError(None, "--fps", f"must be positive, got {options.fps}")
    return options


def run(args: argparse.Namespace) -> int:
    from gesture_robot.motion.synth_corpus import write_corpus

    info = write_corpus(args.dir, corpus_options(args))
    total_s = sum(t.seconds for t in info.takes)
    beats = sum(len(t.beat_times_s) for t in info.takes)
    print(f"wrote {len(info.takes)} takes ({total_s:.0f} s, {beats} beats, voice {info.voice}) to {args.dir}")
    return 0
