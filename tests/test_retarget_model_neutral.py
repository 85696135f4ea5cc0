"""A model carries its training data's skeleton neutral (retarget/neutral.py, `PROVENANCE_KEY`).

`gesture-robot train` measures the neutral of the training split's motion (lean, head tilt, head
spread and every limb's reach) and stores it in the checkpoint; every retargeter made for the model
(`Retargeter.for_model`, the runtime's `make_retargeter`) takes it before the mapping file's table
and the mean pose. There is no real motion capture on this machine, so a small dataset is written
here in each supported skeleton that has no table of its own, as its dataset ships it: a GENEA 2023
folder in the Talking With Hands skeleton (`twh`: its bone names, BVH at 30 fps) and a folder of
audio + BVH pairs in Takeuchi et al.'s Perception Neuron skeleton (`takeuchi64`, the generic layout
`train` reads it as). In both the speaker moves as motion capture does and as no mapping's table
knows: the head 22 deg forward nodding +-14 deg, the spine 8 deg back, the upper arms swinging from
near the horizontal to hanging and from 20 deg back to 70 deg forward, the elbows bending 20-130 deg.
Read through the mean pose alone (lean and tilt, what such a model had before), OP3's elbows sit
within 0.01 rad of their limits in about a quarter of the frames; through the stored neutral no
joint of any shipped robot does in more than 2 %, in both skeletons and, not by luck of the split,
through the neutral of every two-and-two split of the four takes.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_dataset_layouts import _wav, joints_of

from gesture_robot.description import load_robot
from gesture_robot.errors import ConfigError
from gesture_robot.motion.bvh import BvhFile, BvhJoint
from gesture_robot.motion.bvh_write import write_bvh
from gesture_robot.motion.dataset import load_motion, scan_folder
from gesture_robot.motion.rotations import euler_to_matrices
from gesture_robot.retarget import MAPPINGS, Retargeter, find_mapping
from gesture_robot.retarget.neutral import LIMBS, PROVENANCE_KEY, neutral_from_table, stored_neutral
from gesture_robot.retarget.neutral_fit import neutral_from_motion
from gesture_robot.retarget.quality import at_limit_share

BODIES = ("nao_sim", "op3", "poppy_torso")
TAKES, SECONDS, AUDIO_RATE = 4, 6.0, 16_000
Spec = list[tuple[str, str | None, tuple[float, float, float]]]


def _twh_skeleton() -> tuple[BvhJoint, ...]:
    """The Talking With Hands bones the mapping reads (and the clavicles and twist bones between),
    in hierarchy order, at rest in a T-pose: Y up, the speaker's left +X, facing +Z."""
    spec: Spec = [("body_world", None, (0.0, 0.0, 0.0))]
    parent = "body_world"
    for name, length in (("b_root", 95.0), ("b_spine0", 8.0), ("b_spine1", 10.0), ("b_spine2", 10.0)):
        spec.append((name, parent, (0.0, length, 0.0)))
        parent = name
    for name, length in (("b_spine3", 10.0), ("b_neck0", 12.0), ("b_head", 10.0)):
        spec.append((name, parent, (0.0, length, 0.0)))
        parent = name
    for side, sign in (("r", -1.0), ("l", 1.0)):
        bones = [("shoulder", "b_spine3", (sign * 4.0, 8.0, 0.0)), ("arm", "shoulder", (sign * 14.0, 0.0, 0.0))]
        bones += [("arm_twist", "arm", (sign * 14.0, 0.0, 0.0)), ("forearm", "arm_twist", (sign * 14.0, 0.0, 0.0))]
        bones += [
            ("wrist_twist", "forearm", (sign * 12.0, 0.0, 0.0)),
            ("wrist", "wrist_twist", (sign * 12.0, 0.0, 0.0)),
        ]
        spec += [(f"b_{side}_{b}", p if p.startswith("b_") else f"b_{side}_{p}", o) for b, p, o in bones]
    return joints_of(spec)


