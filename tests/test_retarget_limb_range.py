"""A skeleton's limb ranges (`[neutral.limbs]`, retarget/limb_range.py): the dataset's usual extremes
land in each robot's soft knees, off the hard limits; the usual pose is shown as it is.

The datasets here are made from the published model's motion for recorded speech (alsa-utils'
voice prompts), as tests/test_retarget_neutral.py makes its Talking With Hands case: real motion
capture swings the arms further than the model does (there is none on this machine), so the
model's arm swings are widened threefold about their usual direction. Calibrated from that
motion's own statistics, no joint of any shipped robot sits within 0.01 rad of a hard limit in more
than 2 % of frames (NAO's elbow yaw 0.9 %, OP3 and Poppy none); without the table the NAO-like
robot's elbow yaw does (4.4 %) and OP3's right elbow (7.0 %). OP3's elbow bends either way (range
+-1.885 rad) and motion takes the solve onto the bend the walk from the usual pose does not take
(the right elbow through most of the last two utterances); calibrated on that bend too
(`limb_range._scales`), the elbow keeps off its limit (4.4 % of frames at it when only the first
bend was walked). A bend changes between frames only through the straight arm, not by a jump.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from test_retarget_neutral import skeleton_neutral_table

from gesture_robot.description import load_robot
from gesture_robot.errors import ConfigError
from gesture_robot.retarget import MAPPINGS, Retargeter, find_mapping
from gesture_robot.retarget.human_pose import ArmDirections, HumanDirections
from gesture_robot.retarget.limb_range import CHAIN_OF
from gesture_robot.retarget.mapping import load_mapping_file
from gesture_robot.retarget.neutral import BEARINGS, LimbSpread, swing_from, swung
from gesture_robot.retarget.neutral_fit import limb_spreads, neutral_from_motion
from gesture_robot.retarget.quality import at_limit_share

BODIES = ("nao_sim", "op3", "poppy_torso")
MAPPING_FILE = Path(__file__).parents[1] / "gesture_robot/retarget/mappings/trinity46.toml"
#: How much further than the model's the made dataset's arms swing from their usual direction.
WIDER = 3.0


@pytest.fixture(scope="module")
def wide_motion(published_speech_motion) -> tuple[np.ndarray, tuple[str, ...]]:
    """(T, 46, 3) the published model's motion for recorded speech, its arms swinging `WIDER` times as far."""
    recorded, joint_names, _ = published_speech_motion
    positions = recorded.copy()
    rows = {name: i for i, name in enumerate(joint_names)}
    for side in ("Left", "Right"):
        shoulder, elbow, wrist = (rows[f"{side}{part}"] for part in ("Arm", "ForeArm", "Hand"))
        hand = [rows[n] for n in joint_names if n.startswith(f"{side}Hand")]
        upper = _widened(positions[:, elbow] - positions[:, shoulder])
        fore = _widened(positions[:, wrist] - positions[:, elbow])
        new_elbow = positions[:, shoulder] + upper
        # The hand's joints move with the wrist.
        positions[:, hand] += (new_elbow + fore - positions[:, wrist])[:, None, :]
        positions[:, elbow] = new_elbow
    return positions, joint_names


def _widened(segments: np.ndarray) -> np.ndarray:
    """(T, 3) segments swung `WIDER` times as far from their median direction, lengths kept."""
    length = np.linalg.norm(segments, axis=1, keepdims=True)
    units = segments / length
    usual = np.median(units, axis=0)
    usual /= np.linalg.norm(usual)
    return length * swung(usual, WIDER * swing_from(usual, units))


def _calibrated(names: tuple[str, ...], positions: np.ndarray):
    mapping = find_mapping(names)
    return mapping, neutral_from_motion(mapping, positions, "the test's widened motion")


