"""BVH reading and forward kinematics: hand-computed answers, bvhio as a second opinion, errors."""

from __future__ import annotations

import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gesture_robot.errors import ConfigError
from gesture_robot.motion.bvh import BvhError, BvhFile, BvhJoint, parse_bvh, parse_bvh_text
from gesture_robot.motion.bvh_write import bvh_text, write_bvh

DATA = Path(__file__).parent / "data"

# Worked by hand from tests/data/hand_built.bvh (Ry(90) maps (x, y, z) -> (z, y, -x); Spine's
# "Xrotation Zrotation Yrotation" means R = Rx @ Rz @ Ry; Tail's position channels replace its OFFSET).
HAND_BUILT_EXPECTED = np.array(
    [
        [[0, 0, 0], [0, 10, 0], [5, 10, 0], [9, 10, 0], [0, 0, 0], [0, 0, -3]],
        [[1, 2, 3], [1, 12, 3], [1, 12, -2], [1, 16, -2], [1, 1, 2.5], [-2, 1, 2.5]],
        [[0, 0, 0], [0, 10, 0], [0, 10, 5], [0, 10, 9], [0, 0, 0], [0, 0, -3]],
    ],
    dtype=float,
)


def test_hand_built_file_matches_positions_computed_by_hand() -> None:
    bvh = parse_bvh(DATA / "hand_built.bvh")
    assert bvh.names(include_end_sites=True) == ("Hips", "Spine", "Arm", "Arm_End", "Tail", "Tail_End")
    np.testing.assert_allclose(bvh.global_positions(include_end_sites=True), HAND_BUILT_EXPECTED, atol=1e-9)


def test_end_sites_are_left_out_unless_asked_for() -> None:
    bvh = parse_bvh(DATA / "hand_built.bvh")
    assert bvh.joint_names == ("Hips", "Spine", "Arm", "Tail")
    np.testing.assert_allclose(bvh.global_positions(), HAND_BUILT_EXPECTED[:, [0, 1, 2, 4]], atol=1e-9)


def test_frame_time_and_per_joint_channel_order_are_kept() -> None:
    bvh = parse_bvh(DATA / "hand_built.bvh")
    assert bvh.frame_time_s == pytest.approx(0.0333333)
    assert bvh.fps == pytest.approx(30.0, rel=1e-5)
    assert [j.rotation_axes for j in bvh.joints if not j.is_end_site] == ["YXZ", "XZY", "ZYX", ""]
    assert bvh.frames.shape == (3, 15)


def _random_chain_text(rng: np.random.Generator, n_frames: int) -> str:
    """A branching skeleton whose joints use every one of the six Euler orders, a root and one
    inner joint with position channels, and random angles up to 180 degrees."""
    orders = ["".join(p) for p in itertools.permutations("XYZ")]
    lines = [
        "HIERARCHY",
        "ROOT Root",
        "{",
        "OFFSET 0 0 0",
        "CHANNELS 6 Xposition Yposition Zposition " + " ".join(f"{a}rotation" for a in orders[0]),
    ]
    n_channels = 6
    for branch in range(2):
        for depth, order in enumerate(orders[1:] if branch == 0 else orders[::-1]):
            offset = " ".join(f"{v:.3f}" for v in rng.uniform(-12, 12, 3))
            positions = "Xposition Yposition Zposition " if (branch, depth) == (1, 2) else ""
            count = 3 + (3 if positions else 0)
            lines += [
                f"JOINT B{branch}J{depth}",
                "{",
                f"OFFSET {offset}",
                f"CHANNELS {count} {positions}" + " ".join(f"{a}rotation" for a in order),
            ]
            n_channels += count
        lines += ["End Site", "{", "OFFSET 0 3 1", "}"] + ["}"] * (len(orders) - 1 if branch == 0 else len(orders))
    lines += ["}", "MOTION", f"Frames: {n_frames}", "Frame Time: 0.008333"]
    values = rng.uniform(-180, 180, (n_frames, n_channels))
    lines += [" ".join(f"{v:.5f}" for v in row) for row in values]
    return "\n".join(lines) + "\n"


def test_positions_agree_with_bvhio_for_every_euler_order(tmp_path: Path) -> None:
    bvhio = pytest.importorskip("bvhio")
    path = tmp_path / "random.bvh"
    path.write_text(_random_chain_text(np.random.default_rng(7), n_frames=6))
    ours = parse_bvh(path)
    positions = ours.global_positions()
    root = bvhio.readAsHierarchy(str(path))
    for frame in range(ours.n_frames):
        root.loadPose(frame)
        theirs = {joint.Name: np.array(joint.PositionWorld) for joint, _, _ in root.layout()}
        for index, name in enumerate(ours.joint_names):
            np.testing.assert_allclose(
                positions[frame, index], theirs[name], atol=1e-3, err_msg=f"frame {frame} joint {name}"
            )


