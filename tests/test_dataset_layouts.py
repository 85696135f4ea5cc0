"""The published dataset layouts (GENEA 2020/2022/2023, BEAT, ZEGGS, generic) load at the model rate.

Each fixture writes a few real files the way the dataset ships them: its folder and file names,
its skeleton's joint names, its BVH frame rate and an audio rate and channel count it uses (see
gesture_robot/motion/layouts.py for where each comes from).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from gesture_robot.audio import RECIPES
from gesture_robot.errors import GestureRobotError
from gesture_robot.motion.bvh import BvhFile, BvhJoint
from gesture_robot.motion.bvh_write import write_bvh
from gesture_robot.motion.dataset import discover_pairs, load_takes, scan_folder
from gesture_robot.motion.trinity_skeleton import ROOT_CHANNELS, ROTATION_CHANNELS, TRINITY_JOINT_NAMES, trinity_joints
from gesture_robot.retarget.mapping import find_mapping

RECIPE = RECIPES["mfcc"]
SECONDS = 1.5


def _wav(path: Path, sample_rate: int, channels: int = 1, seconds: float = SECONDS) -> Path:
    """A voiced tone, 16-bit PCM in a .wav; another suffix (.mp3, .flac) picks that format."""
    path.parent.mkdir(parents=True, exist_ok=True)
    times = np.arange(int(seconds * sample_rate)) / sample_rate
    voice = 0.3 * np.sin(2 * np.pi * 160 * times) * (0.5 + 0.5 * np.sin(2 * np.pi * 4 * times))
    subtype = "PCM_16" if path.suffix == ".wav" else None
    sf.write(path, np.repeat(voice[:, None], channels, axis=1).astype(np.float32), sample_rate, subtype=subtype)
    return path


def joints_of(
    spec: list[tuple[str, str | None, tuple[float, float, float]]],
    root_channels: tuple[str, ...] = ROOT_CHANNELS,
    rotation_channels: tuple[str, ...] = ROTATION_CHANNELS,
) -> tuple[BvhJoint, ...]:
    """BVH joints from (name, parent name or None for the root, offset), in file order (Trinity's
    channels unless others are given)."""
    index = {name: i for i, (name, _, _) in enumerate(spec)}
    joints, column = [], 0
    for name, parent, offset in spec:
        channels = root_channels if parent is None else rotation_channels
        joints.append(BvhJoint(name, -1 if parent is None else index[parent], offset, channels, column))
        column += len(channels)
    return tuple(joints)


def _twh_joints() -> tuple[BvhJoint, ...]:
    """Talking With Hands' bone names (GENEA 2022/2023): body_world above b_root, twist bones in the arms."""
    spec: list[tuple[str, str | None, tuple[float, float, float]]] = [
        ("body_world", None, (0.0, 0.0, 0.0)),
        ("b_root", "body_world", (0.0, 95.0, 0.0)),
        ("b_spine0", "b_root", (0.0, 8.0, 0.0)),
        ("b_spine1", "b_spine0", (0.0, 10.0, 0.0)),
        ("b_spine2", "b_spine1", (0.0, 10.0, 0.0)),
        ("b_spine3", "b_spine2", (0.0, 10.0, 0.0)),
        ("b_neck0", "b_spine3", (0.0, 12.0, 0.0)),
        ("b_head", "b_neck0", (0.0, 10.0, 0.0)),
    ]
    for side, sign in (("r", -1.0), ("l", 1.0)):
        spec += [
            (f"b_{side}_shoulder", "b_spine3", (sign * 4.0, 8.0, 0.0)),
            (f"b_{side}_arm", f"b_{side}_shoulder", (sign * 14.0, 0.0, 0.0)),
            (f"b_{side}_arm_twist", f"b_{side}_arm", (sign * 14.0, 0.0, 0.0)),
            (f"b_{side}_forearm", f"b_{side}_arm_twist", (sign * 14.0, 0.0, 0.0)),
            (f"b_{side}_wrist_twist", f"b_{side}_forearm", (sign * 12.0, 0.0, 0.0)),
            (f"b_{side}_wrist", f"b_{side}_wrist_twist", (sign * 12.0, 0.0, 0.0)),
            (f"b_{side}_upleg", "b_root", (sign * 9.0, 0.0, 0.0)),
            (f"b_{side}_leg", f"b_{side}_upleg", (0.0, -45.0, 0.0)),
        ]
    return joints_of(spec)


