"""Training runs the tests share: `gesture-robot train`'s command line built from keyword options.

Each test trains a model of its own size (the figures it asserts were measured on that size), so
what is shared is how options become the command (`cli_helpers.cli_flags`: `past_frames=3` is
`--past-frames 3`, `progress=False` is `--no-progress`) and the in-process training of a small model.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cli_helpers import cli_flags

from gesture_robot.cli import main


def train_args(corpus: Path, output: Path, **options: object) -> list[str]:
    """`train CORPUS -o OUTPUT FLAGS...`: what follows the program (and its global options)."""
    return ["train", str(corpus), "-o", str(output), *cli_flags(**options)]


def run_train(corpus: Path, output: Path, **options: object) -> int:
    """`gesture-robot -q train ...` in this process; its exit status."""
    return main(["-q", *train_args(corpus, output, **options)])


def train_small_mfcc_model(corpus: Path, output: Path, **sizes: Any) -> None:
    """`train()` in this process: the mfcc recipe, 3 past and 2 future frames, batches of 128
    windows, one thread, quiet; `sizes` (widths, epochs, split) are the test's own."""
    from gesture_robot.model.train import train
    from gesture_robot.model.train_options import TrainOptions

    options = dict(recipe="mfcc", past_frames=3, future_frames=2, speech_batch=128, threads=1, progress=False)
    train(TrainOptions(dataset=corpus, output=output, **options, **sizes))