def test_written_file_reads_back_identically(tmp_path: Path) -> None:
    original = parse_bvh(DATA / "hand_built.bvh")
    written = parse_bvh(write_bvh(tmp_path / "copy.bvh", original))
    assert written.joints == original.joints
    assert written.frame_time_s == pytest.approx(original.frame_time_s)
    np.testing.assert_allclose(written.global_positions(True), original.global_positions(True), atol=1e-4)


def test_joints_not_in_hierarchy_order_are_written_with_their_own_motion(tmp_path: Path) -> None:
    """A skeleton listing a leg after an arm (as Talking With Hands' bones may be listed): the file is
    written depth first (Hips, Spine, Arm, Arm's End Site, Leg), so its MOTION columns must be too, or
    Arm's angles read back as Leg's."""
    rotations = ("Zrotation", "Xrotation", "Yrotation")
    given = (
        BvhJoint("Hips", -1, (0.0, 90.0, 0.0), ("Xposition", "Yposition", "Zposition", *rotations), 0),
        BvhJoint("Spine", 0, (0.0, 10.0, 0.0), rotations, 6),
        BvhJoint("Leg", 0, (8.0, -40.0, 0.0), ("Xrotation", "Yrotation", "Zrotation"), 9),
        BvhJoint("Arm", 1, (15.0, 20.0, 0.0), ("Yrotation", "Xrotation"), 12),
        BvhJoint("Arm_End", 3, (25.0, 0.0, 0.0), is_end_site=True),
    )
    frames = np.random.default_rng(5).uniform(-90.0, 90.0, (4, 14))
    original = BvhFile(joints=given, frames=frames, frame_time_s=1.0 / 30.0)
    parsed = parse_bvh(write_bvh(tmp_path / "out_of_order.bvh", original))
    assert parsed.names(True) == ("Hips", "Spine", "Arm", "Arm_End", "Leg")
    expected = dict(zip(original.names(True), original.global_positions(True).transpose(1, 0, 2)))
    for name, positions in zip(parsed.names(True), parsed.global_positions(True).transpose(1, 0, 2)):
        np.testing.assert_allclose(positions, expected[name], atol=1e-3, err_msg=name)
    assert [j.channels for j in parsed.joints] == [j.channels for j in (given[k] for k in (0, 1, 3, 4, 2))]


def test_a_joint_without_its_own_columns_or_off_the_tree_is_refused() -> None:
    given = (
        BvhJoint("Hips", -1, (0.0, 0.0, 0.0), ("Zrotation",), 0),
        BvhJoint("Spine", 0, (0.0, 10.0, 0.0), ("Zrotation",), 0),
    )
    with pytest.raises(ValueError, match="each of the frames' 2 columns once"):
        bvh_text(BvhFile(joints=given, frames=np.zeros((3, 2)), frame_time_s=0.05))
    looped = (
        given[0],
        replace(given[1], first_channel=1, parent_index=2),
        replace(given[1], name="Arm", parent_index=1),
    )
    with pytest.raises(ValueError, match="2 of the joints are not under the root Hips"):
        bvh_text(BvhFile(joints=looped, frames=np.zeros((3, 3)), frame_time_s=0.05))


def test_forward_kinematics_in_chunks_equals_one_pass(monkeypatch: pytest.MonkeyPatch) -> None:
    text = _random_chain_text(np.random.default_rng(3), n_frames=50)
    whole = parse_bvh_text(text).global_positions()
    monkeypatch.setattr("gesture_robot.motion.bvh.FK_CHUNK_FRAMES", 7)
    np.testing.assert_array_equal(parse_bvh_text(text).global_positions(), whole)


# --- malformed files ---------------------------------------------------------------------------

GOOD = (DATA / "hand_built.bvh").read_text()


def _broken(old: str, new: str, count: int = 1) -> str:
    assert old in GOOD
    return GOOD.replace(old, new, count)


