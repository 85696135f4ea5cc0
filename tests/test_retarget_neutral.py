"""A skeleton's neutral (retarget/neutral.py): its usual lean and head tilt are the robot's rest.

There is no real motion capture on this machine, so the Talking With Hands case is made: the
published model's motion for recorded speech (alsa-utils' voice prompts), renamed into the TWH
layout (GENEA 2022/2023 bone names, as `train` reads them) and given a rest pose of its own, as a
real skeleton has: the head 25 deg further forward, hips -> upper spine leaning 10 deg back, and
a head nodding +-0.3 rad as real speakers' do (the model's own head moves little). Calibrated from
that motion's own statistics, no joint of any shipped robot sits within 0.01 rad of a hard limit
in more than 2 % of frames; read as it is, the head is pinned to its limit.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gesture_robot.description import load_robot
from gesture_robot.errors import ConfigError
from gesture_robot.retarget import MAPPINGS, Retargeter, find_mapping
from gesture_robot.retarget.ik import torso_axes
from gesture_robot.retarget.mapping import load_mapping_file
from gesture_robot.retarget.neutral import PROVENANCE_KEY
from gesture_robot.retarget.neutral_fit import neutral_from_motion
from gesture_robot.retarget.quality import at_limit_share

BODIES = ("nao_sim", "op3", "poppy_torso")
SPEECH = sorted(p for p in Path("/usr/share/sounds/alsa").glob("*.wav") if p.stem != "Noise")[:4]
TRINITY_TO_TWH = {"Hips": "b_root", "Spine": "b_spine0", "Spine1": "b_spine1", "Spine2": "b_spine2"}
TRINITY_TO_TWH |= {"Spine3": "b_spine3", "Neck": "b_neck0", "Head": "b_head"}
for _side, _s in (("Left", "l"), ("Right", "r")):
    TRINITY_TO_TWH |= {
        f"{_side}Shoulder": f"b_{_s}_shoulder",
        f"{_side}Arm": f"b_{_s}_arm",
        f"{_side}ForeArm": f"b_{_s}_forearm",
        f"{_side}Hand": f"b_{_s}_wrist",
    }


def _turn(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: v (3,) turned about the unit `axis` by `angle`."""
    return v * math.cos(angle) + np.cross(axis, v) * math.sin(angle) + axis * (axis @ v) * (1 - math.cos(angle))


@pytest.fixture(scope="module")
def twh_motion(published_speech_motion) -> tuple[np.ndarray, tuple[str, ...]]:
    """(T, J, 3) the published model's motion for recorded speech, in the TWH layout with its own rest pose."""
    trinity, joint_names, fps = published_speech_motion
    rows = {name: i for i, name in enumerate(joint_names)}
    names = tuple(TRINITY_TO_TWH.values())
    twh = trinity[:, [rows[n] for n in TRINITY_TO_TWH]]
    at = {name: i for i, name in enumerate(names)}
    for t, pose in enumerate(twh):
        forward, left, _ = (
            np.array(a)
            for a in torso_axes(*(pose[at[n]].tolist() for n in ("b_root", "b_spine3", "b_l_arm", "b_r_arm")))
        )
        neck = pose[at["b_neck0"]]
        nod = 0.3 * math.sin(2 * math.pi * 0.4 * t / fps)
        # A turn about the left axis by a positive angle takes up towards forward: the head tilts forward.
        pose[at["b_head"]] = neck + _turn(pose[at["b_head"]] - neck, left, math.radians(25.0) + nod)
        spine = pose[at["b_spine3"]] - pose[at["b_root"]]
        pose[at["b_root"]] += forward * float(np.linalg.norm(spine)) * math.tan(math.radians(10.0))
    return twh, names


@pytest.mark.parametrize("name", BODIES)
def test_real_motion_calibrated_from_its_own_statistics_stays_off_the_limits(name: str, twh_motion) -> None:
    positions, names = twh_motion
    mapping = find_mapping(names)
    assert mapping.name == "twh"
    calibrated = mapping.with_neutral(neutral_from_motion(mapping, positions, "the test's TWH-layout motion"))
    robot = load_robot(name)
    retargeter = Retargeter(robot, calibrated)
    angles, _ = retargeter.sequence(positions)
    at_limit = at_limit_share(retargeter, angles)
    assert at_limit.max() <= 0.02, dict(zip(robot.joint_names, at_limit.round(3)))


def test_read_as_it_is_the_tilted_head_sits_at_its_limit(twh_motion) -> None:
    positions, names = twh_motion
    robot = load_robot("nao_sim")
    retargeter = Retargeter(robot, find_mapping(names).with_neutral(None))
    angles, _ = retargeter.sequence(positions)
    assert at_limit_share(retargeter, angles)[robot.index("HeadPitch")] > 0.3


def test_the_neutral_found_is_the_rest_pose_put_in(twh_motion) -> None:
    positions, names = twh_motion
    mapping = find_mapping(names)
    neutral = neutral_from_motion(mapping, positions, "test")
    published = MAPPINGS["trinity46"].neutral
    assert published is not None
    # The Trinity data's own tilt (~0.26 rad) plus the 25 deg put in; the spine 10 deg back (negative forward).
    assert neutral.head_tilt_rad[0] == pytest.approx(published.head_tilt_rad[0] + math.radians(25.0), abs=0.06)
    assert neutral.spine_lean_rad[0] == pytest.approx(-math.radians(10.0), abs=0.03)
    assert neutral.head_spread_rad is not None and 0.25 < neutral.head_spread_rad[0] < 0.35


