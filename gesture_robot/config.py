"""Daemon configuration: `config/default.toml`, overridden by a user file, validated.

Errors name the file, the key and the fix (`ConfigError`).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from gesture_robot.errors import ConfigError
from gesture_robot.paths import config_dir


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid")


class RobotSection(_Section):
    file: str = "nao_sim"


class AudioSection(_Section):
    source: str = "mic"
    device: str = ""
    block_seconds: float = Field(default=0.01, gt=0, le=0.5)
    vad_aggressiveness: int = Field(default=2, ge=0, le=3)
    silence_to_rest_seconds: float = Field(default=0.6, ge=0)


class ModelSection(_Section):
    path: str = ""
    torch_threads: int = Field(default=1, ge=1, le=64)


class ControlSection(_Section):
    rate_hz: float = Field(default=100.0, ge=20, le=1000)
    amplitude: float = Field(default=1.0, ge=0, le=1.5)
    idle: Literal["rest", "breathe"] = "rest"


class WatchdogSection(_Section):
    model_stall_seconds: float = Field(default=0.2, gt=0)
    bus_stall_seconds: float = Field(default=0.5, gt=0)


class ApiSection(_Section):
    host: str = "127.0.0.1"
    port: int = Field(default=8765, ge=0, le=65535)


class LoggingSection(_Section):
    level: Literal["debug", "info", "warning", "error"] = "info"
    stats_every_seconds: float = Field(default=0, ge=0)


class DaemonConfig(_Section):
    robot: RobotSection = RobotSection()
    audio: AudioSection = AudioSection()
    model: ModelSection = ModelSection()
    control: ControlSection = ControlSection()
    watchdog: WatchdogSection = WatchdogSection()
    api: ApiSection = ApiSection()
    logging: LoggingSection = LoggingSection()


DEFAULT_CONFIG_PATH = config_dir() / "default.toml"

_FIXES = {
    "extra_forbidden": "remove it or check its spelling (see config/default.toml for every key)",
    "missing": "add it",
}


def _read_toml(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise ConfigError(path, None, "config file not found", "check the path given to --config")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, None, f"not valid TOML ({exc})", "fix the syntax at that line") from exc


def _merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def validate_config(raw: dict[str, Any], path: Path) -> DaemonConfig:
    """Validate a parsed config dict; `path` is the file named in errors."""
    try:
        return DaemonConfig.model_validate(raw)
    except ValidationError as exc:
        first = exc.errors()[0]
        key = ".".join(str(part) for part in first["loc"])
        fix = _FIXES.get(first["type"], "fix the value (see config/default.toml)")
        raise ConfigError(path, key, first["msg"], fix) from exc


def load_config(user_path: str | Path | None = None) -> DaemonConfig:
    """The defaults, overridden key by key by `user_path` when given."""
    raw = _read_toml(DEFAULT_CONFIG_PATH) if DEFAULT_CONFIG_PATH.exists() else {}
    cfg = validate_config(raw, DEFAULT_CONFIG_PATH)
    if user_path is None:
        return cfg
    path = Path(user_path)
    user_raw = _read_toml(path)
    return validate_config(_merge(cfg.model_dump(), user_raw), path)