@pytest.mark.parametrize(
    "text, line, words",
    [
        (_broken("HIERARCHY", "HIERARCHIES"), 1, "expected 'HIERARCHY'"),
        (_broken("OFFSET 5 0 0", "OFFSET 5 0 zero"), 12, "OFFSET z"),
        (
            _broken("CHANNELS 3 Zrotation Yrotation Xrotation", "CHANNELS 3 Zrotation Yrotation Wrotation"),
            13,
            "expected a channel name",
        ),
        (_broken("\tJOINT Tail", "\tJOIN Tail"), 20, "expected 'JOINT', 'End Site' or '}'"),
        (_broken("Frame Time: 0.0333333", "Frame Time: -1"), 32, "positive number of seconds"),
        (_broken("0 0 0 0 0 0   90 90 0 0 0 0   0 0 0", "0 0 0 0 0 0   90 90 0 0 0 0   0 0"), 35, "expected 15 values"),
        (_broken("1 2 3 90 0 0  0 0 0", "1 2 3 90 0 x  0 0 0"), 34, "Hips.Zrotation, found 'x'"),
        (_broken("Frames: 3", "Frames: 5"), 35, "only 3 frame lines"),
    ],
)
def test_malformed_file_error_names_line_and_what_was_expected(text: str, line: int, words: str) -> None:
    with pytest.raises(BvhError) as caught:
        parse_bvh_text(text, "bad.bvh")
    assert caught.value.line == line
    assert words in str(caught.value)
    assert str(caught.value).startswith(f"bad.bvh: 'line {line}': ")


def test_zero_frames_is_a_clear_error() -> None:
    text = GOOD.split("Frames:")[0] + "Frames: 0\nFrame Time: 0.0333333\n"
    with pytest.raises(BvhError, match="zero frames"):
        parse_bvh_text(text, "empty.bvh")


def test_nan_value_is_reported_with_its_line_and_channel() -> None:
    with pytest.raises(BvhError) as caught:
        parse_bvh_text(_broken("0 0 0 0 0 0   90 90 0", "0 0 0 0 0 0   90 nan 0"), "nan.bvh")
    assert caught.value.line == 35
    assert "Spine.Zrotation is nan" in str(caught.value)


def test_missing_motion_section_and_missing_file_are_config_errors(tmp_path: Path) -> None:
    with pytest.raises(BvhError, match="no 'MOTION' line"):
        parse_bvh_text(GOOD.split("MOTION")[0], "cut.bvh")
    with pytest.raises(ConfigError, match="cannot read the BVH file"):
        parse_bvh(tmp_path / "absent.bvh")


def test_duplicate_joint_names_are_refused() -> None:
    with pytest.raises(BvhError, match="'Arm' is used twice"):
        parse_bvh_text(_broken("JOINT Tail", "JOINT Arm"), "dup.bvh")


def test_a_joint_without_rotation_channels_inherits_its_parents_rotation() -> None:
    joints = (
        BvhJoint("Root", -1, (0.0, 0.0, 0.0), ("Zrotation",), 0),
        BvhJoint("Mid", 0, (2.0, 0.0, 0.0), (), 1),
        BvhJoint("Tip", 1, (3.0, 0.0, 0.0), (), 1),
    )
    bvh = BvhFile(joints=joints, frames=np.array([[90.0]]), frame_time_s=0.05)
    np.testing.assert_allclose(bvh.global_positions()[0], [[0, 0, 0], [0, 2, 0], [0, 5, 0]], atol=1e-12)
    assert "CHANNELS 0" in bvh_text(bvh)


def test_extra_frame_lines_beyond_the_declared_count_are_ignored_with_a_warning(
    caplog: pytest.LogCaptureFixture,
) -> None:
    with caplog.at_level("WARNING"):
        bvh = parse_bvh_text(GOOD + "0 0 0 0 0 0   0 0 0   0 0 0   0 0 0\n", "long.bvh")
    assert bvh.n_frames == 3 and "using the first 3" in caplog.text


@settings(max_examples=25, deadline=None)
@given(angles=arrays(np.float64, (4, 15), elements=st.floats(-360, 360)))
def test_any_rotation_keeps_every_bone_length(angles: np.ndarray) -> None:
    """Rotations never stretch bones: |child - parent| equals |OFFSET| for joints without position channels."""
    base = parse_bvh(DATA / "hand_built.bvh")
    frames = angles.copy()
    frames[:, 12:15] = 0.0  # Tail's position channels replace its offset; keep them at the origin
    bvh = BvhFile(joints=base.joints, frames=frames, frame_time_s=base.frame_time_s)
    positions = bvh.global_positions(include_end_sites=True)
    for index, joint in enumerate(bvh.joints):
        if joint.parent_index < 0 or any(c.endswith("position") for c in joint.channels):
            continue
        lengths = np.linalg.norm(positions[:, index] - positions[:, joint.parent_index], axis=1)
        np.testing.assert_allclose(lengths, np.linalg.norm(joint.offset), rtol=1e-9, atol=1e-9)