@pytest.mark.parametrize("name", BODIES)
def test_motion_swinging_further_than_the_model_stays_off_the_limits(name: str, wide_motion) -> None:
    positions, names = wide_motion
    mapping, neutral = _calibrated(names, positions)
    robot = load_robot(name)
    retargeter = Retargeter(robot, mapping.with_neutral(neutral))
    at_limit = at_limit_share(retargeter, retargeter.sequence(positions)[0])
    assert at_limit.max() <= 0.02, dict(zip(robot.joint_names, at_limit.round(3)))


def test_without_the_limb_table_the_elbows_sit_at_their_limits_more(wide_motion) -> None:
    """The NAO-like robot's elbow yaw and OP3's elbow, at a hard limit in more than 3 % of the wider
    motion's frames as it is (4.4 %, 7.0 %), less with the table (0.9 %, none)."""
    positions, names = wide_motion
    mapping, neutral = _calibrated(names, positions)
    for name, elbow in (("nao_sim", "RElbowYaw"), ("op3", "r_el")):
        robot = load_robot(name)
        shares = []
        for table in (neutral, replace(neutral, limbs=())):
            retargeter = Retargeter(robot, mapping.with_neutral(table))
            shares.append(at_limit_share(retargeter, retargeter.sequence(positions)[0])[robot.index(elbow)])
        calibrated, as_it_is = shares
        assert as_it_is > 0.03 and calibrated < as_it_is, (name, shares)


def _wide_spreads() -> tuple[LimbSpread, ...]:
    """The shipped Trinity table's usual directions, each reaching 1.2 rad every way (past every robot's knees)."""
    neutral = MAPPINGS["trinity46"].neutral
    assert neutral is not None and neutral.limbs
    return tuple(replace(s, reach_rad=(1.2,) * BEARINGS) for s in neutral.limbs)


def _directions(spreads: dict[str, LimbSpread], swings: dict[str, np.ndarray]) -> HumanDirections:
    """Every limb at its usual direction but those in `swings`; a forearm's swing is in its upper arm's frame."""

    def limb(name: str) -> np.ndarray:
        usual = np.array(spreads[name].direction)
        return swung(usual, swings[name])[0] if name in swings else usual

    def arm(side: str) -> ArmDirections:
        upper, fore = limb(f"{side}_upper"), limb(f"{side}_fore")
        usual = np.array(spreads[f"{side}_upper"].direction)
        axis = np.cross(usual, upper)
        turned = fore
        if np.linalg.norm(axis) > 1e-12:
            k, angle = axis / np.linalg.norm(axis), math.atan2(np.linalg.norm(axis), float(usual @ upper))
            turned = (
                fore * math.cos(angle) + np.cross(k, fore) * math.sin(angle) + k * (k @ fore) * (1 - math.cos(angle))
            )
        return ArmDirections(upper, turned, None, None)

    return HumanDirections(np.eye(3), limb("spine"), None, arm("left"), arm("right"))


def _walked(
    retargeter: Retargeter,
    spreads: dict[str, LimbSpread],
    swings: dict[str, np.ndarray],
    compress: bool,
    start: np.ndarray | None = None,
):
    """The robot's angles (n,) after the limbs swing out to `swings` over 20 frames and hold there,
    from the raw angles `start` (the solve's own start if None)."""
    solver = retargeter.solver
    angles = solver.initial if start is None else start
    solver.restart(angles)
    for k in list(range(21)) + [20] * 5:
        frame = _directions(spreads, {n: k / 20 * s for n, s in swings.items()})
        if compress:
            assert retargeter.limb_ranges is not None
            frame = retargeter.limb_ranges.compress(frame)
        angles = solver.solve(frame)
    return retargeter.soft_limits.linear(angles)


def _off_limits(retargeter: Retargeter, linear: np.ndarray, chain: str) -> float:
    """How far (rad) the chain's joints, soft-limited, keep from their hard limits (the nearest)."""
    robot, soft = retargeter.robot, retargeter.soft_limits
    rows = [robot.index(j) for j in robot.chains[chain]]
    angles = soft.apply(linear)[rows]
    return float(np.minimum(angles - robot.pos_min[rows], robot.pos_max[rows] - angles).min())


