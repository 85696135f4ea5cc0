"""A lexical gesture on the first word of a said text is made in full: say starts the gesture
before the voice (`runtime.say.with_lead`), so the head shake on a first-word "No" reaches the
servos with the amplitude of the same "no" in the middle of a sentence.

Measured through the daemon's own control loop offline (`words.measure.played_commands`: the
interpolation, the blend out of rest and the motion limiter on the simulated robot): the stroke
is the difference of the commands with and without the lexical gestures, its amplitude the
HeadYaw's peak-to-peak over the gesture's span. Tolerance 15 %: the shake is laid over a
different learned head motion in each sentence (the head turn composes with it about the neck,
and the limiter shapes the sum), which moves the difference by a few percent; without the
lead, the first-word shake reaches less than that (the preparation squeezed into what there
is and the blend out of rest not done by the apex). Measured at the time of writing: mid-sentence
22.7 degrees, first word with its 0.6 s lead 22.8 (+0.3 %), first word without a lead 18.0 (-21 %).
"""

from __future__ import annotations

import numpy as np
import soundfile

import gesture_robot.runtime.say as say_module
from gesture_robot.config import load_config
from gesture_robot.description import load_robot
from gesture_robot.retarget import Retargeter
from gesture_robot.runtime.say import SAY_LEAD_MAX_S, DaemonWords
from gesture_robot.words.measure import played_commands

FIRST = "No, the train left at nine this morning."
MIDDLE = "The train left at nine, no, at ten this morning."
TOLERANCE = 0.15


def _shake_amplitude_rad(model, text: str) -> tuple[float, float]:
    """(HeadYaw's peak-to-peak at the servos made by the head shake on 'no', s of lead)."""
    from gesture_robot.audio.vad import speech_per_frame

    robot, config = load_robot("nao_sim"), load_config()
    names = tuple(model.joint_names)
    words = DaemonWords(None, names, model.fps)
    try:
        path, layer, _ = words.say(text, None)
        samples, rate = soundfile.read(path, dtype="float32")
    finally:
        words.close()
    positions = model.generate(samples, rate)
    speaking = speech_per_frame(samples, rate, positions.shape[0], model.fps)
    laid, laid_speaking = layer(positions, speaking, samples, rate)
    played = [
        played_commands(
            robot, config, Retargeter.for_skeleton(robot, names).sequence(p)[0], laid_speaking, model.fps, names
        )
        for p in (positions, laid)
    ]
    stroke = played[1] - played[0]
    yaw = [j.name for j in robot.joints].index("HeadYaw")
    lead_s = float(np.flatnonzero(np.abs(samples) > 1e-4)[0] / rate)
    return float(np.ptp(stroke[:, yaw])), lead_s


def test_a_first_word_gesture_reaches_the_amplitude_of_the_same_word_mid_sentence(default_model, monkeypatch):
    middle, middle_lead_s = _shake_amplitude_rad(default_model, MIDDLE)
    first, first_lead_s = _shake_amplitude_rad(default_model, FIRST)
    monkeypatch.setattr(say_module, "SAY_LEAD_MAX_S", 0.0)
    unled, _ = _shake_amplitude_rad(default_model, FIRST)
    assert middle > np.radians(8)  # the shake is there (its keys swing 12 degrees in the skeleton)
    assert 0.3 <= first_lead_s - middle_lead_s <= SAY_LEAD_MAX_S  # only the first-word text waits
    assert abs(first / middle - 1) <= TOLERANCE, (first, middle)
    assert unled < (1 - TOLERANCE) * middle, (unled, middle)  # what the lead is for
