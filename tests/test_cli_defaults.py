"""Each command's defaults live once, in its options dataclass: the parser gives none of its own
(`option_fields`), the options a command builds from no flags are the dataclass's defaults, and
--help shows those defaults. A default written again in a parser, or a help text that names
another value, fails here."""

from __future__ import annotations

import argparse
import inspect
from dataclasses import fields
from pathlib import Path
from typing import Any, Callable

import pytest

from gesture_robot.bench import BenchOptions
from gesture_robot.cli import bench as bench_command
from gesture_robot.cli import build_parser
from gesture_robot.cli import evaluate as evaluate_command
from gesture_robot.cli import render as render_command
from gesture_robot.cli import synth_corpus as corpus_command
from gesture_robot.model.evaluate_options import EvaluationOptions
from gesture_robot.model.train_options import SamplerTrainOptions, TrainOptions
from gesture_robot.motion.synth_choices import CorpusOptions
from gesture_robot.option_fields import default_of, options_from_arguments, shown_default
from gesture_robot.video.render_options import RenderOptions

#: (subcommand, its required arguments, the options type, how the command builds its options).
COMMANDS: tuple[tuple[str, tuple[str, ...], type, Callable[[argparse.Namespace], Any]], ...] = (
    ("train", ("data/", "-o", "m.pt"), TrainOptions, lambda args: options_from_arguments(TrainOptions, args)),
    (
        "train",
        ("data/", "-o", "m.pt"),
        SamplerTrainOptions,
        lambda args: options_from_arguments(SamplerTrainOptions, args),
    ),
    ("render", ("speech.wav", "-o", "robot.mp4"), RenderOptions, render_command.render_options),
    ("synth-corpus", ("corpus/",), CorpusOptions, corpus_command.corpus_options),
    ("bench", (), BenchOptions, bench_command.bench_options),
    ("evaluate", ("corpus/",), EvaluationOptions, evaluate_command.evaluation_options),
)
#: Fields set by a flag the command writes itself (an append list, a list of names), not by `option`.
HAND_WRITTEN = ("only", "subset")
IDS = [f"{command}-{options_type.__name__}" for command, _, options_type, _ in COMMANDS]


def _subparser(command: str) -> argparse.ArgumentParser:
    return build_parser()._subparsers._group_actions[0].choices[command]  # type: ignore[union-attr]


def _option_fields(options_type: type) -> list[Any]:
    return [item for item in fields(options_type) if item.metadata.get("cli", False)]


@pytest.mark.parametrize(("command", "required", "options_type", "build"), COMMANDS, ids=IDS)
def test_no_flag_given_builds_the_dataclasses_defaults(
    command: str, required: tuple[str, ...], options_type: type, build: Callable[[argparse.Namespace], Any]
) -> None:
    args = build_parser().parse_args([command, *required])
    options = build(args)
    for item in fields(options_type):
        if item.metadata or item.name in HAND_WRITTEN:
            assert getattr(options, item.name) == default_of(options_type, item.name), item.name


@pytest.mark.parametrize(("command", "required", "options_type", "build"), COMMANDS, ids=IDS)
def test_the_parser_gives_no_default_and_the_help_shows_the_dataclasses(
    command: str, required: tuple[str, ...], options_type: type, build: Callable[[argparse.Namespace], Any]
) -> None:
    by_dest = {action.dest: action for action in _subparser(command)._actions}
    assert _option_fields(options_type), options_type
    for item in _option_fields(options_type):
        action = by_dest[item.name]
        assert action.default is None, item.name  # the dataclass decides, not the parser
        if "{default}" in item.metadata["help"]:
            assert shown_default(item.default) in (action.help or ""), (item.name, action.help)


def test_render_size_help_and_camera_choices_are_the_options_and_the_models() -> None:
    from gesture_robot.sim.world import CAMERAS

    by_dest = {action.dest: action for action in _subparser("render")._actions}
    assert by_dest["size"].default is None
    width, height = default_of(RenderOptions, "width"), default_of(RenderOptions, "height")
    assert f"(default {width}x{height})" in (by_dest["size"].help or "")
    assert by_dest["camera"].choices == CAMERAS  # the views the simulated robot's model has


def test_a_flag_given_reaches_the_options() -> None:
    args = build_parser().parse_args(
        ["-q", "render", "a.wav", "-o", "a.mp4", "--fps", "30", "--size", "320x240", "--no-labels", "--skeleton"]
    )
    options = render_command.render_options(args)
    assert (options.fps, options.width, options.height, options.labels, options.skeleton) == (30, 320, 240, False, True)
    args = build_parser().parse_args(
        ["-q", "synth-corpus", "c/", "--takes", "2", "--no-augment", "--no-pause-sounds", "--speakers", "a:*, ,!b:*"]
    )
    corpus = corpus_command.corpus_options(args)
    assert (corpus.takes, corpus.augmentation, corpus.pause_sounds, corpus.speakers) == (
        2,
        False,
        False,
        ["a:*", "!b:*"],
    )
    assert not corpus.progress  # -q
    args = build_parser().parse_args(["bench", "--robot", "nao_dynamixel", "--only", "bus", "--reference", "ref/"])
    bench = bench_command.bench_options(args)
    assert (bench.robot, bench.only, bench.reference) == ("nao_dynamixel", ["bus", "reference"], Path("ref/"))
    args = build_parser().parse_args(["evaluate", "c/", "--joints", "paper64", "-s", "RightHand", "--no-gestures"])
    evaluation = evaluate_command.evaluation_options(args)
    assert (evaluation.joint_set, evaluation.subset, evaluation.gesture_statistics) == (
        "paper64",
        ("RightHand",),
        False,
    )


def test_the_daemon_run_with_no_flags_is_daemon_options_defaults() -> None:
    """`run` keeps its tunables in the config; what only its command line says (`--no-viewer`,
    `--fast`, ...) must leave DaemonOptions' defaults when no flag is given."""
    from gesture_robot.cli.run import _options
    from gesture_robot.runtime.daemon_options import DaemonOptions

    options = _options(build_parser().parse_args(["run"]))
    for item in fields(DaemonOptions):
        if item.name not in ("config", "log_level"):
            assert getattr(options, item.name) == default_of(DaemonOptions, item.name), item.name


def test_emulate_with_no_flags_is_the_emulators_defaults() -> None:
    from gesture_robot.sim.emulator import ServoEmulator

    args = build_parser().parse_args(["emulate"])
    assert (not args.no_wire_timing) == inspect.signature(ServoEmulator).parameters["wire_timing"].default


@pytest.mark.parametrize("command", ["generate", "render"])
def test_inference_threads_default_to_the_daemons(command: str) -> None:
    """--threads not given: the config's [model] torch_threads, the daemon's own (no second 1 in a parser)."""
    from gesture_robot.cli.sampling_args import inference_threads
    from gesture_robot.config import load_config
    from gesture_robot.errors import ConfigError

    out = "o.npz" if command == "generate" else "o.mp4"
    parse = build_parser().parse_args
    assert inference_threads(parse([command, "a.wav", "-o", out])) == load_config().model.torch_threads
    assert inference_threads(parse([command, "a.wav", "-o", out, "--threads", "3"])) == 3
    with pytest.raises(ConfigError, match="--threads"):
        inference_threads(parse([command, "a.wav", "-o", out, "--threads", "0"]))
