"""End to end, hardware in the loop: WAV -> model -> retarget -> limits -> Dynamixel bus over a
pty -> emulated servos -> MuJoCo physics. The arms must move while speech is heard, rest in the
pause, and nothing the physics did may break the robot file's limits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import soundfile

from gesture_robot.cli import main
from gesture_robot.description import load_robot
from gesture_robot.runtime.recorder import limit_ratios, load_record
from gesture_robot.sim.emulator import ServoEmulator
from gesture_robot.sim.mujoco_backend import MujocoServoBackend
from gesture_robot.sim.world import SimWorld

SPEECH_S = 2.0
#: The published model looks 1.5 s ahead (30 future frames), so gestures for the speech come
#: out up to ~1.5 s after it; the pause must outlast that plus the blend to rest.
PAUSE_S = 3.5
GESTURE_RAD = 0.1  # some arm joint moves at least this far from rest during speech
REST_RAD = 0.05  # and is back within this of rest at the end of the pause
SPEED_MARGIN = 1.05  # speeds measured at every physics step vs the robot file's limits
ARM_JOINTS = (
    "LShoulderPitch",
    "LShoulderRoll",
    "LElbowYaw",
    "LElbowRoll",
    "RShoulderPitch",
    "RShoulderRoll",
    "RElbowYaw",
    "RElbowRoll",
)


@pytest.fixture(scope="module")
def speech_then_pause(iva19_dir: Path, tmp_path_factory) -> Path:
    samples, rate = soundfile.read(iva19_dir / "golden" / "synthetic_voice_44k.wav", dtype="int16")
    clip = np.r_[samples[: int(SPEECH_S * rate)], np.zeros(int(PAUSE_S * rate), np.int16)]
    path = tmp_path_factory.mktemp("audio") / "speech_then_pause.wav"
    soundfile.write(path, clip, rate)
    return path


@pytest.mark.slow
def test_daemon_drives_the_simulated_robot_through_the_emulated_bus(
    iva19_model_path: Path, speech_then_pause: Path, tmp_path: Path, short_gil_slices: None
) -> None:
    # The emulated servos stand for hardware with its own processor: their thread inherits the
    # fixture's real-time priority, above the daemon's. On the default scheduler it starved
    # behind the machine's other work (load 10): goals were refused and reads went unanswered
    # for seconds, so the daemon rested for a stalled bus, or no read answered at the end.
    servo_robot = load_robot("nao_dynamixel")
    world = SimWorld(load_robot("nao_sim"))
    record = tmp_path / "session.npz"
    with ServoEmulator(servo_robot, backend=MujocoServoBackend(world, servo_robot), wire_timing=False) as emulator:
        code = main(
            [
                "-q",
                "--port",
                emulator.device_path,
                "--robot",
                "nao_dynamixel",
                "--input",
                str(speech_then_pause),
                "--model",
                str(iva19_model_path),
                "--record",
                str(record),
                "--api-port",
                "0",
            ]
        )
    assert code == 0
    run = np.load(record)
    t, commanded, present = run["t"], run["commanded"], run["present"]
    assert list(run["joint_names"]) == list(servo_robot.joint_names)
    arms = [servo_robot.index(name) for name in ARM_JOINTS]
    rest = servo_robot.rest_pose

    # Everything commanded is inside the limits in force (the record carries them), at the times
    # the limiter bounded each command for (a late cycle's step covers its real elapsed time).
    assert np.all(commanded >= run["pos_min"] - 1e-9) and np.all(commanded <= run["pos_max"] + 1e-9)
    assert limit_ratios(load_record(record))["velocity"] <= 1 + 1e-3

    # The physics, read back over the wire: gestures while speech was heard ...
    # (the servos lag their goals by ~0.05 s, so the window reaches 0.5 s past the speech state).
    speaking = run["speaking"].astype(bool)
    assert speaking.any()
    last_speech_t = np.maximum.accumulate(np.where(speaking, t, -np.inf))
    # A read that some servo missed (a loaded machine slows the emulated physics) still counts for
    # the arm joints that answered.
    arms_read = ~np.isnan(present[:, arms])
    during = (t - last_speech_t <= 0.5)[:, None] & arms_read
    assert during.any() and np.abs(present[:, arms] - rest[arms])[during].max() > GESTURE_RAD
    # ... and rest at the end of the pause (the final reads and the world itself).
    final = (t > t[-1] - 0.5)[:, None] & arms_read
    assert final.any() and np.abs(present[:, arms] - rest[arms])[final].max() < REST_RAD
    world_rest = np.array([rest[servo_robot.index(name)] for name in ARM_JOINTS])
    world_now = world.joint_positions()[[world.robot.index(name) for name in ARM_JOINTS]]
    assert np.abs(world_now - world_rest).max() < REST_RAD

    # No joint in the physics ever moved faster than the robot file allows.
    peak = world.peak_joint_speeds()
    limits = np.array(
        [
            servo_robot.joint(name).vel_max_rad_s if name in servo_robot.joint_names else np.inf
            for name in world.joint_names
        ]
    )
    assert np.all(peak <= SPEED_MARGIN * limits), dict(zip(world.joint_names, (peak / limits).round(2)))
