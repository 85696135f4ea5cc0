"""The published model live from a real capture device: opened at its recipe's 44.1 kHz, the log
says gestures trail by 1.5 s and suggests --delay-audio, and the bandwidth guard measures the live
stream itself (one INFO line with the figure; a warning only where it is too narrow).

Sound through PulseAudio's null sink and PortAudio's "pulse" device, as tests/test_live_audio.py.
"""

from __future__ import annotations

import subprocess
import time

import pytest
from test_live_audio import Daemon, pulse_env, spoken_wav  # noqa: F401

MEASURED = "input bandwidth measured:"


def _speak_until_measured(daemon: Daemon, env: dict[str, str], wav) -> bool:
    """Play `wav` into the sink; cut it short once the daemon has measured the stream (True)."""
    player = subprocess.Popen(["paplay", "--device=vsink", str(wav)], env=env)
    try:
        while player.poll() is None:
            if any(MEASURED in line for line in daemon.lines):
                return True
            time.sleep(0.05)
        assert player.returncode == 0, "paplay failed"
        return any(MEASURED in line for line in daemon.lines)
    finally:
        if player.poll() is None:
            player.terminate()
            player.wait(timeout=10)


@pytest.mark.slow
def test_published_model_live_opens_at_44_1_khz_logs_its_lag_and_measures_the_stream(
    pulse_env,  # noqa: F811
    spoken_wav,
):  # noqa: F811
    # --duration is only a cap: the run is stopped once the guard has measured the stream.
    daemon = Daemon(pulse_env, "--model", "iva19_trinity", "--duration", "60")
    assert daemon.wait_for_line("running: microphone 'pulse'", 90), "\n".join(daemon.lines[-30:])
    for _ in range(3):  # enough loud speech for a verdict (3 s of loud frames), played until it comes
        if _speak_until_measured(daemon, pulse_env, spoken_wav):
            break
    assert daemon.wait_for_line(MEASURED, 10), "\n".join(daemon.lines[-30:])
    assert daemon.stop(60) == 0, "\n".join(daemon.lines[-30:])
    lines = daemon.lines
    assert any("microphone 'pulse' open at 44100 Hz" in line for line in lines)
    assert any("gestures trail the speech by 1.50 s" in line and "--delay-audio" in line for line in lines)
    (measured,) = [line for line in lines if MEASURED in line]
    assert "model 'iva19_trinity' needs 19.8 kHz" in measured
