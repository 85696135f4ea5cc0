"""Skeleton mappings are found from joint names, not indices, for both shipped skeletons."""

from __future__ import annotations

import numpy as np
import pytest

from gesture_robot.description import load_robot
from gesture_robot.errors import ConfigError
from gesture_robot.retarget import (
    MAPPINGS,
    TRINITY46_JOINT_NAMES,
    NaoIK,
    Retargeter,
    find_mapping,
    nao_skeleton_positions,
)

#: A Perception Neuron (Noitom Axis) BVH skeleton as in Takeuchi et al.'s data: palm bones
#: "RightInHandIndex" etc., spine up to Spine2, legs included.
PERCEPTION_NEURON_NAMES = (
    "Hips",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "Spine",
    "Spine1",
    "Spine2",
    "Neck",
    "Neck1",
    "Head",
    *[
        n
        for side in ("Right", "Left")
        for n in (
            f"{side}Shoulder",
            f"{side}Arm",
            f"{side}ForeArm",
            f"{side}Hand",
            *[f"{side}HandThumb{k}" for k in (1, 2, 3)],
            *[
                n
                for f in ("Index", "Middle", "Ring", "Pinky")
                for n in (f"{side}InHand{f}", *[f"{side}Hand{f}{k}" for k in (1, 2, 3)])
            ],
        )
    ],
)


def test_trinity_names_find_trinity46_in_any_order() -> None:
    shuffled = list(TRINITY46_JOINT_NAMES)
    np.random.default_rng(1).shuffle(shuffled)
    mapping = find_mapping(shuffled)
    assert mapping.name == "trinity46"
    assert mapping.joint_names == tuple(shuffled)
    assert len(TRINITY46_JOINT_NAMES) == 46


def test_perception_neuron_names_find_takeuchi64() -> None:
    mapping = find_mapping(PERCEPTION_NEURON_NAMES)
    assert mapping.name == "takeuchi64"
    assert mapping.spine_upper == "Spine2"


def test_takeuchi64_skeleton_round_trips_through_the_retargeter() -> None:
    robot = load_robot("nao_sim")
    mapping = find_mapping(PERCEPTION_NEURON_NAMES)
    rng = np.random.default_rng(3)
    angles = np.array([0.1, 0.2, 1.0, 0.3, -1.0, -0.8, 0.2, 0.6, 1.2, -0.3, 1.1, 0.7, -0.4, 0.5])
    positions = nao_skeleton_positions(angles, PERCEPTION_NEURON_NAMES, mapping, robot.kinematics)
    ik = NaoIK(mapping.indices(PERCEPTION_NEURON_NAMES), np.zeros(14))
    assert np.abs(ik.solve(positions * 30.0 + rng.normal(size=3)) - angles).max() < 1e-9


def test_a_skeleton_without_the_needed_joints_is_refused_with_the_missing_names() -> None:
    names = [n for n in TRINITY46_JOINT_NAMES if n != "LeftForeArm"]
    with pytest.raises(ConfigError, match="LeftForeArm"):
        find_mapping(names)
    with pytest.raises(ConfigError, match="unknown skeleton mapping"):
        find_mapping(TRINITY46_JOINT_NAMES, "cmu31")


def test_retargeter_needs_a_mapping_bound_to_a_joint_order() -> None:
    robot = load_robot("nao_sim")
    with pytest.raises(ConfigError, match="joint order"):
        Retargeter(robot, MAPPINGS["takeuchi64"])
    assert Retargeter(robot, MAPPINGS["trinity46"]).joint_names == TRINITY46_JOINT_NAMES


def test_the_papers_64_node_skeleton_is_takeuchi64_with_spine1_as_its_upper_spine() -> None:
    """The paper's data as its authors distribute it (model/evaluate.py's PAPER64_JOINTS, their
    hierarchy.txt: Spine and Spine1 only, no Neck1, no palm bones) binds to takeuchi64, its upper spine
    Spine1 (`spine_upper_fallback`), and retargets; Axis Neuron's export keeps Spine2."""
    from gesture_robot.model.evaluate import PAPER64_JOINTS

    mapping = find_mapping(PAPER64_JOINTS)
    assert mapping.name == "takeuchi64" and mapping.spine_upper == "Spine1"
    assert MAPPINGS["takeuchi64"].indices(PAPER64_JOINTS).spine_upper == PAPER64_JOINTS.index("Spine1")
    spine2 = PERCEPTION_NEURON_NAMES.index("Spine2")
    assert MAPPINGS["takeuchi64"].indices(PERCEPTION_NEURON_NAMES).spine_upper == spine2
    robot = load_robot("nao_sim")
    angles = np.array([0.1, 0.2, 1.0, 0.3, -1.0, -0.8, 0.2, 0.6, 1.2, -0.3, 1.1, 0.7, -0.4, 0.5])
    positions = nao_skeleton_positions(angles, PAPER64_JOINTS, mapping, robot.kinematics)
    ik = NaoIK(mapping.indices(PAPER64_JOINTS), np.zeros(14))
    assert np.abs(ik.solve(positions) - angles).max() < 1e-9
    for body in ("nao_sim", "op3", "poppy_torso"):
        assert np.isfinite(Retargeter.for_skeleton(load_robot(body), PAPER64_JOINTS).frame(positions)).all()


def test_a_bad_spine_upper_fallback_is_one_line_naming_its_key(tmp_path) -> None:
    from gesture_robot.retarget.mapping import MAPPINGS_DIR, load_mapping_file

    text = (MAPPINGS_DIR / "takeuchi64.toml").read_text(encoding="utf-8")
    path = tmp_path / "bad.toml"
    path.write_text(text.replace('spine_upper_fallback = ["Spine1"]', 'spine_upper_fallback = "Spine1"'))
    with pytest.raises(ConfigError) as raised:
        load_mapping_file(path)
    message = str(raised.value)
    assert "spine_upper_fallback" in message and "bad.toml" in message and "\n" not in message
