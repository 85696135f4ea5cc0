"""Each training default lives once: the options dataclasses; the command line and its help are built from them."""

from __future__ import annotations

from pathlib import Path

from gesture_robot.cli import build_parser
from gesture_robot.model.train_options import SamplerTrainOptions, TrainOptions
from gesture_robot.option_fields import options_from_arguments


def _parsed(*flags: str):
    return build_parser().parse_args(["train", "data/", "-o", "m.pt", *flags])


def test_no_flag_given_is_the_dataclasses_defaults() -> None:
    args = _parsed()
    assert options_from_arguments(TrainOptions, args) == TrainOptions(Path("data/"), Path("m.pt"))
    assert options_from_arguments(SamplerTrainOptions, args) == SamplerTrainOptions(Path("data/"), Path("m.pt"))


def test_a_flag_given_reaches_the_options_of_both_stages() -> None:
    args = _parsed("--patience", "3", "--no-augment", "--split", "2,1,1", "--mixtures", "2")
    options = options_from_arguments(TrainOptions, args)
    assert (options.patience, options.augment, options.split) == (3, False, (2.0, 1.0, 1.0))
    sampler = options_from_arguments(SamplerTrainOptions, args)
    assert (sampler.patience, sampler.components, sampler.split) == (3, 2, (2.0, 1.0, 1.0))
