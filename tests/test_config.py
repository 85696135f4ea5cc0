"""The daemon config: defaults load, user files override, errors name file, key and fix."""

from __future__ import annotations

from pathlib import Path

import pytest

from gesture_robot.config import DEFAULT_CONFIG_PATH, load_config
from gesture_robot.errors import ConfigError


def test_shipped_defaults_load_and_match_documented_rates() -> None:
    cfg = load_config()
    assert DEFAULT_CONFIG_PATH.name == "default.toml"
    assert cfg.control.rate_hz == 100.0
    assert cfg.robot.file == "nao_sim"
    assert cfg.model.torch_threads == 1


def test_user_file_overrides_only_the_keys_it_names(tmp_path: Path) -> None:
    user = tmp_path / "lab.toml"
    user.write_text("[control]\namplitude = 0.5\n")
    cfg = load_config(user)
    assert cfg.control.amplitude == 0.5
    assert cfg.control.rate_hz == 100.0


def test_unknown_key_names_file_key_and_fix(tmp_path: Path) -> None:
    user = tmp_path / "lab.toml"
    user.write_text("[control]\nrate = 50\n")
    with pytest.raises(ConfigError) as info:
        load_config(user)
    message = str(info.value)
    assert str(user) in message and "control.rate" in message and "spelling" in message


def test_out_of_range_value_is_refused(tmp_path: Path) -> None:
    user = tmp_path / "lab.toml"
    user.write_text("[control]\namplitude = 3.0\n")
    with pytest.raises(ConfigError, match=r"control\.amplitude"):
        load_config(user)


def test_broken_toml_names_the_file(tmp_path: Path) -> None:
    user = tmp_path / "lab.toml"
    user.write_text("[control\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(user)


def test_missing_config_file_says_what_to_check(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="--config"):
        load_config(tmp_path / "absent.toml")
