"""Daemon configuration: `config/default.toml`, overridden by a user file, then by the command
line, validated once.

The defaults are written only in `config/default.toml` (every field here is required, so the
file is always the base); ranges come from `gesture_robot.ranges`. The control rate is given in
Hz in the file and leaves this layer only as `control.control_period_s`, the one name every
stage below uses. Errors name the file (or the command-line flag), the key and the fix.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Mapping

from pydantic import BaseModel, ConfigDict, Field, StrictBool, ValidationError

from gesture_robot.errors import TYPE_FIXES, ConfigError
from gesture_robot.paths import default_config_path
from gesture_robot.ranges import AMPLITUDE_RANGE, CONTROL_RATE_RANGE_HZ, TEMPERATURE_RANGE, IdleMode
from gesture_robot.toml_file import read_toml

if TYPE_CHECKING:
    from gesture_robot.sampling_options import SamplingOptions


class _Section(BaseModel):
    # No key takes infinity or NaN: `silence_to_rest_seconds = inf` would never rest. Strict: a
    # value of the wrong type is refused, never coerced (`port = true` is not port 1, `rate_hz =
    # "100"` not 100 Hz); a whole number is a number of any kind.
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


class RobotSection(_Section):
    file: str


class AudioSection(_Section):
    source: str
    device: str
    block_seconds: float = Field(gt=0, le=0.5)
    vad_aggressiveness: int = Field(ge=0, le=3)
    silence_to_rest_seconds: float = Field(ge=0)


class ModelSection(_Section):
    path: str
    live_path: str
    torch_threads: int = Field(ge=1, le=64)
    seed: int
    temperature: float = Field(ge=TEMPERATURE_RANGE[0], le=TEMPERATURE_RANGE[1])

    @property
    def sampling(self) -> "SamplingOptions":
        """How a model with a sampler draws in the daemon (`PoseModel.with_sampling`)."""
        from gesture_robot.sampling_options import SamplingOptions

        return SamplingOptions(seed=self.seed, temperature=self.temperature)

    @property
    def live_model(self) -> str | None:
        """The live source's model: `live_path`, else `path` (None: the default model). A model with
        less lookahead (`train --future-frames 4`) trails live speech less; whatever knows the whole
        utterance (say, speak mode, render, generate) keeps `path`'s, which may look further ahead."""
        return self.live_path or self.path or None


class ControlSection(_Section):
    rate_hz: float = Field(ge=CONTROL_RATE_RANGE_HZ[0], le=CONTROL_RATE_RANGE_HZ[1])
    amplitude: float = Field(ge=AMPLITUDE_RANGE[0], le=AMPLITUDE_RANGE[1])
    idle: IdleMode
    stop_bus_wait_seconds: float = Field(ge=0, le=600)
    align_to_poses: StrictBool

    @property
    def control_period_s(self) -> float:
        """The control loop's period: the rate's one conversion; every stage below takes this."""
        return 1.0 / self.rate_hz


class WatchdogSection(_Section):
    model_stall_seconds: float = Field(gt=0)
    bus_stall_seconds: float = Field(gt=0)


class ApiSection(_Section):
    host: str
    port: int = Field(ge=0, le=65535)
    token: str
    speak_dirs: list[str]
    record_dir: str


class LoggingSection(_Section):
    level: Literal["debug", "info", "warning", "error"]
    stats_every_seconds: float = Field(ge=0)


class DaemonConfig(_Section):
    robot: RobotSection
    audio: AudioSection
    model: ModelSection
    control: ControlSection
    watchdog: WatchdogSection
    api: ApiSection
    logging: LoggingSection


DEFAULT_CONFIG_PATH = default_config_path()

_FIXES = {
    "extra_forbidden": "remove it or check its spelling (see config/default.toml for every key)",
    "missing": "add it",
    "literal_error": "use one of the values named (see config/default.toml)",
    **TYPE_FIXES,
}


def _read_toml(path: Path) -> dict[str, Any]:
    return read_toml(path, "config file", "check the path given to --config")


def _merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def validate_config(raw: dict[str, Any], path: Path | None, names: Mapping[str, str] | None = None) -> DaemonConfig:
    """Validate a parsed config dict; `path` is the file named in errors, `names` maps a dotted
    key to what the user wrote instead (a command-line flag) for errors about that key."""
    try:
        return DaemonConfig.model_validate(raw)
    except ValidationError as exc:
        first = exc.errors()[0]
        key = ".".join(str(part) for part in first["loc"])
        fix = _FIXES.get(first["type"], "fix the value (see config/default.toml)")
        if names and key in names:
            raise ConfigError(None, names[key], first["msg"], f"see {names[key]} in --help") from exc
        raise ConfigError(path, key, first["msg"], fix) from exc


def _nested(dotted: Mapping[str, Any]) -> dict[str, Any]:
    """{"control.amplitude": 0.5} -> {"control": {"amplitude": 0.5}}; None values are left out,
    a path (a caller's `Path`) is its text."""
    tree: dict[str, Any] = {}
    for key, value in dotted.items():
        if value is None:
            continue
        section, name = key.split(".")
        tree.setdefault(section, {})[name] = os.fspath(value) if isinstance(value, os.PathLike) else value
    return tree


def load_config(
    user_path: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    override_names: Mapping[str, str] | None = None,
) -> DaemonConfig:
    """config/default.toml, overridden key by key by `user_path` when given, then by `overrides`
    (dotted keys, e.g. {"control.amplitude": 0.5}; a None value keeps the file's). Errors about an
    override name `override_names[key]` (e.g. "--amplitude") when given."""
    raw = _read_toml(DEFAULT_CONFIG_PATH)
    cfg = validate_config(raw, DEFAULT_CONFIG_PATH)
    if user_path is not None:
        path = Path(user_path)
        cfg = validate_config(_merge(cfg.model_dump(), _read_toml(path)), path)
    if overrides:
        cfg = validate_config(
            _merge(cfg.model_dump(), _nested(overrides)), None, override_names or {key: key for key in overrides}
        )
    return cfg


@lru_cache(maxsize=1)
def default_sampling() -> "SamplingOptions":
    """How a sampling model draws when no command or config file names a seed or temperature:
    config/default.toml's [model] seed and temperature, the one home of those defaults (`generate`,
    `render`, `evaluate`, a model loaded in Python and the daemon all start from them)."""
    return load_config().model.sampling
