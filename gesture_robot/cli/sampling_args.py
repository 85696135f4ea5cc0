"""The options every command that runs a model offline takes (sampling, inference threads): one definition."""

from __future__ import annotations

import argparse
from typing import Any

from gesture_robot.ranges import TEMPERATURE_RANGE, temperature_problem


def add_sampling_arguments(
    parser: argparse._ActionsContainer, seed_flag: str = "--seed", from_config: bool = False
) -> None:
    """--seed (or `seed_flag`) and --temperature, for models with a sampler (ignored by others).

    Both default to None, which means the config's ([model] seed, temperature in
    config/default.toml; `sampling_options` fills them in), so every command starts from the same
    values and building the parser reads no config (the CLI starts at once). `from_config`: the
    daemon's own config (config/default.toml, --config) supplies the value."""
    low, high = TEMPERATURE_RANGE
    where = "config [model]" if from_config else "config/default.toml [model]"
    parser.add_argument(
        seed_flag,
        dest="sampling_seed",
        type=int,
        default=None,
        metavar="N",
        help=f"for a model that samples its gestures: the seed of its draws (default "
        f"{where} seed: the same gestures every run; change it for others)",
    )
    parser.add_argument(
        "--temperature",
        type=float,
        default=None,
        metavar="T",
        help=f"for a model that samples: spread of its draws, 0 = the mean "
        f"(deterministic), 1 = as learned (default {where} temperature); "
        f"{low:g}..{high:g}",
    )


def add_threads_argument(parser: argparse._ActionsContainer) -> None:
    """--threads: None means the daemon's own (config [model] torch_threads), read when the
    command runs (`inference_threads`), so the default lives in config/default.toml only."""
    parser.add_argument(
        "--threads",
        type=int,
        metavar="N",
        help="threads for inference (numpy's BLAS, torch for a torch model; default: config [model] "
        "torch_threads, as the daemon uses)",
    )


def inference_threads(args: argparse.Namespace, config: Any = None) -> int:
    """--threads, else `config`'s (default: config/default.toml) [model] torch_threads; a
    ConfigError for a count below 1."""
    from gesture_robot.errors import ConfigError

    if args.threads is None:
        from gesture_robot.config import load_config

        return int((config or load_config()).model.torch_threads)
    if args.threads < 1:
        raise ConfigError(None, "--threads", f"{args.threads} is not a thread count", "give 1 or more")
    return int(args.threads)


def sampling_options(args: argparse.Namespace) -> Any:
    """The command's SamplingOptions (the config's where a flag is not given); a ConfigError for a
    temperature outside `TEMPERATURE_RANGE`."""
    from gesture_robot.config import default_sampling
    from gesture_robot.errors import ConfigError
    from gesture_robot.sampling_options import SamplingOptions

    defaults = default_sampling()
    seed = defaults.seed if args.sampling_seed is None else args.sampling_seed
    temperature = defaults.temperature if args.temperature is None else args.temperature
    problem = temperature_problem(temperature)
    if problem is not None:
        low, high = TEMPERATURE_RANGE
        raise ConfigError(None, "--temperature", problem, f"give {low:g} (the mean) to {high:g}")
    return SamplingOptions(seed=seed, temperature=temperature)


def apply_sampling(model: Any, args: argparse.Namespace) -> Any:
    """The model drawing with the command's --seed / --temperature (a model without a sampler unchanged)."""
    options = sampling_options(args)
    return model.with_sampling(options) if model.has_sampler else model
