"""render --text lays the words' gestures into the video's commands (and falls back to the sound
alone for a transcript that is not the recording's); the words bench gives well-formed rows."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import soundfile
from test_live_audio import pulse_env, skip_unless_pulse_output_here  # noqa: F401  (pulse_env: a module fixture)

from gesture_robot.cli import main

pytestmark = pytest.mark.slow
TEXT = "Well, no, I am not the one."


@pytest.fixture(scope="module")
def said(tmp_path_factory):
    from gesture_robot.words.tts import synthesize

    folder = tmp_path_factory.mktemp("said")
    utterance = synthesize(TEXT)
    soundfile.write(folder / "speech.wav", utterance.samples, utterance.sample_rate)
    (folder / "speech.txt").write_text(TEXT + "\n", encoding="utf-8")
    (folder / "other.txt").write_text(
        "The weather was mild all week, and after the rain the garden looked green and "
        "fresh while music drifted across the quiet street.\n",
        encoding="utf-8",
    )
    return folder


@pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng not installed")
def test_render_text_plans_the_words_gestures_and_says_when_a_transcript_does_not_match(said, capsys):
    commands = {}
    for name in ("speech", "other"):
        out = said / f"{name}.mp4"
        assert (
            main(
                [
                    "-q",
                    "render",
                    str(said / "speech.wav"),
                    "--text",
                    str(said / f"{name}.txt"),
                    "-o",
                    str(out),
                    "--size",
                    "64x64",
                    "--fps",
                    "20",
                    "--no-labels",
                ]
            )
            == 0
        )
        commands[name] = capsys.readouterr().out
    assert "0 words (alignment), 0 lexical gestures; the transcript does not match" in commands["other"], commands
    assert "7 words (alignment), 2 lexical gestures" in commands["speech"], commands  # "no", "I"
    assert (said / "speech.mp4").stat().st_size > 0 and (said / "other.mp4").stat().st_size > 0


def test_the_words_bench_gives_its_rows(pulse_env, monkeypatch):  # noqa: F811
    from gesture_robot.bench import BENCH_MODULES, BenchOptions
    from gesture_robot.bench import words as bench_words

    for key, value in pulse_env.items():
        monkeypatch.setenv(key, value)
    skip_unless_pulse_output_here()  # the bench's say path plays in this process
    assert "words" in BENCH_MODULES
    rows = bench_words.run(BenchOptions(quick=True))
    assert [r.figure for r in rows] == [
        "say: command to first sound, 10 words",
        "say: the command's start to its request at the daemon",
        "say: the daemon's say path, request to first sound",
        "strokes: apex at the servos within 150 ms of the word",
        "alignment: median |aligned - engine| word start",
    ]
    assert all(r.area == "words" and r.unit for r in rows)
    assert all(np.isfinite(r.value) for r in rows[1:])  # the command reached the address it was given
    assert rows[0].value == rows[1].value + rows[2].value