def _past_limits(retargeter: Retargeter, linear: np.ndarray, chain: str) -> float:
    """How far (rad) the chain's joints are past their hard limits before the soft limits (0 inside)."""
    robot = retargeter.robot
    rows = [robot.index(j) for j in robot.chains[chain]]
    return float(
        np.maximum(np.maximum(robot.pos_min[rows] - linear[rows], linear[rows] - robot.pos_max[rows]), 0.0).max()
    )


#: Where the widened motion's arms have room (Poppy's), its table leaves every scale at 1.
ROOMY = ("poppy_torso",)
#: The usual extremes keep this far (rad) off the hard limits: twice the issue's "at a limit" (0.01).
OFF_LIMIT_RAD = 0.02


@pytest.mark.parametrize("name", BODIES)
def test_each_limbs_usual_extreme_stays_off_the_limits(name: str, wide_motion) -> None:
    """Per limb and bearing, the dataset's reach there (the other limbs as usual) walked to as motion
    arrives: off the hard limits compressed (in the soft knee, `limb_range.KNEE_DEPTH`); as it is,
    past a limit before the soft limits on some bearing where the robot has less room."""
    positions, names = wide_motion
    mapping, neutral = _calibrated(names, positions)
    robot = load_robot(name)
    retargeter = Retargeter(robot, mapping.with_neutral(neutral))
    assert retargeter.limb_ranges is not None
    by_name = {s.limb: s for s in neutral.limbs}
    farthest_as_it_is = 0.0
    for limb in [s.limb for s in neutral.limbs if CHAIN_OF[s.limb] in robot.chains]:
        for b in range(BEARINGS):
            swings = {limb: _reach(by_name[limb], b)}
            chain = CHAIN_OF[limb]
            off = _off_limits(retargeter, _walked(retargeter, by_name, swings, True), chain)
            assert off >= OFF_LIMIT_RAD, (limb, b, off)
            as_it_is = _past_limits(retargeter, _walked(retargeter, by_name, swings, False), chain)
            farthest_as_it_is = max(farthest_as_it_is, as_it_is)
    scales = retargeter.limb_ranges.scales
    if name in ROOMY:
        assert farthest_as_it_is == 0.0 and set(scales.values()) == {(1.0,) * BEARINGS}, scales
    else:
        assert farthest_as_it_is > 0.03 and min(min(s) for s in scales.values()) < 0.9, (farthest_as_it_is, scales)


def test_only_op3s_elbows_bend_either_way() -> None:
    """OP3's elbow is one hinge past the elbow, range +-1.885 rad; NAO's elbow turns with two joints
    (its roll one-way), Poppy's bends one way."""
    found = {}
    for name in BODIES:
        robot = load_robot(name)
        solver = Retargeter(robot, MAPPINGS["trinity46"]).solver
        found[name] = sorted(robot.joint_names[row] for row in solver.two_way_elbows)
    assert found == {"nao_sim": [], "op3": ["l_el", "r_el"], "poppy_torso": []}


def test_on_the_elbows_other_bend_each_limbs_usual_extreme_stays_off_the_limits(wide_motion) -> None:
    """OP3's elbows held on the bend the usual pose does not take (`ChainSolver.bends_held`: motion
    can keep the solve there, as the widened motion's last utterances do): walked from the usual pose
    turned over onto it, every limb's reach at every bearing stays off the hard limits compressed, as
    on the usual bend (with the usual bend alone walked, the right forearm's towards bearing 0 came 0.018 rad off)."""
    positions, names = wide_motion
    mapping, neutral = _calibrated(names, positions)
    robot = load_robot("op3")
    retargeter = Retargeter(robot, mapping.with_neutral(neutral))
    solver = retargeter.solver
    by_name = {s.limb: s for s in neutral.limbs}
    solver.restart(solver.initial)
    for _ in range(4):
        centre = solver.solve(_directions(by_name, {}))
    rows = list(solver.two_way_elbows)
    flipped = centre.copy()
    flipped[rows] = -centre[rows]
    with solver.bends_held({row: float(np.sign(flipped[row])) for row in rows}):
        for limb in [s.limb for s in neutral.limbs if CHAIN_OF[s.limb] in robot.chains]:
            for b in range(BEARINGS):
                walked = _walked(retargeter, by_name, {limb: _reach(by_name[limb], b)}, True, flipped)
                assert np.all(np.sign(walked[rows]) * np.sign(flipped[rows]) >= 0.0)
                off = _off_limits(retargeter, walked, CHAIN_OF[limb])
                assert off >= OFF_LIMIT_RAD, (limb, b, off)


