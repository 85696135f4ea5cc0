"""Real audio capture: espeak-ng speech played into a PulseAudio null sink, recorded by the daemon
through PortAudio's ALSA "pulse" device, driving the MuJoCo robot; and the microphone going away.

The sound server is the one `.ci/run` starts (tools/pulse-null-sink.sh); where none runs, this
module starts its own with the same script, and skips with the reason where that fails too.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from test_daemon import SENTENCE, assert_limits_held, load_record, model_path  # noqa: F401

from gesture_robot.description import load_robot

SCRIPT = Path(__file__).resolve().parents[1] / "tools" / "pulse-null-sink.sh"


def _pactl_ok(env: dict[str, str]) -> bool:
    try:
        done = subprocess.run(["pactl", "list", "short", "sinks"], env=env, capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0 and "vsink" in done.stdout


def start_private_server(state_file: Path) -> dict[str, str]:
    """A PulseAudio null sink of our own (tools/pulse-null-sink.sh); its environment, or skip."""
    if shutil.which("pulseaudio") is None or shutil.which("paplay") is None:
        pytest.skip("PulseAudio not installed (apt-get install pulseaudio pulseaudio-utils)")
    env = {**os.environ, "GESTURE_ROBOT_PULSE_STATE": str(state_file)}
    done = subprocess.run(["bash", str(SCRIPT), "start"], env=env, capture_output=True, text=True, timeout=30)
    if done.returncode != 0:
        pytest.skip(f"no PulseAudio server could start here: {done.stderr.strip()[-300:]}")
    for part in done.stdout.replace("export ", "").split():
        key, value = part.split("=", 1)
        env[key] = value.strip("'")
    return env


def stop_private_server(env: dict[str, str]) -> None:
    subprocess.run(["bash", str(SCRIPT), "stop"], env=env, capture_output=True, timeout=30)


def skip_unless_pulse_output_here() -> None:
    """Skip where this process's PortAudio lists no 'pulse' output: it enumerates devices once, when
    first loaded, so a null sink a fixture started later is not there for playing in-process."""
    from gesture_robot.audio.devices import format_device_list

    if "pulse" not in format_device_list("output"):
        pytest.skip("PortAudio in this process has no 'pulse' device (the server started after it loaded)")


@pytest.fixture(scope="module")
def pulse_env(tmp_path_factory):
    if _pactl_ok(dict(os.environ)):
        yield dict(os.environ)  # .ci/run's server
        return
    env = start_private_server(tmp_path_factory.mktemp("pulse") / "state")
    yield env
    stop_private_server(env)


@pytest.fixture(scope="module")
def spoken_wav(tmp_path_factory) -> Path:
    if shutil.which("espeak-ng") is None:
        pytest.skip("espeak-ng not installed")
    path = tmp_path_factory.mktemp("live") / "spoken.wav"
    subprocess.run(["espeak-ng", "-w", str(path), SENTENCE], check=True, capture_output=True)
    return path


class Daemon:
    """`gesture-robot --sim --device pulse ...` as a subprocess, its stderr collected line by line."""

    def __init__(self, env: dict[str, str], *args: str):
        self.lines: list[str] = []
        self.process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "gesture_robot",
                "-v",
                "--sim",
                "--device",
                "pulse",
                "--api-port",
                "0",
                "--no-viewer",
                *args,
            ],
            env={**env, "MUJOCO_GL": "egl"},
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line.rstrip())

    def wait_for_line(self, text: str, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if any(text in line for line in self.lines):
                return True
            if self.process.poll() is not None:
                time.sleep(0.2)
                return any(text in line for line in self.lines)
            time.sleep(0.05)
        return False

    def wait_for_line_after(self, seen: int, text: str, timeout_s: float, starting: str = "") -> bool:
        """Whether a line past the first `seen` (one that starts with `starting`) holds `text`
        within `timeout_s`."""

        def found() -> bool:
            return any(text in line for line in self.lines[seen:] if line.startswith(starting))

        end = time.monotonic() + timeout_s
        while time.monotonic() < end and self.process.poll() is None:
            if found():
                return True
            time.sleep(0.05)
        return found()

    def stop(self, timeout_s: float) -> int:
        """SIGTERM (a clean stop: rest, torque off, the record written), then its exit status."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        return self.finish(timeout_s)

    def finish(self, timeout_s: float) -> int:
        try:
            return self.process.wait(timeout=timeout_s)
        finally:
            if self.process.poll() is None:
                self.process.kill()
            self._reader.join(timeout=5)


