"""A stop while the bus cannot be reached (the cable pulled, the port gone for good, a servo that
stays silent): the daemon keeps trying for `[control] stop_bus_wait_seconds` to bring the servos
to rest and turn their torque off, and when it could not confirm torque off it says so in one
line and exits non-zero (a supervisor must not see success while servos hold). Judged at the
servos: their Torque Enable registers in the emulator."""

from __future__ import annotations

import logging
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from bus_helpers import open_on_emulator
from e2e_helpers import wait_for
from fault_helpers import as_hardware
from test_daemon import model_path  # noqa: F401  (session fixture)

from gesture_robot.bench.runtime import speech_with_pauses
from gesture_robot.config import load_config
from gesture_robot.description import load_robot
from gesture_robot.runtime import control_loop
from gesture_robot.runtime.daemon import Daemon
from gesture_robot.runtime.daemon_options import DaemonOptions
from gesture_robot.runtime.daemon_stop import TORQUE_NOT_CONFIRMED_STATUS
from gesture_robot.sim.emulator import ServoEmulator


def _torque(emulator: ServoEmulator) -> dict[int, int]:
    return {sid: servo.get("torque_enable") for sid, servo in emulator.servos.items()}


def _later(seconds: float, action) -> threading.Timer:
    timer = threading.Timer(seconds, action)
    timer.start()
    return timer


@pytest.mark.parametrize("robot_name", ["nao_dynamixel", "nao_feetech"])
def test_a_close_while_the_cable_is_pulled_turns_torque_off_once_it_is_back(
    robot_name, short_gil_slices, tmp_path
) -> None:
    robot = load_robot(robot_name)
    with ServoEmulator(robot, link_path=tmp_path / "ttyEMU") as emulator:
        bus = open_on_emulator(robot, emulator, torque_off_within_s=10.0)
        bus.enable_torque(True)
        emulator.close_port()
        bus.read_positions()  # the bus finds the port gone
        replug = _later(0.5, emulator.reopen_port)
        bus.close()
        replug.join()
        assert bus.torque_off_confirmed and bus.torque_off_unconfirmed == ()
        assert not any(_torque(emulator).values()), _torque(emulator)


def test_a_close_with_the_port_gone_for_good_says_torque_off_was_not_confirmed(short_gil_slices, tmp_path) -> None:
    robot = load_robot("nao_dynamixel")
    with ServoEmulator(robot, link_path=tmp_path / "ttyEMU") as emulator:
        bus = open_on_emulator(robot, emulator, torque_off_within_s=0.5)
        bus.enable_torque(True)
        emulator.close_port()
        bus.read_positions()
        bus.close()
    assert not bus.torque_off_confirmed and bus.torque_off_unconfirmed == robot.joint_names


def test_a_close_with_a_servo_that_stays_silent_names_it_and_turns_the_others_off(short_gil_slices, tmp_path) -> None:
    robot = load_robot("nao_dynamixel")
    silent = robot.joint("RElbowRoll").servo.id
    with ServoEmulator(robot, link_path=tmp_path / "ttyEMU") as emulator:
        bus = open_on_emulator(robot, emulator, torque_off_within_s=0.3)
        bus.enable_torque(True)
        emulator.faults.silent_ids.add(silent)
        bus.close()
        torque = _torque(emulator)
    assert not bus.torque_off_confirmed and bus.torque_off_unconfirmed == ("RElbowRoll",)
    assert not any(v for sid, v in torque.items() if sid != silent), torque