#: A bend changes only where the elbow is this near straight (rad) on both frames.
STRAIGHT_RAD = 0.15
#: The speaker's upper arm and forearm turn less than this (rad) between frames: the motion runs on
#: (the test's utterances are made one by one and joined, and where one starts the input jumps).
SMOOTH_RAD = 0.3


def test_op3s_elbow_changes_bend_only_through_the_straight_arm(wide_motion) -> None:
    """Where the speaker's arm moves on smoothly, a frame whose elbow is on the other bend than the
    frame before is one where both are near straight: the motion goes through the straight arm, not
    a jump from one bend to the other (the limiter would clamp such a jump; the motion itself has none)."""
    positions, names = wide_motion
    mapping, neutral = _calibrated(names, positions)
    robot = load_robot("op3")
    retargeter = Retargeter(robot, mapping.with_neutral(neutral))
    angles = retargeter.sequence(positions)[0]
    rows = {n: i for i, n in enumerate(names)}
    changes = 0
    for side, elbow in (("Left", "l_el"), ("Right", "r_el")):
        turn = np.zeros(len(positions) - 1)
        for a, b in (("Arm", "ForeArm"), ("ForeArm", "Hand")):
            segment = positions[:, rows[side + b]] - positions[:, rows[side + a]]
            unit = segment / np.linalg.norm(segment, axis=1, keepdims=True)
            turn = np.maximum(turn, np.arccos(np.clip((unit[1:] * unit[:-1]).sum(axis=1), -1.0, 1.0)))
        q = angles[:, robot.index(elbow)]
        for t in np.flatnonzero((np.sign(q[1:]) != np.sign(q[:-1])) & (turn < SMOOTH_RAD)):
            assert max(abs(q[t]), abs(q[t + 1])) < STRAIGHT_RAD, (elbow, int(t), q[t], q[t + 1])
            changes += 1
    assert changes >= 2, changes  # the motion does change bend (each elbow once here)


def _reach(spread: LimbSpread, bearing: int) -> np.ndarray:
    """(2,) the limb's swing out to its reach at bearing index `bearing`."""
    angle = 2 * math.pi * bearing / BEARINGS
    return spread.reach_rad[bearing] * np.array([math.cos(angle), math.sin(angle)])


def test_the_usual_pose_and_every_limbs_bearing_are_kept() -> None:
    robot = load_robot("op3")
    spreads = {s.limb: s for s in _wide_spreads()}
    neutral = MAPPINGS["trinity46"].neutral
    assert neutral is not None
    ranges = Retargeter(
        robot, MAPPINGS["trinity46"].with_neutral(replace(neutral, limbs=tuple(spreads.values())))
    ).limb_ranges
    assert ranges is not None and min(min(s) for s in ranges.scales.values()) < 0.9
    usual = _directions(spreads, {})
    kept = ranges.compress(usual)
    for side in ("left", "right"):
        assert np.allclose(getattr(kept, side).upper, getattr(usual, side).upper, atol=1e-12)
        assert np.allclose(getattr(kept, side).fore, getattr(usual, side).fore, atol=1e-12)
    # A swing is shortened by its bearing's scale and keeps its bearing.
    for b in range(BEARINGS):
        angle = 2 * math.pi * b / BEARINGS
        swing = 0.8 * np.array([math.cos(angle), math.sin(angle)])
        upper = ranges.compress(_directions(spreads, {"left_upper": swing})).left.upper
        assert upper is not None
        direction = np.array(spreads["left_upper"].direction)
        shown = swing_from(direction, upper)[0]
        assert np.allclose(shown, ranges.scales["left_upper"][b] * swing, atol=1e-9), b