def _chain(spec: Spec, parent: str, bones: list[tuple[str, tuple[float, float, float]]]) -> None:
    for name, offset in bones:
        spec.append((name, parent, offset))
        parent = name


#: Perception Neuron's rotation order: Axis Neuron, the suit's software, writes every joint's rotation
#: channels "Yrotation Xrotation Zrotation" (a BVH header it streams, seen in public code with the
#: project's search tool).
AXIS_NEURON_ROTATIONS = ("Yrotation", "Xrotation", "Zrotation")


def _takeuchi_skeleton() -> tuple[BvhJoint, ...]:
    """Takeuchi et al.'s Perception Neuron bones as `mappings/takeuchi64.toml` and test_retarget_mapping
    name them (legs, Spine..Spine2, Neck, Neck1, Head, each hand's palm bones `RightInHandIndex` ...),
    in hierarchy order, T-pose as the TWH one (Y up, left +X, facing +Z); bone lengths in cm near
    Axis Neuron's default actor (upper arm 29, forearm 28)."""
    spec: Spec = [("Hips", None, (0.0, 100.0, 0.0))]
    for side, sign in (("Right", -1.0), ("Left", 1.0)):
        leg = [(f"{side}UpLeg", (sign * 11.0, -2.0, 0.0)), (f"{side}Leg", (0.0, -48.0, 0.0))]
        _chain(spec, "Hips", leg + [(f"{side}Foot", (0.0, -48.0, 0.0))])
    _chain(spec, "Hips", [("Spine", (0.0, 16.0, 0.0)), ("Spine1", (0.0, 11.0, 0.0)), ("Spine2", (0.0, 12.0, 0.0))])
    _chain(spec, "Spine2", [("Neck", (0.0, 19.0, 0.0)), ("Neck1", (0.0, 4.0, 0.0)), ("Head", (0.0, 5.0, 0.0))])
    for side, sign in (("Right", -1.0), ("Left", 1.0)):
        arm = [(f"{side}Shoulder", (sign * 3.5, 8.0, 0.0)), (f"{side}Arm", (sign * 14.0, 0.0, 0.0))]
        arm += [(f"{side}ForeArm", (sign * 29.0, 0.0, 0.0)), (f"{side}Hand", (sign * 28.0, 0.0, 0.0))]
        _chain(spec, "Spine2", arm)
        thumb = [(f"{side}HandThumb{k}", (sign * 3.0, 0.0, 3.0 if k == 1 else 0.0)) for k in (1, 2, 3)]
        _chain(spec, f"{side}Hand", thumb)
        for finger, across in (("Index", 2.0), ("Middle", 0.7), ("Ring", -0.5), ("Pinky", -1.5)):
            palm = [(f"{side}InHand{finger}", (sign * 3.5, 0.5, across))]
            bones = [(f"{side}Hand{finger}{k}", (sign * (5.5 if k == 1 else 3.0), 0.0, 0.0)) for k in (1, 2, 3)]
            _chain(spec, f"{side}Hand", palm + bones)
    return joints_of(spec, ("Xposition", "Yposition", "Zposition", *AXIS_NEURON_ROTATIONS), AXIS_NEURON_ROTATIONS)


@dataclass(frozen=True)
class Skeleton:
    """A supported skeleton as its dataset ships it, and which of its bones the speaker moves."""

    mapping: str  # the shipped mapping `find_mapping` binds to it
    layout: str  # what `dataset.scan_folder` recognises its folder (named `mapping` here) as
    joints: tuple[BvhJoint, ...]
    bvh_fps: float
    #: Take k's (audio, BVH) paths under the dataset folder (GENEA 2023: the interlocutor's too).
    take_files: Callable[[int], list[tuple[str, str]]]
    lean: str  # its X rotation leans the spine back
    nod: str  # its X rotation tilts the head forward, Z sideways
    arm: str  # "{side}": its Z lowers the T-pose arm, its Y swings it forward
    forearm: str  # "{side}": its Y bends the elbow
    sides: tuple[str, str]  # (right, left) as the names spell them


