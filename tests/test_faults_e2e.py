"""Faults end to end: the daemon drives emulated Dynamixel servos over a real pty (the real
dynamixel SDK underneath) while servos stop answering, replies are corrupted, noise hits the
line, and the port disappears and comes back. Never a crash, rest pose where it must, torque off
at exit, clear log lines. (SIGTERM and the other stop signals mid-gesture are test_signals_e2e.py's;
the microphone going away is in test_live_audio.py, which has a sound server to take away.)
"""

from __future__ import annotations

import logging
import sys
import threading
import time

import numpy as np
import pytest
from e2e_helpers import goals_changed_over, wait_for
from fault_helpers import as_hardware
from test_daemon import assert_limits_held, load_record, model_path  # noqa: F401  (session fixture)

from gesture_robot.bench.runtime import speech_with_pauses
from gesture_robot.config import load_config
from gesture_robot.description import load_robot
from gesture_robot.runtime.daemon import Daemon
from gesture_robot.runtime.daemon_options import DaemonOptions
from gesture_robot.sim.emulator import ServoEmulator

ROBOT = "nao_dynamixel"


class LogLines(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())

    def has(self, text: str) -> bool:
        return any(text in line for line in self.lines)


@pytest.fixture(scope="module")
def fault_run(model_path, tmp_path_factory):  # noqa: F811
    """One daemon run through a scripted sequence of faults; what each step saw, for the tests."""
    folder = tmp_path_factory.mktemp("faults")
    robot = load_robot(ROBOT)
    wav = speech_with_pauses(40.0, folder / "speech.wav")
    record = folder / "faults.npz"
    logs = LogLines()
    package_logger = logging.getLogger("gesture_robot")
    saved_level = package_logger.level
    package_logger.setLevel(logging.INFO)
    package_logger.addHandler(logs)
    seen: dict[str, object] = {}
    saved_switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)  # the emulator shares the daemon's GIL here (conftest.short_gil_slices)
    with ServoEmulator(robot, link_path=folder / "ttyEMU0") as emulator:
        as_hardware(emulator)
        config = load_config(
            overrides={"robot.file": ROBOT, "audio.source": str(wav), "model.path": str(model_path), "api.port": 0}
        )
        daemon = Daemon(DaemonOptions(config=config, port=emulator.device_path, record_path=record, duration_s=60))
        result: dict[str, int] = {}
        thread = threading.Thread(target=lambda: result.setdefault("status", daemon.run()), daemon=True)
        thread.start()
        rest = robot.rest_pose
        assert wait_for(
            lambda: daemon.control is not None and np.abs(daemon.control.last_commanded - rest).max() > 0.05, 30
        ), "never gestured"
        silent = robot.joint("LShoulderPitch").servo.id
        emulator.faults.silent_ids.add(silent)
        seen["goals_changed_while_silent"] = goals_changed_over(emulator, 1.0, leaving_out=(silent,))
        emulator.faults.silent_ids.clear()
        emulator.faults.corrupt_ids.add(robot.joint("RElbowRoll").servo.id)
        emulator.faults.noise_bytes_per_s = 3000.0
        time.sleep(1.2)
        seen["alive_after_noise"] = thread.is_alive()
        emulator.faults.corrupt_ids.clear()
        emulator.faults.noise_bytes_per_s = 0.0
        emulator.close_port()
        seen["rested_while_closed"] = wait_for(lambda: "bus stalled" in daemon.stats.resting_reason, 3.0)
        emulator.reopen_port()
        seen["back_after_reopen"] = wait_for(lambda: "bus stalled" not in daemon.stats.resting_reason, 10.0)
        seen["reconnects"] = daemon.bus.stats.reconnects
        daemon.shutdown.request("test: stop")
        thread.join(timeout=20)
        seen["torque"] = {sid: servo.get("torque_enable") for sid, servo in emulator.servos.items()}
        seen["present_rad"] = daemon.bus.tick_map.ticks_to_angles(
            np.array([emulator.present_ticks()[sid] for sid in daemon.bus.servo_ids])
        )
    sys.setswitchinterval(saved_switch)
    package_logger.removeHandler(logs)
    package_logger.setLevel(saved_level)
    return result.get("status"), seen, logs, load_record(record), robot


@pytest.mark.slow
def test_a_silent_servo_is_logged_and_the_others_keep_receiving_goals(fault_run):
    _, seen, logs, _, _ = fault_run
    assert logs.has("does not answer"), logs.lines[-20:]
    assert seen["goals_changed_while_silent"] >= 3


@pytest.mark.slow
def test_corrupted_replies_and_line_noise_neither_crash_nor_break_a_limit(fault_run):
    _, seen, _, record, _ = fault_run
    assert seen["alive_after_noise"]
    assert_limits_held(record)


@pytest.mark.slow
def test_a_closed_port_makes_the_robot_rest_and_it_resumes_after_reconnecting(fault_run):
    _, seen, logs, _, _ = fault_run
    assert seen["rested_while_closed"] and logs.has("resting: bus stalled")
    assert logs.has("serial port lost")
    assert seen["back_after_reopen"] and seen["reconnects"] >= 1


@pytest.mark.slow
def test_the_run_ends_at_rest_with_torque_off_and_exit_status_zero(fault_run):
    status, seen, logs, record, robot = fault_run
    assert status == 0
    assert np.abs(record["commanded"][-1] - robot.rest_pose).max() < 0.01
    assert all(value == 0 for value in seen["torque"].values()), seen["torque"]
    assert logs.has("torque off, bus closed")
