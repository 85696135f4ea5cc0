"""The three shipped bodies end to end: NAO-like, ROBOTIS OP3, Poppy Torso.

Each is its robot file, its MJCF and its limits file with sources: it loads, its model simulates
and renders, the generic retargeting puts the model's gestures inside its limits, and the
emulator answers for every servo on its protocol (OP3: protocol 2.0 at 2 Mbps; Poppy: 1.0 with
MX-28 and AX-12A), a goal moving the physics behind it; the commands a lab runs (`emulate --sim`
and `scan`, `--sim --fast`, `render`) take each from its robot file. Retargeting quality is
measured on model output: the robot's upper arms follow the speaker's.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from bus_helpers import REPLY_WAIT_MS
from retarget_helpers import retargeted

from gesture_robot.description import load_robot
from gesture_robot.description.limits_file import load_limits
from gesture_robot.retarget import Retargeter
from gesture_robot.retarget.quality import at_limit_share

BODIES = ("nao_dynamixel", "op3", "poppy_torso")


@pytest.mark.parametrize("name", BODIES)
def test_every_limit_of_a_shipped_body_names_its_source(name: str) -> None:
    robot = load_robot(name)
    limits = load_limits(robot.limits_path)
    for joint in robot.joints:
        assert len(limits[joint.name].source) > 10, joint.name
        assert limits[joint.name].min_rad <= joint.min_rad < joint.max_rad <= limits[joint.name].max_rad


def test_op3_and_poppy_servos_are_the_makers_configuration() -> None:
    op3, poppy = load_robot("op3"), load_robot("poppy_torso")
    assert (op3.bus.protocol_version, op3.bus.baud) == (2.0, 2_000_000)
    assert sorted(j.servo.id for j in op3.joints) == list(range(1, 21))
    assert {j.servo.model for j in op3.joints} == {"XM430-W350"}
    assert op3.joint("l_hip_roll").servo.zero_offset_ticks == 2048 - 23  # offset.yaml -0.0358 rad
    assert poppy.bus.protocol_version == 1.0
    assert sorted(j.servo.id for j in poppy.joints) == [33, 34, 35, 36, 37, 41, 42, 43, 44, 51, 52, 53, 54]
    assert poppy.joint("head_y").servo.model == "AX-12A" and poppy.joint("bust_x").servo.model == "MX-28"
    assert poppy.chains["torso"] == ("abs_z", "bust_y", "bust_x") and len(poppy.chains["left_arm"]) == 4
    assert len(op3.chains["left_arm"]) == 3 and len(op3.chains["head"]) == 2


@pytest.fixture(scope="module")
def gestures():
    """The default model's output for a few seconds of voice-like sound (positions, joint names)."""
    from gesture_robot.bench.features import voice_like
    from gesture_robot.model import load_model

    model = load_model()
    return model.generate(voice_like(6.0, 16000), 16000), model.joint_names


def _upper_arm_correlation(retargeter: Retargeter, positions: np.ndarray, angles: np.ndarray, chain: str) -> float:
    from gesture_robot.retarget.quality import human_segments, robot_segments, vector_correlation

    human = human_segments(retargeter, positions, "left" if chain == "left_arm" else "right")[:, 0]
    robot = robot_segments(retargeter, angles, chain)[:, 0]
    defined = np.isfinite(human).all(axis=1)
    return vector_correlation(human[defined], robot[defined])


@pytest.mark.parametrize("name", BODIES)
def test_gestures_stay_inside_the_limits_and_the_upper_arms_follow_the_speaker(name: str, gestures) -> None:
    positions, joint_names = gestures
    robot, retargeter, angles = retargeted(name, positions, joint_names)
    assert np.all(angles >= robot.pos_min) and np.all(angles <= robot.pos_max)
    at_limit = at_limit_share(retargeter, angles)
    assert at_limit.max() < 0.02, dict(zip(robot.joint_names, at_limit.round(3)))
    for chain in ("left_arm", "right_arm"):
        assert _upper_arm_correlation(retargeter, positions, angles, chain) > 0.8


@pytest.mark.parametrize("name", ("op3", "poppy_torso"))
def test_the_emulator_serves_every_servo_of_the_body_and_its_physics_follows(name: str) -> None:
    from gesture_robot.robot.registry import open_bus
    from gesture_robot.sim.emulator import ServoEmulator
    from gesture_robot.sim.mujoco_backend import MujocoServoBackend
    from gesture_robot.sim.world import SimWorld

    robot = load_robot(name)
    world = SimWorld(robot)
    joint = robot.chains["left_arm"][0]
    index = robot.index(joint)
    goal = robot.rest_pose.copy()
    goal[index] = robot.rest_pose[index] + 0.3
    with ServoEmulator(robot, backend=MujocoServoBackend(world, robot), wire_timing=False) as emulator:
        bus = open_bus(robot, emulator.device_path, control_period_s=0.01, timeout_margin_ms=REPLY_WAIT_MS)
        try:
            ids = sorted(j.servo.id for j in robot.joints)
            assert sorted(info.servo_id for info in bus.scan()) == ids
            # The scan sees a servo that is not there: one taken off the cable is missing, only it.
            emulator.plugged_ids.discard(ids[-1])
            assert sorted(info.servo_id for info in bus.scan()) == ids[:-1]
            emulator.plugged_ids.add(ids[-1])
            bus.enable_torque(True)
            deadline = time.monotonic() + 30.0  # a wait for the physics, not a timing assertion
            while time.monotonic() < deadline and abs(world.joint_positions()[index] - goal[index]) > 0.03:
                bus.write_goals(goal)
                time.sleep(0.01)
            present = bus.read_positions()
        finally:
            bus.close()
    assert present[index] == pytest.approx(goal[index], abs=0.05)