def _genea2023_files(k: int) -> list[tuple[str, str]]:
    takes = [(agent, f"trn_2023_v0_{k:03d}_{agent}") for agent in ("main-agent", "interloctr")]
    return [(f"trn/{agent}/wav/{take}.wav", f"trn/{agent}/bvh/{take}.bvh") for agent, take in takes]


TWH = Skeleton(
    "twh", "genea2023", _twh_skeleton(), 30.0, _genea2023_files,
    "b_root", "b_neck0", "b_{side}_arm", "b_{side}_forearm", ("r", "l"),
)  # fmt: skip
#: Takeuchi et al. (2017) stored each sentence's speech as mp3 beside its BVH (the paper's abstract);
#: the BVH rate (60 fps) is this test's choice, `train` resamples any.
TAKEUCHI = Skeleton(
    "takeuchi64", "generic", _takeuchi_skeleton(), 60.0, lambda k: [(f"{k:03d}.mp3", f"{k:03d}.bvh")],
    "Hips", "Neck", "{side}Arm", "{side}ForeArm", ("Right", "Left"),
)  # fmt: skip
SKELETONS = [pytest.param(TWH, id="twh"), pytest.param(TAKEUCHI, id="takeuchi64")]


def _rotate(frames: np.ndarray, joint: BvhJoint, zxy_deg: np.ndarray) -> None:
    """Set `joint`'s rotation channels to the rotation Rz Rx Ry of `zxy_deg` (N, 3), in its own order."""
    matrices = euler_to_matrices(zxy_deg, "ZXY")
    angles = Rotation.from_matrix(matrices).as_euler(joint.rotation_axes, degrees=True)
    columns = [joint.first_channel + k for k, c in enumerate(joint.channels) if c.endswith("rotation")]
    frames[:, columns] = angles


def _take(skeleton: Skeleton, phase: float) -> np.ndarray:
    """(N, C) channel values of one take: the same motion in every skeleton."""
    times = np.arange(int(round(SECONDS * skeleton.bvh_fps))) / skeleton.bvh_fps
    joints = {j.name: j for j in skeleton.joints}
    frames = np.zeros((times.size, sum(len(j.channels) for j in skeleton.joints)))

    def wave(hz: float, shift: float = 0.0) -> np.ndarray:
        return np.sin(2.0 * math.pi * hz * times + phase + shift)

    def rotate(bone: str, z: np.ndarray | float = 0.0, x: np.ndarray | float = 0.0, y: np.ndarray | float = 0.0):
        _rotate(frames, joints[bone], np.stack([np.broadcast_to(a, times.shape) for a in (z, x, y)], axis=1))

    rotate(skeleton.nod, z=6.0 * wave(0.3, 1.0), x=22.0 + 14.0 * wave(0.45))  # the head forward, nodding
    rotate(skeleton.lean, x=-8.0 + 3.0 * wave(0.2))  # the spine leaning back
    for side, sign, shift in zip(skeleton.sides, (1.0, -1.0), (0.0, 1.7)):
        # Z lowers the T-pose arm (90: hanging), Y swings it forward; the elbow bends about its Y.
        z, y = sign * (62.0 + 25.0 * wave(0.37, shift)), sign * (25.0 + 45.0 * wave(0.23, shift + 0.5))
        rotate(skeleton.arm.format(side=side), z=z, y=y)
        rotate(skeleton.forearm.format(side=side), y=sign * (75.0 + 55.0 * wave(0.61, shift + 1.1)))
    return frames


