"""Measure `say` from command to first sound, from outside the daemon, as a listener would.

The first non-silent sample is taken where it arrives: a capture of the PulseAudio null sink's
monitor (tools/pulse-null-sink.sh; the daemon plays into the sink through PortAudio), stamped
no earlier than the capture callback that delivered it (its time minus the samples after it),
so each figure is an upper bound that includes the capture's own latency.

  api: a daemon (`run --sim --api-port P`, a silent --input, the speech preparer warm) is sent
       POST /say N times; the figure runs from just before the request is sent.
  say: the same daemon, `gesture-robot say TEXT` N times (it finds the daemon by the address
       file its API writes, in a runtime folder of this run's own); the figure runs from just
       before the process is spawned (interpreter start, the command's imports, the request).
  to-daemon: the same with `say TEXT --to-daemon`.
  cli: `gesture-robot say TEXT --sim` N times, no daemon running (it starts its own); the figure
       runs from just before the process is spawned (interpreter start, imports, model loads, bus).

The command is the console script beside this interpreter (`gesture-robot` in its bin folder, as
a venv runs it; --command names another, e.g. a pyenv shim), else `python -m gesture_robot`.
The load average is printed before and after.

usage: eval "$(bash tools/pulse-null-sink.sh start)"
       python3 tools/say_first_sound.py api|say|to-daemon|cli [N [TEXT]] [--command PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import sounddevice
import soundfile

from gesture_robot.bench.words import TEN_WORDS

TEXT = TEN_WORDS
#: A sample above this (about -40 dBFS) is sound; the keep-alive stream writes exact zeros.
SOUND_LEVEL = 0.01
RATE = 16000


class FirstSound:
    """Captures the sink's monitor; `wait(after_s)` gives the monotonic time of the first sound after it."""

    def __init__(self) -> None:
        self._onsets: list[float] = []
        self._lock = threading.Lock()
        self._stream = sounddevice.InputStream(samplerate=RATE, channels=1, latency="low", callback=self._heard)
        self._stream.start()

    def _heard(self, data: np.ndarray, frames: int, stream_time, status) -> None:
        now = time.monotonic()
        loud = np.flatnonzero(np.abs(data[:, 0]) > SOUND_LEVEL)
        if loud.size:
            with self._lock:
                self._onsets.append(now - (frames - loud[0]) / RATE)

    def wait(self, after_s: float, timeout_s: float = 60.0) -> float:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            with self._lock:
                later = [t for t in self._onsets if t > after_s]
            if later:
                return later[0]
            time.sleep(0.002)
        raise TimeoutError("no sound")

    def quiet_for(self, seconds: float) -> None:
        """Wait until nothing was heard for `seconds` (the previous utterance ended)."""
        while True:
            with self._lock:
                last = self._onsets[-1] if self._onsets else 0.0
            if time.monotonic() - last > seconds:
                return
            time.sleep(0.05)


def post(port: int, path: str, body: dict) -> int:
    raw = json.dumps(body).encode()
    head = (
        f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\n"
        f"Content-Length: {len(raw)}\r\n\r\n"
    )
    with socket.create_connection(("127.0.0.1", port), timeout=60) as sock:
        sock.sendall(head.encode() + raw)
        data = b""
        while chunk := sock.recv(65536):
            data += chunk
    return int(data.split()[1])


def _wait_for_api(port: int, timeout_s: float = 120.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            time.sleep(3.0)  # the speech preparer's model loads beside the API
            return
        except OSError:
            time.sleep(0.5)
    raise TimeoutError("the daemon's API never answered")


def measure_api(n: int, ears: FirstSound, command: list[str] | None = None, extra: tuple[str, ...] = ()) -> list[float]:
    with tempfile.TemporaryDirectory(prefix="say-first-sound-") as folder:
        silence = Path(folder) / "silence.wav"
        soundfile.write(silence, np.zeros(RATE * 600, np.float32), RATE)
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        config = Path(folder) / "lab.toml"
        config.write_text(f'[api]\nport = {port}\nspeak_dirs = ["{folder}"]\n')
        runtime = Path(folder) / "run"
        runtime.mkdir(mode=0o700)
        env = {**os.environ, "XDG_RUNTIME_DIR": str(runtime)}  # its address file is this run's own
        daemon = subprocess.Popen(
            [sys.executable, "-m", "gesture_robot", "-v", "run", "--sim", "--no-viewer", "--input", str(silence)]
            + ["--config", str(config)],
            stdout=subprocess.DEVNULL,
            stderr=open(Path(tempfile.gettempdir()) / "say-first-sound-daemon.log", "w"),
            env=env,
        )
        try:
            _wait_for_api(port)
            warm = time.monotonic()
            post(port, "/say", {"text": "Warming up."})
            ears.wait(warm)
            times = []
            for _ in range(n):
                ears.quiet_for(1.0)
                asked = time.monotonic()
                if command is not None:
                    subprocess.run(
                        [*command, "say", TEXT, *extra], check=True, stdout=subprocess.DEVNULL, timeout=60, env=env
                    )
                else:
                    post(port, "/say", {"text": TEXT})
                times.append(ears.wait(asked) - asked)
            post(port, "/shutdown", {})
            daemon.wait(timeout=30)
        finally:
            if daemon.poll() is None:
                daemon.kill()
    return times


def measure_cli(n: int, ears: FirstSound, command: list[str]) -> list[float]:
    times = []
    for _ in range(n):
        ears.quiet_for(1.0)
        asked = time.monotonic()
        process = subprocess.Popen(
            [*command, "say", TEXT, "--no-daemon", "--sim", "--no-viewer"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        times.append(ears.wait(asked) - asked)
        process.wait(timeout=60)
    return times


def default_command() -> list[str]:
    """The console script beside this interpreter (as a venv runs it), else `python -m gesture_robot`."""
    script = Path(sys.executable).parent / "gesture-robot"
    return [str(script)] if script.exists() else [sys.executable, "-m", "gesture_robot"]


def main() -> None:
    global TEXT
    parser = argparse.ArgumentParser(description="say from command to first sound")
    parser.add_argument("mode", choices=("api", "say", "to-daemon", "cli"))
    parser.add_argument("n", type=int, nargs="?", default=5)
    parser.add_argument("text", nargs="?", default=TEXT)
    parser.add_argument("--command", help="the gesture-robot command to run (default: the console script)")
    args = parser.parse_args()
    TEXT = args.text
    command = [args.command] if args.command else default_command()
    load_before = os.getloadavg()
    ears = FirstSound()
    if args.mode == "cli":
        times = measure_cli(args.n, ears, command)
    elif args.mode == "api":
        times = measure_api(args.n, ears)
    else:
        times = measure_api(args.n, ears, command, ("--to-daemon",) if args.mode == "to-daemon" else ())
    load_after = os.getloadavg()
    mode = args.mode
    print(f"{mode}: {len(TEXT.split())} words, first sound after " + ", ".join(f"{t:.3f}" for t in times) + " s")
    print(
        f"{mode}: median {float(np.median(times)):.3f} s, range {min(times):.3f}-{max(times):.3f} s over {len(times)}; "
        f"load {load_before[0]:.2f} -> {load_after[0]:.2f}"
        + ("" if mode == "api" else f"; command {' '.join(command)}")
    )


if __name__ == "__main__":
    main()
