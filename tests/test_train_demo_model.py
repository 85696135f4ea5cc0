"""The shipped demo model (gesture_robot/data/demo_model.pt): small, live-friendly, and it gestures
during speech and rests in pauses on synthetic takes it never saw (another corpus seed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gesture_robot.model.evaluate import joint_group
from gesture_robot.model.gesture_model import DEFAULT_MODEL_PATH, load_default_model
from gesture_robot.model.metrics import average_position_error, speech_pause_motion
from gesture_robot.motion import discover_pairs, load_take
from gesture_robot.motion.synth_corpus import read_corpus_info, write_corpus

pytestmark = pytest.mark.slow


def test_demo_model_is_small_and_looks_half_a_second_ahead() -> None:
    assert DEFAULT_MODEL_PATH.stat().st_size < 3 * 1024 * 1024          # "a few MB at most"
    model = load_default_model()
    assert model.kind == "speech_e+motion_d" and model.n_joints == 46
    assert model.future_frames == 10 and model.fps == 20.0              # 0.5 s lookahead for live use
    assert model.provenance["made_by"].endswith("train")
    assert Path(__file__).resolve().parents[1].joinpath("tools", "make_demo_model.sh").exists()


def test_demo_model_gestures_with_unseen_speech_and_rests_in_pauses(tmp_path: Path) -> None:
    # the demo saw seed 0 of the first corpus: clean espeak-ng speech, beats on both arms
    write_corpus(tmp_path, takes=2, seconds=16, seed=12345, progress=False, voice="espeak-ng", gestures="beats",
                 augmentation=False)
    model = load_default_model()
    info = read_corpus_info(tmp_path)
    hands = joint_group(model.joint_names, "hands")
    rest = model.predict_features(np.repeat(model.pad_frame[None], 40, axis=0))[-1]
    mean_pose = model.mean_pose
    for pair in discover_pairs(tmp_path):
        take = load_take(pair, model.recipe)
        positions = model.predict_features(take.features)
        intervals = next(t.speech_intervals_s for t in info.takes if t.name == pair.name)
        motion = speech_pause_motion(positions, intervals, model.fps, hands, rest_pose=rest)
        assert motion.speech_excursion > 10.0                            # cm: the hands go out with speech
        assert motion.excursion_ratio > 5.0                              # and come back to rest in pauses
        assert motion.speech_speed > 3.0                                 # cm/s: they move while speech lasts
        still = np.broadcast_to(mean_pose, take.positions.shape)
        assert average_position_error(positions, take.positions) < 0.8 * average_position_error(still, take.positions)