def _write_corpus(folder: Path, skeleton: Skeleton) -> None:
    """`TAKES` takes of speech and motion in `skeleton`, laid out as its dataset ships them."""
    for k in range(TAKES):
        for audio, bvh in skeleton.take_files(k):
            _wav(folder / audio, AUDIO_RATE, seconds=SECONDS)
            (folder / bvh).parent.mkdir(parents=True, exist_ok=True)
            frames = _take(skeleton, 0.9 * k)
            write_bvh(folder / bvh, BvhFile(joints=skeleton.joints, frames=frames, frame_time_s=1.0 / skeleton.bvh_fps))


@pytest.fixture(scope="module")
def training(tmp_path_factory: pytest.TempPathFactory):
    """skeleton -> (the model trained on its folder, its training split's motion (T, J, 3)); each
    skeleton trained once in this module (the first training pays ~11 s of imports, the next ~2 s)."""
    from gesture_robot.model import load_model
    from gesture_robot.model.train import train
    from gesture_robot.model.train_options import TrainOptions

    done: dict[str, tuple] = {}

    def trained_on(skeleton: Skeleton):
        if skeleton.mapping not in done:
            folder = tmp_path_factory.mktemp("corpus") / skeleton.mapping
            _write_corpus(folder, skeleton)
            assert scan_folder(folder).layout == skeleton.layout
            network = dict(recipe="mfcc", past_frames=3, future_frames=2, frame_widths=(16,), gru_units=8)
            run = dict(speech_epochs=1, split=(2, 1, 1), threads=1, progress=False, augment=False)
            options = TrainOptions(dataset=folder, output=folder.parent / "m.pt", stage="baseline", **network, **run)
            result = train(options)
            assert result.model_path is not None
            positions = np.concatenate([t.positions for t in result.dataset.train]).astype(np.float64)
            done[skeleton.mapping] = load_model(str(result.model_path)), positions
        return done[skeleton.mapping]

    return trained_on


@pytest.fixture(scope="module")
def trained(training):
    """The TWH model and its training motion, for the tests one skeleton answers for all."""
    return training(TWH)


@pytest.mark.parametrize("skeleton", SKELETONS)
def test_training_stores_the_training_splits_whole_neutral(training, skeleton: Skeleton) -> None:
    model, positions = training(skeleton)
    assert find_mapping(model.joint_names).name == skeleton.mapping
    table = stored_neutral(model.provenance)
    neutral = neutral_from_table(json.loads(json.dumps(table)), None)
    assert {s.limb for s in neutral.limbs} == set(LIMBS) and neutral.head_spread_rad is not None
    assert neutral.source.startswith(f"{skeleton.mapping}: ") and f"{positions.shape[0]} frames" in neutral.source
    assert neutral == neutral_from_motion(find_mapping(model.joint_names), positions, neutral.source)
    # The speaker's own rest, which no mapping table knows: the head well forward, the spine back.
    assert neutral.head_tilt_rad[0] > 0.2 and neutral.spine_lean_rad[0] < -0.1


def test_a_long_training_split_is_read_one_frame_in_k(trained, monkeypatch) -> None:
    """Past `TRAINING_FRAMES` the neutral is measured on frames evenly spread over the split, and says so."""
    from gesture_robot.retarget import neutral_fit

    model, positions = trained
    monkeypatch.setattr(neutral_fit, "TRAINING_FRAMES", 100)
    table = neutral_fit.training_neutral(model.joint_names, [positions[:150], positions[150:]], "genea2023")
    assert (
        table is not None
        and table["source"]
        == f"genea2023: the training split's {positions.shape[0]} frames, 1 in 3 read (gesture-robot train)"
    )
    assert neutral_from_table(table, None) == neutral_from_motion(
        find_mapping(model.joint_names), positions[::3], table["source"]
    )


def _near_limit_shares(retargeter: Retargeter, positions: np.ndarray) -> dict[str, float]:
    shares = at_limit_share(retargeter, retargeter.sequence(positions)[0])
    return dict(zip(retargeter.robot.joint_names, shares.tolist()))


Worst = dict[str, tuple[str, float]]