@pytest.fixture(scope="module")
def live_record(pulse_env, spoken_wav, model_path, tmp_path_factory):  # noqa: F811
    record = tmp_path_factory.mktemp("live") / "live.npz"
    # --duration is only a cap: the run stops once the daemon says it hears silence after the
    # speech (its stats line, every second), not at a time guessed to be after it.
    daemon = Daemon(pulse_env, "--model", str(model_path), "--record", str(record), "--duration", "60", "--stats", "1")
    assert daemon.wait_for_line("running: microphone 'pulse'", 60), "\n".join(daemon.lines[-30:])
    time.sleep(1.5)  # silence first: the robot must rest
    subprocess.run(["paplay", "--device=vsink", str(spoken_wav)], env=pulse_env, check=True, timeout=30)
    played = len(daemon.lines)
    assert daemon.wait_for_line_after(played, "silence", 30, starting="stats:"), "\n".join(daemon.lines[-30:])
    time.sleep(1.0)  # a second of that silence in the record, the hands on their way to rest
    status = daemon.stop(40)
    return status, load_record(record), daemon.lines


@pytest.mark.slow
def test_speech_heard_through_portaudio_makes_the_robot_gesture_and_silence_rest(live_record):
    status, record, lines = live_record
    assert status == 0, "\n".join(lines[-30:])
    speaking, q = record["speaking"], record["commanded"]
    rest = load_robot("nao_sim").rest_pose
    assert speaking.any(), "speech played into the sink was never detected"
    assert not speaking[:150].any() and np.abs(q[:150] - rest).max() < 0.01  # the first 1.5 s: silence, rest
    on = np.flatnonzero(speaking)
    gesturing = q[on[0] + 50 : on[-1]]
    assert np.ptp(gesturing, axis=0).max() > 0.1, "arms did not move while speech was heard"
    assert np.abs(q[-1] - rest).max() < 0.01


@pytest.mark.slow
def test_live_capture_holds_every_limit(live_record):
    assert_limits_held(live_record[1])


@pytest.mark.slow
def test_live_run_reports_its_latency_in_the_stats_line(live_record):
    # The figure itself is measured by `gesture-robot bench` (area runtime), not asserted here.
    _, _, lines = live_record
    stats = [line for line in lines if line.startswith("stats:") and "pose latency p50" in line]
    assert stats, "no --stats line printed"
    after = stats[-1].split("pose latency p50")[1]
    p50_ms, p99_ms = float(after.split()[0]), float(after.split("p99")[1].split()[0])
    assert 0.0 <= p50_ms <= p99_ms, stats[-1]


@pytest.mark.slow
def test_microphone_gone_mid_run_rests_logs_and_exits_cleanly(model_path, tmp_path):  # noqa: F811
    env = start_private_server(tmp_path / "state")  # our own server, so taking it away harms no one
    try:
        record = tmp_path / "gone.npz"
        daemon = Daemon(env, "--model", str(model_path), "--record", str(record), "--duration", "60")
        assert daemon.wait_for_line("running: microphone 'pulse'", 60), "\n".join(daemon.lines[-30:])
        time.sleep(1.0)
    finally:
        stop_private_server(env)  # the "microphone" is unplugged
    assert daemon.wait_for_line("microphone 'pulse' lost", 10), "\n".join(daemon.lines[-30:])
    assert daemon.wait_for_line("resting: microphone lost", 10), "\n".join(daemon.lines[-30:])
    time.sleep(0.5)  # resting, as it would go on until stopped
    status = daemon.stop(30)
    assert status == 0, "\n".join(daemon.lines[-30:])
    assert any("resting: microphone lost" in line for line in daemon.lines)
    assert any("torque off, bus closed" in line for line in daemon.lines)
    data = load_record(record)
    assert np.abs(data["commanded"][-1] - load_robot("nao_sim").rest_pose).max() < 0.01