def test_a_model_mean_pose_gives_the_neutral_where_the_mapping_has_none(twh_motion) -> None:
    positions, names = twh_motion
    robot = load_robot("nao_sim")
    plain = Retargeter.for_skeleton(robot, names)
    calibrated = Retargeter.for_skeleton(robot, names, neutral_pose=positions.mean(axis=0))
    assert plain.mapping.neutral is None and calibrated.mapping.neutral is not None
    pitch = robot.index("HeadPitch")
    assert abs(np.median(calibrated.sequence(positions)[0][:, pitch])) < 0.1


def test_a_malformed_neutral_table_is_one_line_naming_the_key(tmp_path: Path) -> None:
    text = (Path(__file__).parents[1] / "gesture_robot/retarget/mappings/trinity46.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("head_tilt_rad = [", 'head_tilt_rad = ["x", '))
    with pytest.raises(ConfigError, match="neutral.head_tilt_rad"):
        load_mapping_file(bad)


def skeleton_neutral_table(
    positions: np.ndarray, names: tuple[str, ...], folder: Path, capsys: pytest.CaptureFixture[str], *flags: str
) -> str:
    """What tools/skeleton_neutral.py prints for a take of `positions` (saved in `folder` at 20 fps),
    with `flags` after it: the tool run as a user runs it, in this process."""
    import importlib.util

    motion = folder / "take.npz"
    np.savez(motion, positions=positions, joint_names=np.array(names), fps=20.0)
    spec = importlib.util.spec_from_file_location(
        "skeleton_neutral", Path(__file__).parents[1] / "tools/skeleton_neutral.py"
    )
    assert spec is not None and spec.loader is not None
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    capsys.readouterr()
    assert tool.main([str(motion), *flags, "--source", "the test's take"]) == 0
    return capsys.readouterr().out


def test_the_tool_writes_a_neutral_table_the_mapping_file_reads(twh_motion, tmp_path: Path, capsys) -> None:
    positions, names = twh_motion
    table = skeleton_neutral_table(positions, names, tmp_path, capsys)
    mapping_file = tmp_path / "twh.toml"
    twh = (Path(__file__).parents[1] / "gesture_robot/retarget/mappings/twh.toml").read_text()
    mapping_file.write_text(twh + "\n" + table)
    mapping, _ = load_mapping_file(mapping_file)
    expected = neutral_from_motion(find_mapping(names), positions, "x")
    assert mapping.neutral is not None and mapping.neutral.source == "the test's take"
    assert mapping.neutral.head_tilt_rad == pytest.approx(expected.head_tilt_rad, abs=1e-4)


def test_the_runtime_retargeter_takes_the_models_mean_pose(twh_motion) -> None:
    """The daemon, say/speak mode and the offline player build their retargeter in one place
    (`runtime.wiring.make_retargeter`): a model's mean pose gives the TWH skeleton's neutral there too."""
    from gesture_robot.runtime.wiring import make_retargeter

    positions, names = twh_motion
    robot = load_robot("nao_sim")
    retargeter = make_retargeter(robot, names, positions.mean(axis=0))
    assert retargeter.mapping.neutral is not None
    assert abs(np.median(retargeter.sequence(positions)[0][:, robot.index("HeadPitch")])) < 0.1
    assert make_retargeter(robot, names, None).mapping.neutral is None


def _twh_user_model(mean_pose: np.ndarray, names: tuple[str, ...]):
    """A user's model on the TWH layout (random weights; its training mean pose is `mean_pose`)."""
    from model_helpers import random_gesture_model

    from gesture_robot.audio import RECIPES
    from gesture_robot.model.skeleton import Skeleton

    return random_gesture_model(RECIPES["mfcc"], Skeleton("twh_user", names), mean_pose=mean_pose)


def test_the_live_model_process_hands_the_daemon_its_models_mean_pose(twh_motion, tmp_path: Path) -> None:
    """The live model runs in a child process: its mean pose and its checkpoint's stored neutral come
    back with its joint names, and the daemon's retargeter is made with them (`Daemon._build_control`,
    `wire_live_speech`): the stored neutral first."""
    import queue

    from gesture_robot.runtime.clocks import MonotonicClock
    from gesture_robot.runtime.model_child import ModelSpec, SourceSpec
    from gesture_robot.runtime.model_process import ModelProcess
    from gesture_robot.runtime.watchdog import Watchdog
    from gesture_robot.runtime.wiring import make_retargeter

    positions, names = twh_motion
    model = _twh_user_model(positions.mean(axis=0), names)
    stored = neutral_from_motion(find_mapping(names), positions, "the test's TWH-layout motion")
    model.provenance = {PROVENANCE_KEY: stored.as_table()}
    model_path = model.save(tmp_path / "twh_user.pt")
    process = ModelProcess(
        ModelSpec(str(model_path)),
        SourceSpec(input_path=str(SPEECH[0]), trailing_silence_s=0.0),
        queue.Queue(maxsize=400),
        Watchdog(MonotonicClock(), {}),
        stall_margin_s=0.2,
    )
    process.start()
    try:
        assert process.joint_names == names and process.mean_pose is not None
        assert np.allclose(process.mean_pose, positions.mean(axis=0), atol=1e-4)
        neutral = make_retargeter(load_robot("nao_sim"), process.joint_names, process.mean_pose).mapping.neutral
        expected = neutral_from_motion(find_mapping(names), positions.mean(axis=0)[None], "x", spread=False)
        assert neutral is not None and neutral.head_tilt_rad == pytest.approx(expected.head_tilt_rad, abs=1e-4)
        assert process.dataset_neutral == stored.as_table()
        made = make_retargeter(load_robot("nao_sim"), names, process.mean_pose, process.dataset_neutral)
        assert made.mapping.neutral == stored
    finally:
        process.stop()