@pytest.fixture(scope="module")
def worst_shares(training):
    """skeleton -> per robot its worst joint and share through the mean pose alone (what a model
    without a stored neutral gets) and through the model's stored neutral; each measured once."""
    done: dict[str, tuple[Worst, Worst]] = {}

    def measured(skeleton: Skeleton) -> tuple[Worst, Worst]:
        if skeleton.mapping not in done:
            model, positions = training(skeleton)
            before, after = {}, {}
            for name in BODIES:
                robot = load_robot(name)
                mean_pose = Retargeter.for_skeleton(robot, model.joint_names, neutral_pose=model.mean_pose)
                before[name] = max(_near_limit_shares(mean_pose, positions).items(), key=lambda i: i[1])
                after[name] = max(
                    _near_limit_shares(Retargeter.for_model(robot, model), positions).items(), key=lambda i: i[1]
                )
            done[skeleton.mapping] = before, after
        return done[skeleton.mapping]

    return measured


@pytest.mark.parametrize("skeleton", SKELETONS)
def test_retargeting_through_the_models_neutral_stays_off_every_robots_limits(worst_shares, skeleton: Skeleton) -> None:
    """<= 2 % of frames per joint within 0.01 rad of a hard limit on every shipped robot."""
    before, after = worst_shares(skeleton)
    assert all(share <= 0.02 for _, share in after.values()), (after, "mean pose only:", before)


@pytest.fixture(scope="module")
def twh_takes(trained, tmp_path_factory: pytest.TempPathFactory) -> tuple[list[np.ndarray], tuple[str, ...]]:
    """The TWH corpus's takes (T, J, 3) at the model's rate, read as training reads them, and the joint names."""
    model, _ = trained
    folder = tmp_path_factory.mktemp("twh_takes")
    takes = []
    for k in range(TAKES):
        path = folder / f"{k}.bvh"
        write_bvh(path, BvhFile(joints=TWH.joints, frames=_take(TWH, 0.9 * k), frame_time_s=1.0 / TWH.bvh_fps))
        positions, names, _ = load_motion(path, fps=model.fps)
        takes.append(positions)
    return takes, names


@pytest.mark.parametrize("pair", list(itertools.combinations(range(TAKES), 2)), ids=lambda p: f"takes{p[0]}{p[1]}")
def test_every_two_and_two_split_stays_off_every_robots_limits(twh_takes, pair: tuple[int, int]) -> None:
    """Not luck of the split: through the neutral of any two of the four takes, their motion keeps every
    joint of every shipped robot within 0.01 rad of a limit in <= 2 % of frames (OP3's elbows are what
    fails: before limb_range walked each forearm from its upper arm held at its reach and walked the
    elbow's other bend bent, not pressed at straight, OP3's l_el at its limit in 3.3-5.8 % on four of the six)."""
    takes, names = twh_takes
    positions = np.concatenate([takes[k] for k in pair])
    neutral = neutral_from_motion(find_mapping(names), positions, f"takes {pair}")
    for body in BODIES:
        retargeter = Retargeter.for_skeleton(load_robot(body), names, dataset_neutral=neutral.as_table())
        shares = _near_limit_shares(retargeter, positions)
        assert max(shares.values()) <= 0.02, (body, {j: s for j, s in shares.items() if s > 0.0})


@pytest.mark.parametrize("skeleton", SKELETONS)
def test_through_the_mean_pose_alone_a_robot_sits_on_its_limits(worst_shares, skeleton: Skeleton) -> None:
    """What the stored neutral is for, in each skeleton: through the mean pose alone more than 2 % of
    the frames sit at a limit on some robot; through the stored neutral no robot's worst joint more,
    and the worst of all less than half as often."""
    before, after = worst_shares(skeleton)
    assert any(share > 0.02 for _, share in before.values()), before
    assert all(after[name][1] <= before[name][1] for name in BODIES), (after, "mean pose only:", before)
    assert max(s for _, s in after.values()) < max(s for _, s in before.values()) / 2, (after, before)


