"""Adding a robot is its files, no code: a two-arm torso written in tmp_path runs everywhere.

The robot (tests/user_robot.py: a URDF, a limits file with sources, a simulated and a Dynamixel
robot file) is never copied into the package; `--sim --fast`, `render`, the retargeting and the
emulator with its physics all take it from the robot file alone.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile
from bus_helpers import REPLY_WAIT_MS
from user_robot import write_user_robot

from gesture_robot.description import load_robot
from gesture_robot.runtime.recorder import load_record


@pytest.fixture(scope="module")
def user_robot(tmp_path_factory) -> tuple[Path, Path]:
    return write_user_robot(tmp_path_factory.mktemp("lab_robot"))


@pytest.fixture(scope="module")
def short_speech(tmp_path_factory) -> Path:
    from gesture_robot.bench.features import voice_like

    path = tmp_path_factory.mktemp("speech") / "short.wav"
    soundfile.write(path, np.concatenate([voice_like(2.0, 16000), np.zeros(8000, np.float32)]), 16000)
    return path


def test_the_lab_robot_loads_with_its_own_joints_model_and_limits(user_robot) -> None:
    robot = load_robot(user_robot[0])
    assert robot.joint_names[:3] == ("neck_pan", "left_shoulder_lift", "left_elbow")
    assert robot.model_path.name == "two_arm.urdf" and robot.limits_path.name == "two_arm_limits.toml"
    assert robot.pos_min.tolist() == [-1.5, -3.0, -2.5, -3.0, -2.5]


def test_the_arm_raised_forward_lifts_the_lab_robots_shoulder(user_robot) -> None:
    """Directions match on the URDF's own kinematics: an arm pointing forward is a shoulder at -pi/2
    (lift about +y turns the hanging arm forward for negative angles); a bent elbow bends the robot's."""
    from gesture_robot.retarget import MAPPINGS, TRINITY46_JOINT_NAMES, Retargeter, nao_skeleton_positions
    from gesture_robot.retarget.nao_kinematics import ANGLE_INDEX

    robot = load_robot(user_robot[0])
    nao = load_robot("nao_sim")
    human = np.zeros(14)
    human[ANGLE_INDEX["LShoulderPitch"]] = 0.0  # NAO: 0 = arm forward, horizontal
    human[ANGLE_INDEX["LElbowYaw"]] = -np.pi / 2  # the forearm bends upwards ...
    human[ANGLE_INDEX["LElbowRoll"]] = -0.6  # ... by 0.6 rad
    human[ANGLE_INDEX["RShoulderPitch"]] = np.pi / 2  # right arm hanging
    pose = nao_skeleton_positions(human, TRINITY46_JOINT_NAMES, MAPPINGS["trinity46"], nao.kinematics)
    retargeter = Retargeter(robot, MAPPINGS["trinity46"])
    for _ in range(3):
        angles = retargeter.frame(pose)
    raw = retargeter.last_human_angles
    assert raw[robot.index("left_shoulder_lift")] == pytest.approx(-np.pi / 2, abs=0.02)
    assert raw[robot.index("left_elbow")] == pytest.approx(-0.6, abs=0.02)
    assert raw[robot.index("right_shoulder_lift")] == pytest.approx(0.0, abs=0.02)
    assert np.all(angles >= robot.pos_min) and np.all(angles <= robot.pos_max)


def test_sim_fast_runs_the_lab_robot_from_its_robot_file(user_robot, short_speech, tmp_path) -> None:
    record_path = tmp_path / "run.npz"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "gesture_robot",
            "--robot",
            str(user_robot[0]),
            "--sim",
            "--fast",
            "--input",
            str(short_speech),
            "--record",
            str(record_path),
            "--api-port",
            "0",
        ],
        capture_output=True,
        text=True,
        timeout=240,
        env={**__import__("os").environ, "MUJOCO_GL": "egl"},
    )
    assert done.returncode == 0, done.stderr[-3000:]
    record = load_record(record_path)
    assert list(record["joint_names"]) == list(load_robot(user_robot[0]).joint_names)
    commanded = record["commanded"]
    assert np.ptp(commanded[:, 1]) > 0.02, "the left shoulder gestured"
    assert np.all(commanded >= record["pos_min"] - 1e-9) and np.all(commanded <= record["pos_max"] + 1e-9)


def test_render_draws_the_lab_robot(user_robot, short_speech, tmp_path) -> None:
    from gesture_robot.model import load_model
    from gesture_robot.video.render import RenderOptions, render_video

    robot = load_robot(user_robot[0])
    result = render_video(
        short_speech,
        tmp_path / "lab.mp4",
        load_model(),
        robot,
        RenderOptions(width=160, height=120, progress=False),
        still_path=tmp_path / "lab.png",
    )
    assert result.frames == int(np.ceil(2.5 * 25)) and (tmp_path / "lab.mp4").stat().st_size > 1000
    assert np.ptp(result.present[:, robot.index("left_shoulder_lift")]) > 0.02


def test_the_emulator_serves_the_lab_robot_moved_by_its_physics(user_robot) -> None:
    from gesture_robot.robot.registry import open_bus
    from gesture_robot.sim.emulator import ServoEmulator
    from gesture_robot.sim.mujoco_backend import MujocoServoBackend
    from gesture_robot.sim.world import SimWorld

    robot = load_robot(user_robot[1])
    world = SimWorld(robot)
    with ServoEmulator(robot, backend=MujocoServoBackend(world, robot), wire_timing=False) as emulator:
        bus = open_bus(robot, emulator.device_path, control_period_s=0.01, timeout_margin_ms=REPLY_WAIT_MS)
        try:
            assert sorted(info.servo_id for info in bus.scan()) == [1, 2, 3, 4, 5]
            bus.enable_torque(True)
            goal = robot.rest_pose.copy()
            goal[robot.index("left_elbow")] = -1.0
            elbow = robot.index("left_elbow")
            deadline = time.monotonic() + 30.0  # a wait for the physics, not a timing assertion
            while time.monotonic() < deadline and abs(world.joint_positions()[elbow] + 1.0) > 0.02:
                bus.write_goals(goal)  # the emulator steps the physics with the wire's clock
                time.sleep(0.01)
            present = bus.read_positions()
        finally:
            bus.close()
    assert present[robot.index("left_elbow")] == pytest.approx(-1.0, abs=0.05)
    assert world.joint_positions()[robot.index("left_elbow")] == pytest.approx(-1.0, abs=0.05)
