"""What the servo-bus tests share: a bus opened on an emulator, and a control loop holding a goal."""

from __future__ import annotations

import time
from typing import TypeVar

import numpy as np

from gesture_robot.description import RobotDescription
from gesture_robot.robot.transaction import SdkServoBus
from gesture_robot.sim.emulator import ServoEmulator

#: Generous timeouts: the test machine is shared and busy; the fault tests use late replies far beyond it.
MARGIN_MS = 25.0

BusT = TypeVar("BusT", bound=SdkServoBus)


def open_bus(bus_class: type[BusT], robot: RobotDescription, emulator: ServoEmulator,
             **options: object) -> BusT:
    """`bus_class` on the emulator's port with the test margin, opened."""
    bus = bus_class(robot, emulator.device_path, timeout_margin_ms=MARGIN_MS, **options)
    bus.open()
    return bus


def hold_goal(bus: SdkServoBus, goal_rad: np.ndarray, seconds: float) -> np.ndarray:
    """Send `goal_rad` every 20 ms for `seconds`, as a control loop holding a target would, then
    read the present angles (rad, robot joint order)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        bus.write_goals(goal_rad)
        time.sleep(0.02)
    return bus.read_positions()