@pytest.mark.parametrize("name", ("op3", "poppy_torso"))
def test_emulate_and_scan_commands_serve_and_find_every_servo_of_the_body(name: str, tmp_path, capsys) -> None:
    """As a lab runs them: `gesture-robot emulate --robot NAME --sim` in its own process, then `scan`
    on the link it makes: every servo with its model and joint, on the body's protocol and baud."""
    import os
    import signal
    import subprocess
    import sys

    from e2e_helpers import wait_for

    from gesture_robot.cli import main

    robot = load_robot(name)
    link = tmp_path / "ttyBODY"
    emulate = subprocess.Popen(
        [sys.executable, "-m", "gesture_robot", "emulate", "--robot", name, "--sim", "--link", str(link)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    try:
        assert wait_for(link.exists, 120.0), "the emulator made its link"  # a wait, not a timing assertion
        ids = sorted(j.servo.id for j in robot.joints)
        code = main(
            ["scan", "--port", str(link), "--robot", name, "--ids", ",".join(map(str, ids))]
            + ["--timeout-ms", str(REPLY_WAIT_MS)]
        )
    finally:
        emulate.send_signal(signal.SIGTERM)
        out, err = emulate.communicate(timeout=60)
    assert code == 0 and emulate.returncode == 0, err[-2000:]
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[2:]]
    assert [int(row[0]) for row in rows] == ids
    by_id = {j.servo.id: j for j in robot.joints}
    assert [(row[1], row[2]) for row in rows] == [(by_id[i].servo.model, by_id[i].name) for i in ids]
    assert f"{len(ids)} dynamixel servos" in out and not link.exists()


@pytest.fixture(scope="module")
def short_speech(tmp_path_factory):
    """2 s of voice-like sound and 0.5 s of silence (16 kHz WAV)."""
    import soundfile

    from gesture_robot.bench.features import voice_like

    path = tmp_path_factory.mktemp("speech") / "short.wav"
    soundfile.write(path, np.concatenate([voice_like(2.0, 16000), np.zeros(8000, np.float32)]), 16000)
    return path


@pytest.mark.parametrize("name", ("op3", "poppy_torso"))
def test_sim_and_render_commands_run_the_body_from_its_robot_file(name: str, short_speech, tmp_path) -> None:
    """`gesture-robot --robot NAME --sim --fast` drives the body's own model (every command inside its
    limits, the arms gesturing, OP3's legs holding their stance) and `gesture-robot render --robot NAME`
    draws it."""
    import os
    import subprocess
    import sys

    from gesture_robot.cli import main
    from gesture_robot.runtime.recorder import load_record

    robot = load_robot(name)
    record_path = tmp_path / "run.npz"
    command = ["--robot", name, "--sim", "--fast", "--input", str(short_speech), "--record", str(record_path)]
    done = subprocess.run(
        [sys.executable, "-m", "gesture_robot", *command, "--api-port", "0"],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    assert done.returncode == 0, done.stderr[-3000:]
    record = load_record(record_path)
    assert list(record["joint_names"]) == list(robot.joint_names)
    commanded = record["commanded"]
    assert np.all(commanded >= robot.pos_min - 1e-9) and np.all(commanded <= robot.pos_max + 1e-9)
    arms = [robot.index(robot.chains[chain][0]) for chain in ("left_arm", "right_arm")]
    assert np.ptp(commanded[:, arms], axis=0).max() > 0.02, "the arms gestured"
    # Joints in no chain (OP3's legs) hold their stance: commanded at rest, and the physics keeps them there.
    held = [i for i, n in enumerate(robot.joint_names) if not any(n in c for c in robot.chains.values())]
    assert len(held) == {"op3": 12, "poppy_torso": 0}[name]  # OP3's 12 leg joints; all of Poppy's are in chains
    assert np.array_equal(commanded[:, held], np.broadcast_to(robot.rest_pose[held], commanded[:, held].shape))
    assert np.abs(record["present"][:, held] - robot.rest_pose[held]).max(initial=0.0) < 0.01
    video, still = tmp_path / f"{name}.mp4", tmp_path / f"{name}.png"
    render = ["render", str(short_speech), "-o", str(video), "--robot", name, "--size", "160x120"]
    assert main([*render, "--still", str(still)]) == 0
    assert video.stat().st_size > 1000 and still.stat().st_size > 1000


@pytest.mark.parametrize("name", ("op3", "poppy_torso"))
def test_the_body_renders_from_its_own_cameras(name: str) -> None:
    from gesture_robot.sim.world import SimWorld

    with SimWorld(load_robot(name)) as world:
        world.step(0.2)
        for camera in ("front", "three_quarter"):
            frame = world.render(camera, 160, 120)
            assert frame.shape == (120, 160, 3) and frame.std() > 10