def test_the_runtime_retargeter_takes_the_stored_neutral_first(trained) -> None:
    """`make_retargeter` (daemon, say, the offline player) with the model's stored table: that neutral,
    not the mean pose's, and not the mapping's where a mapping has one (trinity46)."""
    from gesture_robot.runtime.wiring import make_retargeter

    model, _ = trained
    robot = load_robot("nao_sim")
    table = stored_neutral(model.provenance)
    made = make_retargeter(robot, tuple(model.joint_names), model.mean_pose, table).mapping.neutral
    assert made == neutral_from_table(table, None)
    trinity = MAPPINGS["trinity46"]
    assert trinity.joint_names is not None and trinity.neutral is not None
    over_table = make_retargeter(robot, trinity.joint_names, None, trinity.neutral.as_table() | {"source": "x"})
    assert over_table.mapping.neutral == replace(trinity.neutral, source="x")


def _user_model(names: tuple[str, ...], table: object):
    """A real model on the skeleton `names` (random weights) whose provenance stores `table`."""
    from model_helpers import random_gesture_model

    from gesture_robot.audio import RECIPES
    from gesture_robot.model.skeleton import Skeleton

    model = random_gesture_model(RECIPES["mfcc"], Skeleton("twh_user", names))
    model.provenance = {PROVENANCE_KEY: table}
    return model


def test_two_models_of_one_skeleton_with_other_neutrals_do_not_share_limb_scales(trained) -> None:
    """The limb-range calibration (and its cache, `limb_range_cache.calibration_key`) is keyed by the limb
    spreads of the neutral the retargeter uses: one key would give both models the same scales."""
    model, positions = trained
    names = tuple(model.joint_names)
    third = neutral_from_motion(find_mapping(names), positions[: positions.shape[0] // 3], "its first third")
    robot = load_robot("op3")
    first = Retargeter.for_model(robot, _user_model(names, stored_neutral(model.provenance)))
    second = Retargeter.for_model(robot, _user_model(names, third.as_table()))
    again = Retargeter.for_model(robot, _user_model(names, third.as_table()))
    assert first.limb_ranges is not None and second.limb_ranges is not None and again.limb_ranges is not None
    assert first.limb_ranges.scales != second.limb_ranges.scales == again.limb_ranges.scales


@pytest.mark.parametrize(
    ("table", "key"),
    [(["not", "a", "table"], "'skeleton_neutral'"), ("mutate", "'skeleton_neutral.head_tilt_rad'")],
)
def test_a_bad_stored_neutral_is_one_line_naming_the_key_and_the_fix(trained, table, key) -> None:
    model, _ = trained
    if table == "mutate":
        table = stored_neutral(model.provenance) | {"head_tilt_rad": "forward"}
    with pytest.raises(ConfigError) as raised:
        Retargeter.for_model(load_robot("nao_sim"), _user_model(tuple(model.joint_names), table))
    message = str(raised.value)
    assert key in message and "gesture-robot train" in message and "\n" not in message


@pytest.mark.parametrize("name", ["demo_model", "iva19_trinity"])
def test_shipped_models_store_none_and_retarget_as_before(name: str, published_speech_motion) -> None:
    """The shipped models were made before neutrals were stored: their retargeter is the mapping's,
    bit for bit what `for_skeleton` with the mean pose gave them."""
    from gesture_robot.model import load_model

    model = load_model(name)
    assert stored_neutral(model.provenance) is None
    positions = np.array(published_speech_motion[0][:200])
    for body in BODIES:
        robot = load_robot(body)
        through_model = Retargeter.for_model(robot, model)
        as_before = Retargeter.for_skeleton(robot, model.joint_names, neutral_pose=model.mean_pose)
        assert through_model.mapping == as_before.mapping == MAPPINGS["trinity46"].bind(model.joint_names)
        assert np.array_equal(through_model.sequence(positions)[0], as_before.sequence(positions)[0])
