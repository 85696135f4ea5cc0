"""FeetechBus driving the real scservo_sdk against the emulator over a real pty."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from bus_helpers import CONTROL_PERIOD_S, MARGIN_MS, hold_goal, open_on_emulator, write_scs_head_robot

from gesture_robot.description import RobotDescription, load_robot
from gesture_robot.errors import BusError
from gesture_robot.robot import control_tables as ct
from gesture_robot.robot.feetech import FeetechBus
from gesture_robot.sim.emulator import ServoEmulator


@pytest.fixture(scope="module")
def robot() -> RobotDescription:
    return load_robot("nao_feetech")


@pytest.fixture
def emulator(robot: RobotDescription) -> Iterator[ServoEmulator]:
    with ServoEmulator(robot) as emu:
        yield emu


def _open(robot: RobotDescription, emulator: ServoEmulator, **options: object) -> FeetechBus:
    return open_on_emulator(robot, emulator, **options)


def test_sts_and_scs_buses_cannot_share_a_process(
    robot: RobotDescription, emulator: ServoEmulator, tmp_path: Path
) -> None:
    scs = write_scs_head_robot(tmp_path)
    sts_bus = _open(robot, emulator)
    try:
        with ServoEmulator(scs) as scs_emulator:
            with pytest.raises(BusError, match="one byte order per process"):
                FeetechBus(
                    scs, scs_emulator.device_path, control_period_s=CONTROL_PERIOD_S, timeout_margin_ms=MARGIN_MS
                ).open()
    finally:
        sts_bus.close()


def test_scs_servos_talk_big_endian_with_1024_steps(robot: RobotDescription, tmp_path: Path) -> None:
    scs = write_scs_head_robot(tmp_path)
    with ServoEmulator(scs) as emulator:
        bus = _open(scs, emulator)
        try:
            bus.enable_torque(True)
            goal = np.clip(scs.rest_pose + 0.1, scs.pos_min, scs.pos_max)
            present = hold_goal(bus, goal, seconds=0.5)
        finally:
            bus.close()
        servo = emulator.servo(1)
        assert servo.little_endian is False
        raw = bytes(servo.memory[42:44])
        assert int.from_bytes(raw, "big") == servo.goals.last_ticks
    # One tick of a 1024-step / 300 deg servo is 5.1 mrad.
    assert np.abs(present - goal).max() < 6e-3


def test_mixing_sts_and_scs_in_one_robot_file_is_refused(robot: RobotDescription, tmp_path: Path) -> None:
    text = (
        Path(robot.path)
        .read_text()
        .replace(
            'servo = { id = 14, model = "STS3215", direction = 1, zero_offset_ticks = 2048 }',
            'servo = { id = 14, model = "SCS0009", direction = 1, zero_offset_ticks = 512 }',
        )
    )
    path = tmp_path / "mixed.toml"
    path.write_text(text)
    with pytest.raises(BusError, match="mixes STS and SCS"):
        FeetechBus(load_robot(path), "/dev/null", control_period_s=CONTROL_PERIOD_S)


def test_sign_magnitude_round_trips_for_negative_speeds() -> None:
    raw = ct.to_sign_magnitude(-300, ct.FEETECH_POSITION_SIGN_BIT)
    assert raw == 300 | 0x8000
    assert ct.from_sign_magnitude(raw, ct.FEETECH_POSITION_SIGN_BIT) == -300


def test_open_relocks_eeprom_after_writing_the_angle_limits(robot: RobotDescription, emulator: ServoEmulator) -> None:
    bus = _open(robot, emulator)
    bus.close()
    assert all(emulator.servo(joint.servo.id).get("lock") == 1 for joint in robot.joints)
