"""What the servo-bus tests share: a bus opened on an emulator, and a control loop holding a goal."""

from __future__ import annotations

import queue
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from fault_helpers import as_hardware

from gesture_robot.config import load_config
from gesture_robot.control import GestureController
from gesture_robot.description import RobotDescription, load_robot
from gesture_robot.retarget import TRINITY46_JOINT_NAMES, Retargeter
from gesture_robot.robot.bus import ServoBus
from gesture_robot.robot.registry import open_bus
from gesture_robot.robot.sdk_bus import SdkServoBus
from gesture_robot.runtime.clocks import Clock
from gesture_robot.runtime.control_loop import ControlLoop
from gesture_robot.runtime.latency import RuntimeStats
from gesture_robot.runtime.recorder import CommandRecorder
from gesture_robot.runtime.watchdog import Watchdog
from gesture_robot.sim.emulator import ServoEmulator

#: The control period the bus tests run at: the daemon's (config/default.toml).
CONTROL_PERIOD_S = load_config().control.control_period_s
#: Generous timeouts: the test machine is shared and busy; the fault tests use late replies far beyond it.
MARGIN_MS = 25.0
#: How long a test that must find every servo waits for each reply beyond wire time (ms): a wait, not
#: a timing assertion. The emulator with MuJoCo physics simulates the physics due since its last
#: packet before it answers (OP3's: up to 55 ms at load 12 under `nice 10`), so a margin in
#: milliseconds lost servos on a busy machine; a present servo always answers, a missing one costs
#: this once.
REPLY_WAIT_MS = 1000.0


def open_on_emulator(robot: RobotDescription, emulator: ServoEmulator, **options: object) -> SdkServoBus:
    """The registry's bus for `robot` on the emulator's port with the test margin, opened."""
    options.setdefault("control_period_s", CONTROL_PERIOD_S)
    options.setdefault("timeout_margin_ms", MARGIN_MS)
    return open_bus(robot, emulator.device_path, **options)


@contextmanager
def emulated_hardware(robot: RobotDescription, folder: Path) -> Iterator[ServoEmulator]:
    """`robot`'s servos emulated behind `folder`/ttyEMU, stamping arrivals as hardware would
    (`fault_helpers.as_hardware`: when they arrive, whatever this process does)."""
    with ServoEmulator(robot, link_path=folder / "ttyEMU") as emulator:
        as_hardware(emulator)
        yield emulator


@contextmanager
def torqued_bus(robot: RobotDescription, emulator: ServoEmulator, **options: object) -> Iterator[SdkServoBus]:
    """The bus opened on the emulator (`open_on_emulator`) with torque on; closed (torque off) on the way out."""
    bus = open_on_emulator(robot, emulator, **options)
    try:
        bus.enable_torque(True)
        yield bus
    finally:
        bus.close()


def recording_loop(robot: RobotDescription, bus: ServoBus, controller: GestureController, clock: Clock) -> ControlLoop:
    """A control loop for `controller` on `bus` that records every cycle (no poses come: the
    controller homes and holds), with the daemon's bus stall limit."""
    return ControlLoop(
        robot,
        bus,
        controller,
        Retargeter.for_skeleton(robot, TRINITY46_JOINT_NAMES),
        queue.Queue(),
        clock,
        20.0,
        Watchdog(clock, {}),
        RuntimeStats(0.0),
        CommandRecorder(robot, controller.control_period_s),
        bus_stall_s=load_config().watchdog.bus_stall_seconds,
    )


def write_ax12_robot_file(folder: Path) -> Path:
    """nao_dynamixel's 14 joints on AX-12A servos over protocol 1.0 (1024 ticks over 300 deg,
    centred at 512), written to `folder`; returns the file's path."""
    text = (
        Path(load_robot("nao_dynamixel").path)
        .read_text()
        .replace('model = "XL330-M288"', 'model = "AX-12A"')
        .replace("zero_offset_ticks = 2048", "zero_offset_ticks = 512")
        .replace("protocol_version = 2.0", "protocol_version = 1.0")
    )
    path = folder / "nao_ax12.toml"
    path.write_text(text)
    return path


def hold_goal(bus: SdkServoBus, goal_rad: np.ndarray, seconds: float) -> np.ndarray:
    """Send `goal_rad` every 20 ms for `seconds`, as a control loop holding a target would, then
    read the present angles (rad, robot joint order)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        bus.write_goals(goal_rad)
        time.sleep(0.02)
    return bus.read_positions()


def write_scs_head_robot(folder: Path) -> RobotDescription:
    """Three joints on SCS0009 servos (Feetech protocol 1: 1024 steps over 300 deg, big-endian, Goal
    Position alone in the goal write), the robot file written into `folder` and loaded."""
    joints = "".join(
        f"[joints.{name}]\nmin_rad = -0.5\nmax_rad = 0.5\nacc_max_rad_s2 = 20.0\njerk_max_rad_s3 = 400.0\n"
        f'rest_rad = 0.0\nservo = {{ id = {servo_id}, model = "SCS0009", zero_offset_ticks = 512 }}\n\n'
        for servo_id, name in enumerate(("HeadYaw", "HeadPitch", "LWristYaw"), start=1)
    )
    path = folder / "scs_head.toml"
    path.write_text(f'name = "SCS head"\n\n[bus]\nprotocol = "feetech"\nprotocol_version = 1\n\n{joints}')
    return load_robot(path)
