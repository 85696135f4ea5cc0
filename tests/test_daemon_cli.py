"""The `run` command's edges: one-line errors for bad configs, missing ports and wrong options,
--list-devices without a sound card, and a live --sim run without a display (headless, --stats)."""

from __future__ import annotations

import subprocess

import pytest
from cli_helpers import gesture_robot_command
from test_daemon import model_path, run_cli, speech_wav  # noqa: F401  (session fixtures)


def test_a_bad_config_key_exits_non_zero_with_one_line_naming_file_and_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[control]\nrate_hz = 5\n")
    done = run_cli("--sim", "--config", str(bad), "--input", "x.wav", timeout=60)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and "control.rate_hz" in lines[0]


def test_a_missing_serial_port_exits_non_zero_with_one_line(tmp_path, model_path, speech_wav):
    done = run_cli(
        "--port",
        str(tmp_path / "ttyUSB9"),
        "--robot",
        "nao_dynamixel",
        "--input",
        str(speech_wav[0]),
        "--model",
        str(model_path),
        "--api-port",
        "0",
        timeout=60,
    )
    assert done.returncode == 2
    lines = [line for line in done.stderr.strip().splitlines() if "error" in line]
    assert len(lines) == 1 and "ttyUSB9" in lines[0]


def test_fast_without_input_is_a_usage_error():
    done = run_cli("--sim", "--fast", timeout=30)
    assert done.returncode == 2 and "--fast needs --input" in done.stderr


def test_list_devices_answers_even_without_a_sound_card():
    done = run_cli("--list-devices", timeout=30)
    assert done.returncode == 0 and done.stdout.strip()


@pytest.mark.slow
def test_live_sim_without_a_display_runs_headless_says_so_and_prints_stats(tmp_path, model_path, speech_wav):
    env_display = {k: v for k, v in __import__("os").environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    done = subprocess.run(
        # Stats every 0.4 s of a 1.5 s run: three lines, the third 0.3 s before the stop (3 s at
        # every 1 s had its third due at the stop itself).
        gesture_robot_command(
            "-v", sim=True, input=speech_wav[0], model=model_path, duration=1.5, stats=0.4, api_port=0
        ),
        capture_output=True,
        text=True,
        timeout=90,
        env={**env_display, "MUJOCO_GL": "egl"},
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "running headless" in done.stderr
    stats = [line for line in done.stdout.splitlines() if line.startswith("stats: cycles")]
    assert len(stats) >= 3 and "jitter p50" in stats[-1] and "missed" in stats[-1]
