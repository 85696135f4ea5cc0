"""Bad input gets one line naming the file or key and the fix (exit 2), never a traceback or a
silent empty result: each case of bad input a user met, reproduced with a small real file."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import soundfile
from e2e_helpers import reaped

from gesture_robot.config import load_config
from gesture_robot.description import load_robot
from gesture_robot.errors import AudioError, CheckpointError, ConfigError
from gesture_robot.model.checkpoint import read_checkpoint, write_checkpoint
from gesture_robot.paths import resolve_model, robots_dir

NON_UTF8_NAME = os.fsdecode(b"voice_\xff\xfe.wav")


def gesture_robot(*args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gesture_robot", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )


def assert_one_line_error(done: subprocess.CompletedProcess, *words: str) -> str:
    assert done.returncode == 2, done.stderr[-2000:]
    assert "Traceback" not in done.stderr, done.stderr[-2000:]
    line = done.stderr.strip().splitlines()[-1]
    assert line.startswith("gesture-robot: error: "), line
    for word in words:
        assert word in line, line
    return line


def in_process_one_line_error(
    cwd: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], *args: str
) -> str:
    """The command's own `main` run in this process from `cwd` (no interpreter to start, for a
    refusal that comes before any thread or child process): exit status 2 and one line on stderr,
    which it returns."""
    from gesture_robot.cli import main

    monkeypatch.chdir(cwd)
    assert main(list(args)) == 2
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1 and err.startswith("gesture-robot: error: "), err
    return err


def voice(seconds: float, rate: int = 16000) -> np.ndarray:
    t = np.arange(int(seconds * rate)) / rate
    return (0.3 * np.sin(2 * np.pi * 160 * t) * (0.6 + 0.4 * np.sin(2 * np.pi * 3 * t))).astype(np.float32)


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("bad_input")
    soundfile.write(folder / "voice.wav", voice(1.0), 16000)
    os.rename(folder / "voice.wav", folder / NON_UTF8_NAME)
    soundfile.write(folder / "short.wav", voice(0.006), 16000)  # 6 ms: under one 50 ms frame
    soundfile.write(folder / "one_hz.wav", np.zeros(30, np.float32), 1)
    (folder / "a_folder.toml").mkdir()
    (folder / "latin1.toml").write_bytes(b"[audio]\nsource = \"caf\xe9.wav\"\n")
    (folder / "inf.toml").write_text("[audio]\nsilence_to_rest_seconds = inf\n")
    robot_text = (robots_dir() / "nao_dynamixel.toml").read_text()
    (folder / "acc.toml").write_text(robot_text.replace("acc_max_rad_s2 = 20.0", "acc_max_rad_s2 = 1e300", 1))
    (folder / "jerk.toml").write_text(robot_text.replace("jerk_max_rad_s3 = 400.0", "jerk_max_rad_s3 = 1e300", 1))
    (folder / "v3.toml").write_text(robot_text.replace("protocol_version = 2.0", "protocol_version = 3.0"))
    (folder / "robot_latin1.toml").write_bytes(robot_text.encode() + b"# \xff\n")
    return folder


# --------------------------------------------------------------------------- audio --
def test_generate_reads_a_file_whose_name_is_not_utf8(files, monkeypatch):
    """In this process: generate starts no thread or child process."""
    from gesture_robot.cli import main

    monkeypatch.chdir(files)
    assert main(["generate", NON_UTF8_NAME, "-o", "out.npz"]) == 0
    with np.load(files / "out.npz") as data:
        assert data["positions"].shape[0] >= 19  # 1 s at 20 fps, less the framing edge


@pytest.mark.slow
def test_render_reads_a_file_whose_name_is_not_utf8(files):
    done = gesture_robot("render", NON_UTF8_NAME, "-o", "out.mp4", "--size", "160x120", cwd=files)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (files / "out.mp4").stat().st_size > 0


def test_the_daemon_reads_an_input_file_whose_name_is_not_utf8(files):
    done = gesture_robot(
        "--sim", "--input", NON_UTF8_NAME, "--fast", "--record", "run.npz", "--api-port", "0", "--no-viewer", cwd=files
    )
    assert done.returncode == 0, done.stderr[-2000:]
    with np.load(files / "run.npz") as data:
        assert data["commanded"].shape[0] >= 1.0 / load_config().control.control_period_s  # 1 s of speech, and more


def test_audio_shorter_than_one_frame_is_an_error_naming_the_file(files, monkeypatch, capsys):
    line = in_process_one_line_error(files, monkeypatch, capsys, "generate", "short.wav", "-o", "short.npz")
    assert "short.wav" in line and "shorter than one gesture frame" in line, line
    assert not (files / "short.npz").exists()


def test_render_refuses_audio_shorter_than_one_frame_naming_the_file(files):
    done = gesture_robot("render", "short.wav", "-o", "short.mp4", cwd=files)
    assert_one_line_error(done, "short.wav", "shorter than one gesture frame")
    assert not (files / "short.mp4").exists()


@pytest.mark.parametrize(
    "command",
    [("generate", "one_hz.wav", "-o", "x.npz"), ("--sim", "--input", "one_hz.wav", "--api-port", "0", "--no-viewer")],
)
def test_a_1_hz_sample_rate_is_refused_before_any_allocation(files, command, monkeypatch, capsys):
    """In this process (the file is refused before a model loads or a thread starts)."""
    line = in_process_one_line_error(files, monkeypatch, capsys, *command)
    assert "one_hz.wav" in line and "sample rate 1 Hz" in line, line


def test_a_file_whose_name_is_not_utf8_is_named_readably_when_missing(tmp_path):
    from gesture_robot.audio import load_audio

    with pytest.raises(AudioError, match=r"voice_\\xff\\xfe\.wav: no such audio file"):
        load_audio(tmp_path / NON_UTF8_NAME)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads every file: no permission error to provoke")
def test_a_file_without_read_permission_says_permission_denied(files, tmp_path):
    from gesture_robot.audio import load_audio

    locked = tmp_path / "locked.wav"
    soundfile.write(locked, voice(0.5), 16000)
    locked.chmod(0)
    with pytest.raises(AudioError, match="permission denied"):
        load_audio(locked)


# -------------------------------------------------------------------- config / robot --
@pytest.mark.parametrize(
    "name, words",
    [
        ("a_folder.toml", ("is a folder",)),
        ("latin1.toml", ("not UTF-8",)),
        ("inf.toml", ("silence_to_rest_seconds", "finite")),
    ],
)
def test_a_bad_config_file_is_a_config_error_naming_it(files, name, words):
    with pytest.raises(ConfigError) as caught:
        load_config(files / name)
    assert name in str(caught.value) and all(w in str(caught.value) for w in words), caught.value


@pytest.mark.parametrize(
    "name, words",
    [
        ("a_folder.toml", ("is a folder",)),
        ("robot_latin1.toml", ("not UTF-8",)),
        ("acc.toml", ("acc_max_rad_s2", "12000")),
        ("jerk.toml", ("jerk_max_rad_s3",)),
    ],
)
def test_a_bad_robot_file_is_a_config_error_naming_it(files, name, words):
    with pytest.raises(ConfigError) as caught:
        load_robot(files / name)
    assert name in str(caught.value) and all(w in str(caught.value) for w in words), caught.value


@pytest.mark.parametrize(
    "args, words",
    [
        (("--config", "a_folder.toml"), ("a_folder.toml", "is a folder")),
        (("--config", "inf.toml"), ("silence_to_rest_seconds",)),
        (("--api-port", "70000"), ("--api-port", "65535")),
        (("--record", "."), ("--record", "is a directory")),
        (("--record", "/proc/no_such_dir/run.npz"), ("--record", "cannot create its folder")),
        (("--robot", "v3.toml", "--port", "/dev/null"), ("v3.toml", "protocol_version")),
    ],
)
def test_the_daemon_refuses_bad_settings_at_start_with_one_line(files, args, words, monkeypatch, capsys):
    """In this process (each refusal comes before any thread or child starts)."""
    robot = [] if "--port" in args else ["--sim"]
    line = in_process_one_line_error(
        files, monkeypatch, capsys, *robot, "--input", NON_UTF8_NAME, "--duration", "0.1", "--no-viewer", *args
    )
    assert all(word in line for word in words), line


# ------------------------------------------------------------------------- models --
def _rewritten_model(folder: Path, **changes: object) -> Path:
    metadata, arrays = read_checkpoint(resolve_model(None))
    metadata.update(changes)
    return write_checkpoint(folder / "changed.pt", metadata, arrays)


@pytest.mark.parametrize(
    "changes, key",
    [
        ({"fps": 0}, "fps"),
        ({"fps": 1e9}, "fps"),
        ({"past_frames": 10**9}, "past_frames"),
        ({"future_frames": -1}, "future_frames"),
    ],
)
def test_model_metadata_outside_sense_is_refused_even_with_a_valid_checksum(tmp_path, changes, key):
    from gesture_robot.model import GestureModel
    from gesture_robot.model.streaming import load_streamer

    path = _rewritten_model(tmp_path, **changes)
    for load in (GestureModel.load, load_streamer):
        with pytest.raises(CheckpointError, match=key):
            load(path)


def test_a_zip_bomb_is_refused_from_its_declared_sizes_before_unpacking(tmp_path):
    bomb = tmp_path / "bomb.pt"
    with zipfile.ZipFile(bomb, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as archive:
        archive.writestr("gesture_robot_model.json", json.dumps({"format": "gesture-robot-model"}))
        with archive.open("arrays/x.npy", "w", force_zip64=True) as member:
            block = bytes(1 << 20)
            for _ in range(200):  # 200 MiB (210 MB) of zeros, about 200 kB deflated
                member.write(block)
    assert bomb.stat().st_size < 1_000_000
    with pytest.raises(CheckpointError, match="unpacks to 210 MB"):
        read_checkpoint(bomb)


# ------------------------------------------------------------------ lying messages --
def test_emulate_removes_its_link_on_sigterm(tmp_path):
    link = tmp_path / "ttyEMU"
    emulate = [sys.executable, "-m", "gesture_robot", "emulate", "--link", str(link)]
    with reaped(subprocess.Popen(emulate, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)) as process:
        deadline = time.monotonic() + 60
        while not link.is_symlink() and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.05)
        assert link.is_symlink(), process.stderr.read() if process.poll() is not None else "no link"
        process.send_signal(signal.SIGTERM)
        process.wait(timeout=20)
    assert process.returncode == 0
    assert not link.is_symlink() and not link.exists()


# ---------------------------------------------------------------------- long audio --
def test_offline_features_of_a_long_file_take_memory_of_the_order_of_the_audio_itself():
    import tracemalloc

    from gesture_robot.audio import RECIPES, extract_features

    samples = voice(120.0)
    tracemalloc.start()
    try:
        features = extract_features(samples, 16000, RECIPES["mfcc"])
        peak_bytes = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert features.shape[0] >= 2399  # 120 s at 20 fps
    # The float64 copy of the audio plus one block's work (~40 MB for 30 s); one push of the
    # whole signal took 11 times the audio's size (840 MB for 10 minutes, 15 GB for 3 hours).
    audio_bytes = samples.size * 8
    assert peak_bytes < audio_bytes + 64e6, f"{peak_bytes / 1e6:.0f} MB for {audio_bytes / 1e6:.0f} MB of audio"


def test_quiet_reaches_the_model_process_too(files):
    """The model process has loaded its model and said so before the daemon's --duration starts
    (the control loop is built from what it reports), so a tenth of a second of the run is enough."""
    done = gesture_robot(
        "-q", "--sim", "--input", NON_UTF8_NAME, "--duration", "0.1", "--api-port", "0", "--no-viewer", cwd=files
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert " INFO " not in done.stderr, done.stderr[-2000:]  # e.g. the model process's "loaded ... model"
    loud = gesture_robot(
        "--sim", "--input", NON_UTF8_NAME, "--duration", "0.1", "--api-port", "0", "--no-viewer", cwd=files
    )
    assert "gesture_robot.model" in loud.stderr  # the line -q hides is there without it