NO_REACH = "reach_rad = [0, 0, 0, 0, 0, 0, 0, 0]"
BAD_ENTRIES = [
    (f"left_hand = {{ direction = [0.0, 0.0, 1.0], {NO_REACH} }}", "neutral.limbs.left_hand"),
    ("spine = { direction = [0.0, 0.0, 1.0] }", "neutral.limbs.spine"),
    (f"spine = {{ direction = [0.0, 0.0, 1.0], {NO_REACH}, low_rad = [0, 0] }}", "neutral.limbs.spine"),
    ("spine = { direction = [0.0, 0.0, 1.0], reach_rad = [0.1, 0.1] }", "neutral.limbs.spine.reach_rad"),
    (
        "spine = { direction = [0.0, 0.0, 1.0], reach_rad = [-0.1, 0, 0, 0, 0, 0, 0, 0] }",
        "neutral.limbs.spine.reach_rad",
    ),
    (f"spine = {{ direction = [0.0, 0.0, 0.0], {NO_REACH} }}", "neutral.limbs.spine.direction"),
    (f"spine = {{ direction = [nan, 0.0, 1.0], {NO_REACH} }}", "neutral.limbs.spine.direction"),
    (f'spine = {{ direction = "up", {NO_REACH} }}', "neutral.limbs.spine.direction"),
]


@pytest.mark.parametrize(("entry", "key"), BAD_ENTRIES)
def test_a_bad_limbs_entry_is_one_line_naming_its_key(entry: str, key: str, tmp_path: Path) -> None:
    text = MAPPING_FILE.read_text()
    lines = [line for line in text.splitlines() if not line.startswith("spine = ")]
    bad = tmp_path / "bad.toml"
    bad.write_text("\n".join(lines) + "\n" + entry + "\n")
    with pytest.raises(ConfigError) as raised:
        load_mapping_file(bad)
    assert raised.value.key == key and "\n" not in str(raised.value), str(raised.value)


def test_a_forearm_without_its_upper_arm_is_refused(tmp_path: Path) -> None:
    text = MAPPING_FILE.read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text("\n".join(line for line in text.splitlines() if not line.startswith("left_upper = ")) + "\n")
    with pytest.raises(ConfigError, match="neutral.limbs.left_fore.*needs left_upper"):
        load_mapping_file(bad)


def test_the_tool_writes_the_limbs_table_the_mapping_file_reads(wide_motion, tmp_path: Path, capsys) -> None:
    positions, names = wide_motion
    mean_pose = tmp_path / "mean_pose.npy"
    np.save(mean_pose, positions.mean(axis=0))
    table = skeleton_neutral_table(positions, names, tmp_path, capsys, "--mean-pose", str(mean_pose))
    text = MAPPING_FILE.read_text()
    mapping_file = tmp_path / "trinity46.toml"
    mapping_file.write_text(text[: text.index("[neutral]")] + table)
    mapping, _ = load_mapping_file(mapping_file)
    assert mapping.neutral is not None
    # The limbs are read in the torso frame the mean pose's lean sets upright, as the retargeter reads them.
    expected = limb_spreads(find_mapping(names), positions, mapping.neutral.spine_lean_rad)
    assert [s.limb for s in mapping.neutral.limbs] == [s.limb for s in expected]
    for read, wanted in zip(mapping.neutral.limbs, expected):
        assert read.direction == pytest.approx(wanted.direction, abs=1e-4)
        assert read.reach_rad == pytest.approx(wanted.reach_rad, abs=1e-4)
