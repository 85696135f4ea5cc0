"""`gesture-robot evaluate FOLDER --words --robot ROBOT`: the words' figures on any shipped body.

The words' gestures were measured on the NAO-like robot only (issue 20): the stroke's apex is
found at that body's simulated servos. A recorded voice prompt (alsa-utils') with timed words in a
JSON file (a lexicon word, "you", among them) is played through each body's own control loop
offline, and its stroke's apex lands there within 150 ms of the word's onset.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from gesture_robot.cli import main
from gesture_robot.description import load_robot

PROMPT = Path("/usr/share/sounds/alsa/Front_Right.wav")


@pytest.fixture()
def words_folder(tmp_path: Path) -> Path:
    """A folder of one recording and its timed words (NAME.wav, NAME.json)."""
    if not PROMPT.is_file():
        pytest.skip("no recorded speech (alsa-utils' /usr/share/sounds/alsa)")
    folder = tmp_path / "words"
    folder.mkdir()
    shutil.copy(PROMPT, folder / "prompt.wav")
    words = [{"word": "you", "start_s": 0.35, "end_s": 0.6}, {"word": "here", "start_s": 0.8, "end_s": 1.1}]
    (folder / "prompt.json").write_text(json.dumps(words))
    return folder


@pytest.mark.parametrize("name", ["op3", "poppy_torso"])
def test_the_words_strokes_are_found_at_the_named_robots_servos(name: str, words_folder: Path, capsys) -> None:
    assert main(["evaluate", str(words_folder), "--words", "--robot", name]) == 0
    out = capsys.readouterr().out
    assert f"robot {name} ({load_robot(name).name})" in out
    # The one lexicon hit's apex at this body's servos lands within 150 ms of the word (the goal's window).
    strokes = next(line for line in out.splitlines() if line.startswith("strokes: apex"))
    assert "100 % of 1 lexicon hits" in strokes, strokes


def test_an_unknown_robot_is_one_line_naming_it(words_folder: Path, capsys) -> None:
    assert main(["evaluate", str(words_folder), "--words", "--robot", "no_such_robot"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no_such_robot" in err and len(err.splitlines()) == 1, err