class LogLines(logging.Handler):
    """The daemon's messages from INFO up; `errors` those at ERROR and above."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.lines: list[str] = []
        self.errors: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())
        if record.levelno >= logging.ERROR:
            self.errors.append(record.getMessage())


def _stop_with_the_cable_pulled(model: Path, folder: Path, wait_s: float, replug_after_s: float | None) -> dict:
    """The daemon gestures, the cable is pulled, a stop is requested (as SIGTERM and /shutdown
    do); the cable comes back after `replug_after_s` (None: never)."""
    robot = load_robot("nao_dynamixel")
    logs = LogLines()
    logger = logging.getLogger("gesture_robot")
    saved_level = logger.level
    logger.setLevel(logging.INFO)
    logger.addHandler(logs)
    saved_switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)  # the emulator shares the daemon's GIL here (conftest.short_gil_slices)
    seen: dict = {}
    try:
        with ServoEmulator(robot, link_path=folder / "ttyEMU") as emulator:
            as_hardware(emulator)
            config = load_config(
                overrides={
                    "robot.file": "nao_dynamixel",
                    "audio.source": str(speech_with_pauses(30.0, folder / "speech.wav")),
                    "model.path": str(model),
                    "api.port": 0,
                    "control.stop_bus_wait_seconds": wait_s,
                }
            )
            daemon = Daemon(DaemonOptions(config=config, port=emulator.device_path, duration_s=60))
            result: dict[str, int] = {}
            thread = threading.Thread(target=lambda: result.setdefault("status", daemon.run()), daemon=True)
            thread.start()
            assert wait_for(
                lambda: (
                    daemon.control is not None and np.abs(daemon.control.last_commanded - robot.rest_pose).max() > 0.05
                ),
                30,
            ), "never gestured"
            emulator.close_port()
            assert wait_for(lambda: not daemon.bus.connected, 5.0)
            daemon.shutdown.request("test: stop")
            if replug_after_s is not None:
                time.sleep(replug_after_s)
                emulator.reopen_port()
            thread.join(timeout=wait_s + 30)
            seen["stopped"] = not thread.is_alive()
            seen["status"] = result.get("status")
            seen["torque"] = _torque(emulator)
            seen["present_rad"] = daemon.bus.tick_map.ticks_to_angles(
                np.array([emulator.present_ticks()[sid] for sid in daemon.bus.servo_ids], dtype=np.float64)
            )
    finally:
        sys.setswitchinterval(saved_switch)
        logger.removeHandler(logs)
        logger.setLevel(saved_level)
    seen["errors"], seen["messages"] = logs.errors, logs.lines
    seen["rest"] = robot.rest_pose
    return seen


@pytest.mark.slow
def test_a_stop_while_the_cable_is_pulled_rests_and_turns_torque_off_once_it_is_back(model_path, tmp_path) -> None:  # noqa: F811
    seen = _stop_with_the_cable_pulled(model_path, tmp_path, wait_s=20.0, replug_after_s=1.5)
    assert seen["status"] == 0, seen["errors"]
    assert "torque off, bus closed" in seen["messages"]
    assert not any(seen["torque"].values()), seen["torque"]
    assert np.abs(seen["present_rad"] - seen["rest"]).max() < 0.05, seen["present_rad"] - seen["rest"]


@pytest.mark.slow
def test_a_stop_with_the_port_gone_for_good_exits_non_zero_with_one_line(model_path, tmp_path, monkeypatch) -> None:  # noqa: F811
    """What the stop says, not how long the blend to a rest it cannot reach lasts: that blend is
    shortened from 4 s to 0.5 s here (the one above, with the cable back, has its whole blend)."""
    monkeypatch.setattr(control_loop, "SHUTDOWN_BLEND_MAX_S", 0.5)
    seen = _stop_with_the_cable_pulled(model_path, tmp_path, wait_s=1.0, replug_after_s=None)
    assert seen["stopped"]
    assert seen["status"] == TORQUE_NOT_CONFIRMED_STATUS  # a supervisor sees that it could not
    said = [line for line in seen["errors"] if "did not confirm torque off" in line]
    assert len(said) == 1 and "\n" not in said[0], seen["errors"]
    assert "torque off, bus closed" not in seen["messages"]  # a close never claims what it could not confirm