def _bvh(path: Path, joints: tuple[BvhJoint, ...], fps: float, seconds: float = SECONDS) -> Path:
    """A take that sways the second joint a little (any motion; the content is not under test)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    n_frames = int(round(seconds * fps))
    frames = np.zeros((n_frames, sum(len(j.channels) for j in joints)))
    frames[:, joints[1].first_channel] = 5.0 * np.sin(np.arange(n_frames) / fps * 2 * np.pi)
    write_bvh(path, BvhFile(joints=joints, frames=frames, frame_time_s=1.0 / fps))
    return path


def _genea2020(root: Path) -> None:
    for take in ("Recording_001", "Recording_002"):
        _wav(root / "Audio" / f"{take}.wav", 44_100, channels=2)
        _bvh(root / "Motion" / f"{take}.bvh", trinity_joints(), 60.0)


def _genea2022(root: Path) -> None:
    for part, take in (("trn", "trn_2022_v1_000"), ("val", "val_2022_v1_000")):
        _wav(root / part / "wav" / f"{take}.wav", 44_100)
        _bvh(root / part / "bvh" / f"{take}.bvh", _twh_joints(), 30.0)
        (root / part / "tsv").mkdir(parents=True, exist_ok=True)
        (root / part / "tsv" / f"{take}.tsv").write_text("0.2\t0.6\thello\n")


def _genea2023(root: Path) -> None:
    for agent in ("main-agent", "interloctr"):
        for number in ("000", "001"):
            take = f"trn_2023_v0_{number}_{agent}"
            _wav(root / "trn" / agent / "wav" / f"{take}.wav", 44_100)
            _bvh(root / "trn" / agent / "bvh" / f"{take}.bvh", _twh_joints(), 30.0)
    (root / "trn" / "metadata.csv").write_text("prefix,main-agent_has_fingers,interloctr_has_fingers\n")


def _beat(root: Path) -> None:
    speaker = root / "beat_english_v0.2.1" / "1"
    for take in ("1_wayne_0_1_1", "1_wayne_0_2_2"):
        _wav(speaker / f"{take}.wav", 16_000)
        _bvh(speaker / f"{take}.bvh", trinity_joints(), 120.0)
        (speaker / f"{take}.json").write_text("{}")
        (speaker / f"{take}.txt").write_text("hello")


def _zeggs_joints() -> tuple[BvhJoint, ...]:
    """ZEGGS' 75 bones in file order, every one a JOINT (the "...End" bones too: ZEGGS' own BVH
    loader skips End Sites, yet lists them), from `data/processed_v1/data_definition.json` of
    ubisoft/ubisoft-laforge-ZeroEGGS (bone_names, parents)."""
    spec: list[tuple[str, str | None, tuple[float, float, float]]] = [("Hips", None, (0.0, 95.0, 0.0))]
    chain = ("Spine", "Spine1", "Spine2", "Spine3", "Neck", "Neck1", "Head", "HeadEnd")
    spec += [(name, parent, (0.0, 9.0, 0.0)) for name, parent in zip(chain, ("Hips",) + chain)]
    for side, sign in (("Right", -1.0), ("Left", 1.0)):
        arm = (f"{side}Shoulder", f"{side}Arm", f"{side}ForeArm", f"{side}Hand")
        spec += [(name, parent, (sign * 12.0, 0.0, 0.0)) for name, parent in zip(arm, ("Spine3",) + arm)]
        for finger in ("Thumb", "Index", "Middle", "Ring", "Pinky"):
            bones = tuple(f"{side}Hand{finger}{k}" for k in range(1, 5))
            spec += [(name, parent, (sign * 2.0, 0.0, 0.0)) for name, parent in zip(bones, (f"{side}Hand",) + bones)]
        spec += [
            (f"{side}ForeArmEnd", f"{side}Hand", (sign * 1.0, 0.0, 0.0)),
            (f"{side}ArmEnd", f"{side}ForeArm", (sign * 1.0, 0.0, 0.0)),
        ]
    for side, sign in (("Right", -1.0), ("Left", 1.0)):
        leg = (f"{side}UpLeg", f"{side}Leg", f"{side}Foot", f"{side}ToeBase", f"{side}ToeBaseEnd")
        spec += [
            (name, parent, (sign * 9.0 if parent == "Hips" else 0.0, -20.0, 0.0))
            for name, parent in zip(leg, ("Hips",) + leg)
        ]
        spec += [
            (f"{side}LegEnd", f"{side}Foot", (0.0, -1.0, 0.0)),
            (f"{side}UpLegEnd", f"{side}Leg", (0.0, -1.0, 0.0)),
        ]
    return joints_of(spec)


def _zeggs(root: Path) -> None:
    """`clean/` as the README of ubisoft/ubisoft-laforge-ZeroEGGS names it (067_Speech_2_x_1_0.{wav,bvh});
    60 fps BVH (its data_pipeline.py asserts 60); 48 kHz stereo audio is this test's choice (not published)."""
    for take in ("001_Neutral_0_x_1_0", "002_Neutral_1_x_1_0"):
        _wav(root / "data" / "clean" / f"{take}.wav", 48_000, channels=2)
        _bvh(root / "data" / "clean" / f"{take}.bvh", _zeggs_joints(), 60.0)


def test_zeggs_skeleton_has_the_published_75_bones() -> None:
    joints = _zeggs_joints()
    assert len(joints) == 75 and len({j.name for j in joints}) == 75
    names = [j.name for j in joints]
    assert names[:13] == [*TRINITY_JOINT_NAMES[:8], "HeadEnd", *TRINITY_JOINT_NAMES[8:12]]  # Trinity's, + HeadEnd
    assert names[33:35] == ["RightForeArmEnd", "RightArmEnd"] and names[-1] == "LeftUpLegEnd"
    assert [joints[i].parent_index for i in (9, 33, 34, 61, 66, 67)] == [4, 12, 11, 0, 63, 62]  # as published


