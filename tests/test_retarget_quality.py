"""Retargeting quality on every shipped body (issue 20): the robot's arms show the speaker's.

Real speech (alsa-utils' voice prompts) through the default and the published model; per arm
the figures of `retarget/quality.py`: the hand's place follows the speaker's on every robot (a
3-joint arm too), the upper arm and forearm follow where the robot can show them (an arm that cannot
turn its forearm about the upper arm, OP3's, the upper arm and the elbow's bend:
`quality.shown_figures`), on most frames, and less than 1 % of frames sit at a hard limit. A motion
made of poses the robot can show (its own joint space, drawn as a speaker) must come back with the
same directions: that checks the solver, the model's axes and the chains together.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from retarget_helpers import retargeted

from gesture_robot.description import load_robot
from gesture_robot.retarget import MAPPINGS, TRINITY46_JOINT_NAMES, Retargeter
from gesture_robot.retarget.quality import (
    arm_quality,
    at_limit_share,
    hand_place,
    human_upper_shares,
    robot_segments,
    vector_correlation,
)

BODIES = ("nao_sim", "op3", "poppy_torso")
SPEECH = sorted(p for p in Path("/usr/share/sounds/alsa").glob("*.wav") if p.stem != "Noise")[:4]


@pytest.fixture(scope="module", params=[None, "iva19_trinity"], ids=["default", "published"])
def speech_motion(request) -> tuple[np.ndarray, tuple[str, ...]]:
    """The model's motion for recorded speech, several prompts one after another (T, J, 3)."""
    if not SPEECH:
        pytest.skip("no recorded speech (alsa-utils' /usr/share/sounds/alsa)")
    from gesture_robot.audio import load_audio
    from gesture_robot.model import load_model

    model = load_model(request.param)
    takes = [model.generate(*load_audio(path)) for path in SPEECH]
    return np.concatenate(takes), tuple(model.joint_names)


@pytest.mark.parametrize("name", BODIES)
def test_the_hands_follow_the_speaker_and_no_joint_sits_at_a_limit(name: str, speech_motion) -> None:
    positions, joint_names = speech_motion
    robot, retargeter, angles = retargeted(name, positions, joint_names)
    for chain in ("left_arm", "right_arm"):
        quality = arm_quality(retargeter, positions, angles, chain)
        assert quality.hand_correlation >= 0.9, (chain, quality)
        # Judged where the robot can show the pose, and on most frames (no arm passes by showing few).
        assert quality.reachable_share >= 0.5, (chain, quality)
        assert quality.segment_correlation >= 0.9, (chain, quality)
    at_limit = at_limit_share(retargeter, angles)
    assert at_limit.max() < 0.01, dict(zip(robot.joint_names, at_limit.round(3)))


def test_the_three_robots_move_their_hands_alike_on_the_same_model_output(speech_motion) -> None:
    """What `render --robot` shows for each body, direction-wise: the hand's place in the body's frame,
    normalised (an arm of the speaker's proportions), and the upper arm (where the elbow is: a 3-joint
    arm that lifts its elbows to the side to put the hand in place reads as another gesture), against
    the NAO-like robot's, frame by frame."""
    positions, joint_names = speech_motion
    hands, uppers = {}, {}
    for name in BODIES:
        _, retargeter, angles = retargeted(name, positions, joint_names)
        for chain, side in (("left_arm", "left"), ("right_arm", "right")):
            segments = robot_segments(retargeter, angles, chain)
            hands[name, chain] = hand_place(segments, human_upper_shares(retargeter, positions, side))
            uppers[name, chain] = segments[:, 0]
    for name in ("op3", "poppy_torso"):
        for chain in ("left_arm", "right_arm"):
            nao, other = hands["nao_sim", chain], hands[name, chain]
            assert vector_correlation(nao, other) >= 0.9, (name, chain)
            assert np.median(_degrees_apart(nao, other)) <= 20.0, (name, chain)
            upper_apart = np.median(_degrees_apart(uppers["nao_sim", chain], uppers[name, chain]))
            assert upper_apart <= 20.0, (name, chain, float(upper_apart))


def _degrees_apart(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T,) the angle (deg) between two (T, 3) series of vectors, frame by frame."""
    cosine = (a * b).sum(axis=1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
    return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))


def _speaker_from_robot_arms(retargeter: Retargeter, angles: np.ndarray) -> np.ndarray:
    """(T, 46, 3) a Trinity skeleton (cm, Y up, facing +Z) whose arms point as the robot's at `angles`."""
    frames = angles.shape[0]
    positions = np.zeros((frames, len(TRINITY46_JOINT_NAMES), 3))
    row = {n: i for i, n in enumerate(TRINITY46_JOINT_NAMES)}
    positions[:, row["Spine3"]] = (0.0, 45.0, 0.0)
    positions[:, row["Neck"]] = (0.0, 55.0, 0.0)
    positions[:, row["Neck1"]] = (0.0, 58.0, 0.0)
    positions[:, row["Head"]] = (0.0, 65.0, 0.0)
    for chain, side, sign in (("left_arm", "Left", 1.0), ("right_arm", "Right", -1.0)):
        # Robot frame (x forward, y left, z up) -> this skeleton's (x left, y up, z forward).
        segments = robot_segments(retargeter, angles, chain)[:, :, [1, 2, 0]]
        shoulder = np.array([sign * 18.0, 48.0, 0.0])
        elbow = shoulder + 30.0 * segments[:, 0]
        wrist = elbow + 27.0 * segments[:, 1]
        positions[:, row[f"{side}Shoulder"]] = (sign * 8.0, 48.0, 0.0)
        positions[:, row[f"{side}Arm"]] = shoulder
        positions[:, row[f"{side}ForeArm"]] = elbow
        for name in TRINITY46_JOINT_NAMES:
            if name.startswith(f"{side}Hand"):
                positions[:, row[name]] = wrist
    return positions


@pytest.mark.parametrize("name", BODIES)
def test_poses_the_robot_can_show_come_back_with_the_speakers_directions(name: str) -> None:
    robot = load_robot(name)
    retargeter = Retargeter(robot, MAPPINGS["trinity46"])
    rng = np.random.default_rng(5)
    t = np.arange(200)[:, None] / 20.0
    middle, half = 0.5 * (robot.pos_min + robot.pos_max), 0.5 * (robot.pos_max - robot.pos_min)
    swing = np.clip(robot.rest_pose, middle - 0.6 * half, middle + 0.6 * half)
    drawn = swing + 0.35 * half * np.sin(2 * np.pi * rng.uniform(0.1, 0.4, robot.pos_min.size) * t)
    positions = _speaker_from_robot_arms(retargeter, drawn)
    angles, _ = retargeter.sequence(positions)
    for chain in ("left_arm", "right_arm"):
        wanted, shown = robot_segments(retargeter, drawn, chain), robot_segments(retargeter, angles, chain)
        assert vector_correlation(wanted, shown) >= 0.9, chain
        assert arm_quality(retargeter, positions, angles, chain).reachable_share > 0.9, chain
