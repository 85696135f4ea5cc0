"""`gesture-robot run --seed N --temperature T`: the default model's sampler draws in the daemon
with the seed and temperature of the one config source (config/default.toml, --config, flags)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gesture_robot.config import load_config
from gesture_robot.runtime.recorder import load_record
from tests.test_daemon import espeak, run_cli


@pytest.fixture(scope="module")
def sentence(tmp_path_factory) -> Path:
    import soundfile

    folder = tmp_path_factory.mktemp("speech")
    samples = espeak("I move my hands to show how big it is.", folder / "raw.wav")
    path = folder / "sentence.wav"
    soundfile.write(path, samples, 16000)
    return path


def _run_flags(sentence: Path, out: Path, *flags: str) -> tuple[str, ...]:
    return ("--sim", "--no-viewer", "--input", str(sentence), "--fast", "--api-port", "0", "--record", str(out), *flags)


def _commanded(sentence: Path, out: Path, *flags: str) -> np.ndarray:
    """The daemon's commands for the sentence: the real command, a fresh interpreter."""
    done = run_cli(*_run_flags(sentence, out, *flags))
    assert done.returncode == 0, done.stderr[-3000:]
    return load_record(out)["commanded"]


def _commanded_here(sentence: Path, out: Path, *flags: str) -> np.ndarray:
    """The same through the command's main in this process (--fast: the whole pipeline in this
    thread on a virtual clock, no child process); a second run here draws after the first did."""
    from gesture_robot.cli import main

    assert main(["-q", *_run_flags(sentence, out, *flags)]) == 0
    return load_record(out)["commanded"]


def test_every_command_and_a_loaded_model_start_from_the_configs_seed_and_temperature():
    import argparse

    from gesture_robot.cli import build_parser
    from gesture_robot.cli.sampling_args import sampling_options
    from gesture_robot.model import load_model

    config = load_config().model
    parser = build_parser()
    for command in (["generate", "x.wav", "-o", "g.npz"], ["render", "x.wav", "-o", "r.mp4"], ["evaluate", "data/"]):
        args: argparse.Namespace = parser.parse_args(command)
        options = sampling_options(args)
        assert (options.seed, options.temperature) == (config.seed, config.temperature), command[0]
    sampling = load_model().sampling
    assert (sampling.seed, sampling.temperature) == (config.seed, config.temperature)


@pytest.mark.slow
def test_same_seed_same_poses_other_seed_other_poses(sentence, tmp_path):
    from gesture_robot.model import load_model

    assert load_model().has_sampler, "the default model samples its gestures"
    # The same seed twice in one process: any draw not from the seed would differ the second time.
    first = _commanded_here(sentence, tmp_path / "a.npz", "--seed", "7")
    again = _commanded_here(sentence, tmp_path / "b.npz", "--seed", "7")
    other = _commanded(sentence, tmp_path / "c.npz", "--seed", "8")
    assert np.array_equal(first, again)
    assert first.shape == other.shape and not np.allclose(first, other, atol=1e-4)


def test_temperature_out_of_range_is_a_one_line_error(sentence):
    done = run_cli("--sim", "--no-viewer", "--input", str(sentence), "--fast", "--temperature", "5")
    assert done.returncode == 2
    assert "--temperature" in done.stderr and "Traceback" not in done.stderr
