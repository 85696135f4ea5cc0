"""A model carries its training data's skeleton neutral (retarget/neutral.py, `PROVENANCE_KEY`).

`gesture-robot train` measures the neutral of the training split's motion (lean, head tilt, head
spread and every limb's reach) and stores it in the checkpoint; every retargeter made for the model
(`Retargeter.for_model`, the runtime's `make_retargeter`) takes it before the mapping file's table
and the mean pose. There is no Talking With Hands motion on this machine, so a small GENEA 2023
folder is written here in the TWH skeleton (its bone names; BVH at 30 fps) whose speaker moves as
motion capture does and as no mapping's table knows: the head 22 deg forward nodding +-14 deg, the
spine 8 deg back, the upper arms swinging from near the horizontal to hanging and from 20 deg back
to 70 deg forward, the elbows bending 20-130 deg. Read through the mean pose alone (lean and tilt,
what such a model had before), OP3's elbows sit within 0.01 rad of their limits in about 27-29 % of
the frames; through the stored neutral no joint of any shipped robot does in more than 2 %.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from test_dataset_layouts import _wav, joints_of

from gesture_robot.description import load_robot
from gesture_robot.errors import ConfigError
from gesture_robot.motion.bvh import BvhFile, BvhJoint
from gesture_robot.motion.bvh_write import write_bvh
from gesture_robot.retarget import MAPPINGS, Retargeter, find_mapping
from gesture_robot.retarget.neutral import LIMBS, PROVENANCE_KEY, neutral_from_table, stored_neutral
from gesture_robot.retarget.neutral_fit import neutral_from_motion
from gesture_robot.retarget.quality import at_limit_share

BODIES = ("nao_sim", "op3", "poppy_torso")
BVH_FPS = 30.0
TAKES, SECONDS = 4, 6.0


def _twh_skeleton() -> tuple[BvhJoint, ...]:
    """The Talking With Hands bones the mapping reads (and the clavicles and twist bones between),
    in hierarchy order, at rest in a T-pose: Y up, the speaker's left +X, facing +Z."""
    spec: list[tuple[str, str | None, tuple[float, float, float]]] = [("body_world", None, (0.0, 0.0, 0.0))]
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


def _take(joints: tuple[BvhJoint, ...], phase: float) -> np.ndarray:
    """(N, C) channel values of one take (degrees; rotations Z, X, Y intrinsic, as the joints list them)."""
    times = np.arange(int(round(SECONDS * BVH_FPS))) / BVH_FPS
    frames = np.zeros((times.size, sum(len(j.channels) for j in joints)))
    column = {j.name: {c[0]: j.first_channel + k for k, c in enumerate(j.channels)} for j in joints}

    def wave(hz: float, shift: float = 0.0) -> np.ndarray:
        return np.sin(2.0 * math.pi * hz * times + phase + shift)

    frames[:, column["b_neck0"]["X"]] = 22.0 + 14.0 * wave(0.45)  # the head forward, nodding
    frames[:, column["b_neck0"]["Z"]] = 6.0 * wave(0.3, 1.0)
    frames[:, column["b_root"]["X"]] = -8.0 + 3.0 * wave(0.2)  # the spine leaning back
    for side, sign, shift in (("r", 1.0, 0.0), ("l", -1.0, 1.7)):
        # Z lowers the T-pose arm (90: hanging), Y swings it forward; the elbow bends about its Y.
        frames[:, column[f"b_{side}_arm"]["Z"]] = sign * (62.0 + 25.0 * wave(0.37, shift))
        frames[:, column[f"b_{side}_arm"]["Y"]] = sign * (25.0 + 45.0 * wave(0.23, shift + 0.5))
        frames[:, column[f"b_{side}_forearm"]["Y"]] = sign * (75.0 + 55.0 * wave(0.61, shift + 1.1))
    return frames


def _write_corpus(root: Path) -> None:
    """A GENEA 2023 folder (main agent and interlocutor) of `TAKES` takes in the TWH skeleton."""
    joints = _twh_skeleton()
    for k in range(TAKES):
        for agent in ("main-agent", "interloctr"):
            take = f"trn_2023_v0_{k:03d}_{agent}"
            _wav(root / "trn" / agent / "wav" / f"{take}.wav", 16_000, seconds=SECONDS)
            bvh = root / "trn" / agent / "bvh" / f"{take}.bvh"
            bvh.parent.mkdir(parents=True, exist_ok=True)
            write_bvh(bvh, BvhFile(joints=joints, frames=_take(joints, 0.9 * k), frame_time_s=1.0 / BVH_FPS))


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory):
    """(the model trained on the TWH-layout folder, its training split's motion (T, J, 3))."""
    from gesture_robot.model import load_model
    from gesture_robot.model.train import train
    from gesture_robot.model.train_options import TrainOptions

    root = tmp_path_factory.mktemp("twh_mocap")
    _write_corpus(root / "genea2023")
    network = dict(recipe="mfcc", past_frames=3, future_frames=2, frame_widths=(16,), gru_units=8, stage="baseline")
    run = dict(speech_epochs=1, split=(2, 1, 1), threads=1, progress=False, augment=False)
    result = train(TrainOptions(dataset=root / "genea2023", output=root / "twh.pt", **network, **run))
    assert result.model_path is not None
    positions = np.concatenate([t.positions for t in result.dataset.train]).astype(np.float64)
    return load_model(str(result.model_path)), positions


def test_training_stores_the_training_splits_whole_neutral(trained) -> None:
    model, positions = trained
    table = stored_neutral(model.provenance)
    neutral = neutral_from_table(json.loads(json.dumps(table)), None)
    assert {s.limb for s in neutral.limbs} == set(LIMBS) and neutral.head_spread_rad is not None
    assert "genea2023" in neutral.source and f"{positions.shape[0]} frames" in neutral.source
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


def test_retargeting_through_the_models_neutral_stays_off_every_robots_limits(trained) -> None:
    """<= 2 % of frames per joint within 0.01 rad of a hard limit on every shipped robot; through the
    mean pose alone (what a model without a stored neutral gets), more on at least one."""
    model, positions = trained
    worst_before, worst_after = {}, {}
    for name in BODIES:
        robot = load_robot(name)
        before = _near_limit_shares(
            Retargeter.for_skeleton(robot, model.joint_names, neutral_pose=model.mean_pose), positions
        )
        after = _near_limit_shares(Retargeter.for_model(robot, model), positions)
        worst_before[name], worst_after[name] = (
            max(before.items(), key=lambda i: i[1]),
            max(after.items(), key=lambda i: i[1]),
        )
    assert all(share <= 0.02 for _, share in worst_after.values()), worst_after
    assert any(share > 0.02 for _, share in worst_before.values()), worst_before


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