def _generic(root: Path) -> None:
    _wav(root / "speech" / "talk_a.flac", 22_050)
    _bvh(root / "mocap" / "talk_a.bvh", trinity_joints(), 25.0)
    _wav(root / "speech" / "talk_b.flac", 22_050)
    _bvh(root / "mocap" / "talk_b.bvh", trinity_joints(), 25.0, seconds=SECONDS - 2 / 25.0)  # 2 frames short


LAYOUT_CASES = [
    ("genea2020", _genea2020, ["Recording_001", "Recording_002"], "trinity46"),
    ("genea2022", _genea2022, ["trn_2022_v1_000", "val_2022_v1_000"], "twh"),
    ("genea2023", _genea2023, ["trn_2023_v0_000_main-agent", "trn_2023_v0_001_main-agent"], "twh"),
    ("beat", _beat, ["1_wayne_0_1_1", "1_wayne_0_2_2"], "trinity46"),
    ("zeggs", _zeggs, ["001_Neutral_0_x_1_0", "002_Neutral_1_x_1_0"], "trinity46"),
    ("generic", _generic, ["talk_a", "talk_b"], "trinity46"),
]


@pytest.mark.parametrize(("layout", "build", "names", "mapping"), LAYOUT_CASES, ids=[c[0] for c in LAYOUT_CASES])
def test_layout_is_recognised_and_its_takes_load_at_the_model_rate(
    tmp_path: Path, layout: str, build, names: list[str], mapping: str
) -> None:
    build(tmp_path)
    assert scan_folder(tmp_path).layout == layout
    pairs = discover_pairs(tmp_path)
    assert [p.name for p in pairs] == names
    loaded = load_takes(pairs, RECIPE, fps=float(RECIPE.fps), progress=False)
    assert not loaded.rejected and len(loaded.takes) == 2
    for take in loaded.takes:
        assert abs(take.n_frames - SECONDS * RECIPE.fps) <= 2  # any BVH fps and audio rate -> 20 fps
        assert take.features.shape == (take.n_frames, RECIPE.n_features) and np.isfinite(take.features).all()
        assert find_mapping(take.joint_names).name == mapping


def test_genea2023_uses_the_main_agent_only(tmp_path: Path) -> None:
    _genea2023(tmp_path)
    assert all("interloctr" not in str(p.audio_path) + str(p.bvh_path) for p in discover_pairs(tmp_path))


def test_twh_mapping_reads_the_shoulder_joint_not_the_clavicle(tmp_path: Path) -> None:
    bound = find_mapping([j.name for j in _twh_joints()])
    assert (bound.right.shoulder, bound.right.elbow, bound.right.wrist) == ("b_r_arm", "b_r_forearm", "b_r_wrist")
    assert (bound.hips, bound.spine_upper, bound.head) == ("b_root", "b_spine3", "b_head")


def test_a_malformed_bvh_in_a_dataset_is_an_error_naming_the_file(tmp_path: Path) -> None:
    _genea2020(tmp_path)
    broken = tmp_path / "Motion" / "Recording_002.bvh"
    broken.write_text("HIERARCHY\nROOT Hips\n{\n")
    with pytest.raises(GestureRobotError, match="Recording_002.bvh"):
        load_takes(discover_pairs(tmp_path), RECIPE, progress=False)


@pytest.mark.slow
def test_train_and_evaluate_read_a_genea2023_folder_and_the_model_maps_onto_the_robot(tmp_path: Path) -> None:
    from train_helpers import run_train

    from gesture_robot.cli import main
    from gesture_robot.model.gesture_model import GestureModel

    corpus = tmp_path / "genea2023_dataset"
    for number in range(4):
        for agent in ("main-agent", "interloctr"):
            take = f"trn_2023_v0_{number:03d}_{agent}"
            _wav(corpus / "trn" / agent / "wav" / f"{take}.wav", 44_100, seconds=2.0)
            _bvh(corpus / "trn" / agent / "bvh" / f"{take}.bvh", _twh_joints(), 30.0, seconds=2.0)
    model_path = tmp_path / "twh.pt"
    network = dict(recipe="mfcc", past_frames=3, future_frames=2, frame_widths=(16,), gru_units=8)
    run = dict(speech_epochs=1, split=(2, 1, 1), threads=1, progress=False, augment=False)
    assert run_train(corpus, model_path, stage="baseline", **network, **run) == 0
    model = GestureModel.load(model_path)
    assert model.joint_names[:2] == ("body_world", "b_root")
    assert find_mapping(model.joint_names).name == "twh"
    assert main(["-q", "evaluate", str(corpus), "--model", str(model_path), "-o", str(tmp_path / "table.csv")]) == 0
    assert (tmp_path / "table.csv").read_text().count("\n") >= 2
