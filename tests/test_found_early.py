"""Bad settings are found before the bus opens, with one line naming the key and the fix; values
of the wrong type are refused, never coerced; hostile files give one line, never a traceback
(issue 19.6: "found late or coerced", "tracebacks and 500s")."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
import soundfile
from config_helpers import refused_in_one_line
from test_one_line_errors import voice

from gesture_robot.audio.loading import AudioReader
from gesture_robot.cli import main
from gesture_robot.config import load_config
from gesture_robot.description import load_robot
from gesture_robot.errors import AudioError, ConfigError
from gesture_robot.paths import robots_dir
from gesture_robot.runtime.preflight import check_rate_served, cycle_wire_s

NO_PORT = "/dev/gesture-robot-no-such-port"


@pytest.mark.parametrize(
    "text, key, fix",
    [
        ('[control]\nrate_hz = "100"\n', "control.rate_hz", "without quotes"),
        ("[control]\namplitude = true\n", "control.amplitude", "without quotes"),
        ("[api]\nport = true\n", "api.port", "whole number"),
        ("[model]\nseed = 1.5\n", "model.seed", "whole number"),
        ("[api]\nhost = 127\n", "api.host", "in quotes"),
    ],
)
def test_a_config_value_of_the_wrong_type_is_refused_not_coerced(tmp_path, text, key, fix):
    error = refused_in_one_line(load_config, tmp_path / "config.toml", text)
    assert error.key == key and fix in str(error)


def test_a_robot_limit_of_the_wrong_type_is_refused_not_coerced(tmp_path):
    text = (robots_dir() / "nao_dynamixel.toml").read_text()
    path = tmp_path / "robot.toml"
    path.write_text(text.replace("acc_max_rad_s2 = 20.0", "acc_max_rad_s2 = true", 1))
    with pytest.raises(ConfigError) as error:
        load_robot(str(path))
    assert error.value.key.endswith(".acc_max_rad_s2") and "without quotes" in str(error.value)


@pytest.mark.parametrize("nesting", ["x = " + "[" * 3000 + "]" * 3000, "y = " + "{a = " * 3000 + "1" + "}" * 3000])
def test_a_deeply_nested_robot_file_is_one_line_not_a_recursion_error(tmp_path, nesting):
    path = tmp_path / "deep.toml"
    path.write_text(nesting + "\n" + (robots_dir() / "nao_sim.toml").read_text())
    with pytest.raises(ConfigError, match="nests arrays or inline tables too deeply"):
        load_robot(str(path))


def test_a_5000_digit_amplitude_is_one_line(tmp_path):
    path = tmp_path / "config.toml"
    path.write_text("[control]\namplitude = 1" + "0" * 5000 + "\n")
    with pytest.raises(ConfigError, match="number that cannot be read"):
        load_config(path)


def _zero_channel_wav(path: Path) -> Path:
    header = struct.pack("<4sI4s4sIHHIIHH4sI", b"RIFF", 36, b"WAVE", b"fmt ", 16, 1, 0, 16000, 0, 0, 16, b"data", 0)
    path.write_bytes(header)
    return path


def test_audio_that_cannot_be_named_or_has_no_channel_is_one_line(tmp_path):
    soundfile.write(tmp_path / "voice.wav", voice(0.5), 16000)
    cases = {
        "a 5000-character name": tmp_path / ("a" * 5000 + ".wav"),
        "a lone surrogate": tmp_path / "\ud800.wav",
        "0 channels": _zero_channel_wav(tmp_path / "zero.wav"),
    }
    for case, path in cases.items():
        with pytest.raises(AudioError) as error:
            AudioReader(path)
        message = str(error.value)
        assert "\n" not in message and len(message) < 400, (case, message)
    assert "0 audio channels" in message


def test_the_rate_a_bus_cannot_serve_is_refused_and_the_default_is_served():
    robot = load_robot("nao_dynamixel")
    wire_s = cycle_wire_s(robot, robot.bus.baud)
    assert 1e-3 < wire_s < load_config().control.control_period_s  # 1000 Hz cannot be served, 100 Hz can
    check_rate_served(robot, load_config().control.control_period_s)
    with pytest.raises(ConfigError) as error:
        check_rate_served(robot, 1e-3)
    assert error.value.key == "control.rate_hz" and f"at most {int(1 / wire_s)}" in str(error.value)
    check_rate_served(load_robot("nao_sim"), 1e-3)  # no wire: the simulator serves any rate


def _one_line_error(capsys: pytest.CaptureFixture[str], *args: str) -> str:
    """The command line run in this process (the same `main` as the command; no interpreter to
    start): exit status 2 and one line on stderr, which it returns."""
    assert main(list(args)) == 2
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1 and err.startswith("gesture-robot: error: "), err
    return err


@pytest.mark.parametrize(
    "config, words",
    [
        ("[control]\nrate_hz = 1000\n", ("control.rate_hz", "1000 Hz")),
        ('[api]\nhost = "0.0.0.0"\ntoken = ""\n', ("api.token",)),
        ('[api]\nhost = "192.0.2.1"\ntoken = "long-random-token"\n', ("cannot listen on 192.0.2.1",)),
    ],
)
def test_the_daemon_refuses_a_bad_rate_or_api_before_it_opens_the_bus(tmp_path, capsys, config, words):
    """The port does not exist: an error about the rate or the API (not the port) is found first."""
    path = tmp_path / "config.toml"
    path.write_text(config)
    soundfile.write(tmp_path / "voice.wav", voice(0.5), 16000)
    line = _one_line_error(
        capsys,
        "--port",
        NO_PORT,
        "--robot",
        "nao_dynamixel",
        "--config",
        str(path),
        "--input",
        str(tmp_path / "voice.wav"),
    )
    assert all(word in line for word in words) and NO_PORT not in line, line


@pytest.mark.parametrize("duration", ["nan", "inf", "-1"])
def test_a_duration_that_is_not_a_number_of_seconds_is_one_line(tmp_path, capsys, duration):
    soundfile.write(tmp_path / "voice.wav", voice(0.5), 16000)
    line = _one_line_error(capsys, "--sim", "--fast", "--input", str(tmp_path / "voice.wav"), "--duration", duration)
    assert "--duration" in line, line
