"""`gesture-robot retarget`: a real motion file in, an angles file and a plot out."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gesture_robot.cli import main
from gesture_robot.description import load_robot
from gesture_robot.retarget import MAPPINGS, TRINITY46_JOINT_NAMES, Retargeter, nao_skeleton_positions
from gesture_robot.retarget.nao_kinematics import ANGLE_INDEX

TRINITY_AXES = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@pytest.fixture()
def motion_file(tmp_path: Path) -> tuple[Path, np.ndarray]:
    """2 s of a waving left forearm on a Trinity-like skeleton, in centimetres, as `generate` writes it."""
    robot = load_robot("nao_sim")
    t = np.arange(40) / 20.0
    human = np.tile(np.array([0.0, 0.0, 1.3, 0.2, -1.1, -0.6, 0.0, 0.8, 1.3, -0.2, 1.1, 0.6, 0.0, 0.8]), (40, 1))
    human[:, ANGLE_INDEX["LElbowRoll"]] = -0.9 + 0.4 * np.sin(2 * np.pi * t)
    positions = (
        np.array(
            [nao_skeleton_positions(a, TRINITY46_JOINT_NAMES, MAPPINGS["trinity46"], robot.kinematics) for a in human]
        )
        @ TRINITY_AXES
        * 100.0
    )
    path = tmp_path / "motion.npz"
    np.savez(
        path,
        positions=positions.astype(np.float32),
        joint_names=np.array(TRINITY46_JOINT_NAMES),
        fps=np.float64(20.0),
        units="cm",
    )
    return path, human


@pytest.mark.slow
def test_retarget_writes_angles_in_robot_order_and_a_plot(motion_file, tmp_path: Path, capsys) -> None:
    path, human = motion_file
    out, plot = tmp_path / "angles.npz", tmp_path / "angles.png"
    assert main(["retarget", str(path), "--robot", "nao_sim", "-o", str(out), "--plot", str(plot)]) == 0
    robot = load_robot("nao_sim")
    with np.load(out) as data:
        angles, names = data["angles"], tuple(data["joint_names"])
        assert names == robot.joint_names
        assert float(data["fps"]) == 20.0 and str(data["mapping"]) == "trinity46"
        raw = data["human_angles"]
    assert angles.shape == (40, len(robot.joint_names))
    assert (angles >= robot.pos_min).all() and (angles <= robot.pos_max).all()
    elbow = robot.index("LElbowRoll")
    # The solved angles of the shipped mapping, whose limb table scales the wave's forearm swing into
    # the robot's knees (retarget/limb_range.py); read as they are, they are the wave's own (1e-4: float32, cm).
    with np.load(path) as motion:
        positions, joint_names = motion["positions"].astype(np.float64), tuple(motion["joint_names"])
    solved = Retargeter.for_skeleton(robot, joint_names).sequence(positions)[1]
    assert np.abs(raw - solved).max() < 1e-9
    plain = Retargeter(robot, MAPPINGS["trinity46"].with_neutral(replace(MAPPINGS["trinity46"].neutral, limbs=())))
    as_it_is = plain.sequence(positions)[1]
    assert np.abs(as_it_is[:, elbow] - human[:, ANGLE_INDEX["LElbowRoll"]]).max() < 1e-4
    assert np.corrcoef(angles[:, elbow], human[:, ANGLE_INDEX["LElbowRoll"]])[0, 1] > 0.99
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and plot.stat().st_size > 20_000
    assert "wrote" in capsys.readouterr().out


def test_a_motion_file_without_joint_names_is_an_error_naming_the_key(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.npz"
    np.savez(bad, positions=np.zeros((3, 46, 3)), fps=np.float64(20.0))
    assert main(["retarget", str(bad), "-o", str(tmp_path / "a.npz")]) == 2
    err = capsys.readouterr().err
    assert "joint_names" in err and "bad.npz" in err


def test_an_unknown_robot_is_an_error_listing_the_shipped_ones(motion_file, tmp_path: Path, capsys) -> None:
    path, _ = motion_file
    assert main(["retarget", str(path), "--robot", "nao_wooden", "-o", str(tmp_path / "a.npz")]) == 2
    assert "nao_sim" in capsys.readouterr().err


def test_help_teaches_with_examples(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["retarget", "--help"])
    text = capsys.readouterr().out
    assert "examples:" in text and "--plot" in text and "soft margin" in text


def test_limited_adds_control_rate_commands_inside_every_limit(motion_file, tmp_path: Path) -> None:
    path, _ = motion_file
    out = tmp_path / "limited.npz"
    assert main(["retarget", str(path), "-o", str(out), "--limited", "--control-rate", "50"]) == 0
    robot = load_robot("nao_sim")
    with np.load(out) as data:
        commanded, rate = data["commanded"], float(data["control_rate_hz"])
    assert rate == 50.0 and commanded.shape == (100, len(robot.joint_names))  # 2 s at 50 Hz
    dt = 1.0 / rate
    padded = np.vstack([robot.rest_pose] * 3 + [commanded])
    velocity = np.diff(padded, axis=0) / dt
    acceleration = np.diff(velocity, axis=0) / dt
    jerk = np.diff(acceleration, axis=0) / dt
    tol = 1e-6
    assert (commanded >= robot.pos_min - tol).all() and (commanded <= robot.pos_max + tol).all()
    assert (np.abs(velocity) <= robot.vel_max + tol).all() and (np.abs(acceleration) <= robot.acc_max + tol).all()
    assert (np.abs(jerk) <= robot.jerk_max + tol).all()
