"""A model of its own for the live source (`[model] live_path`, `--live-model`): from a microphone
gestures trail the speech by the lookahead, so a model that looks less far ahead fits there, while
say, speak mode, render and generate keep `[model] path`'s, which knows the whole utterance."""

from __future__ import annotations

from pathlib import Path

import pytest

from gesture_robot.config import load_config
from gesture_robot.paths import resolve_model
from tests.test_daemon import espeak, run_cli


def test_the_live_source_uses_path_unless_a_live_model_is_chosen() -> None:
    assert load_config().model.live_model is None  # the default model for everything
    chosen = load_config(None, {"model.path": "iva19_trinity"}).model
    assert chosen.live_model == "iva19_trinity"  # one model chosen: it is used for everything
    both = load_config(None, {"model.path": "iva19_trinity", "model.live_path": "demo_model"}).model
    assert (both.path, both.live_model) == ("iva19_trinity", "demo_model")


@pytest.fixture(scope="module")
def sentence(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import soundfile

    folder = tmp_path_factory.mktemp("speech")
    samples = espeak("I move my hands when I talk.", folder / "raw.wav")
    path = folder / "sentence.wav"
    soundfile.write(path, samples, 16000)
    return path


@pytest.mark.slow
@pytest.mark.parametrize(
    "flags",
    [
        ("--fast",),  # the live pipeline on a virtual clock, in the daemon's process
        # A file played in real time: the model child's live source. What is checked is which model
        # it loaded, logged before --duration starts counting, so 0.5 s of it will do (the
        # sentence played through is test_daemon_cli's and test_timing_real's).
        ("--duration", "0.5"),
    ],
)
def test_a_live_run_loads_the_live_model_and_not_the_whole_utterance_one(
    sentence: Path, flags: tuple[str, ...]
) -> None:
    done = run_cli(
        "-v", "--sim", "--no-viewer", "--input", str(sentence), "--api-port", "0", "--model", "demo_model",
        "--live-model", "iva19_trinity", *flags, timeout=180,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert f"model {resolve_model('iva19_trinity')}" in done.stderr
    assert f"model {resolve_model('demo_model')}" not in done.stderr
