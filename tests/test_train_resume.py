"""Killed training resumes with `--resume` losing at most the epoch in progress (a real subprocess,
killed with SIGKILL), and a corrupt training state is refused clearly."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from e2e_helpers import reaped
from train_helpers import train_args

from gesture_robot.cli import main
from gesture_robot.model.train_loop import load_state, state_path_for
from gesture_robot.motion.synth_corpus import write_corpus

pytestmark = pytest.mark.slow

TINY = dict(recipe="mfcc", past_frames=3, future_frames=2, bottleneck=16, split=(4, 1, 1), threads=1, progress=False)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("synth")
    write_corpus(folder, takes=6, seconds=4, seed=4, voice="synthetic", progress=False)  # no TTS: any speech trains
    return folder


def _wait_for_epochs(state_file: Path, epochs: int, process: subprocess.Popen, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert process.poll() is None, "training ended before it could be killed"
        if state_file.exists():
            try:
                if load_state(state_file).epochs_done >= epochs:
                    return
            except Exception:
                pass  # never happens with atomic writes; tolerated to keep polling honest
        time.sleep(0.05)
    raise AssertionError(f"{state_file} did not reach {epochs} epochs in {timeout_s} s")


def test_training_killed_mid_run_resumes_losing_at_most_the_epoch_in_progress(corpus: Path, tmp_path: Path) -> None:
    output = tmp_path / "killed.pt"
    command = [
        sys.executable,
        "-m",
        "gesture_robot",
        "-q",
        *train_args(corpus, output, **TINY, stage="dae", dae_batch=8, patience=1000),
    ]
    state_file = state_path_for(output, "dae")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    with reaped(subprocess.Popen([*command, "--dae-epochs", "1000"], env=env, stderr=subprocess.PIPE)) as process:
        _wait_for_epochs(state_file, 2, process, timeout_s=120)
        time.sleep(0.13)  # somewhere inside a later epoch
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10)
    saved = load_state(state_file)  # the file is whole after a kill
    assert saved.epochs_done >= 2 and not saved.finished
    done = saved.epochs_done
    # The resume in this process (the command's own main): a fresh interpreter adds only its start.
    assert main([*command[3:], "--dae-epochs", str(done + 2), "--resume"]) == 0
    final = load_state(state_file)
    assert [r.epoch for r in final.history] == list(range(1, done + 3))  # nothing lost, nothing repeated
    assert [r.train_loss for r in final.history[:done]] == [r.train_loss for r in saved.history]
    assert final.finished


def test_a_corrupt_training_state_is_refused_on_resume(
    corpus: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    output = tmp_path / "corrupt.pt"
    state_file = state_path_for(output, "dae")
    state_file.write_bytes(b"PK\x03\x04 half a zip archive")
    code = main(train_args(corpus, output, **TINY, stage="dae", resume=True))
    assert code == 2
    assert "truncated or corrupt" in capsys.readouterr().err
