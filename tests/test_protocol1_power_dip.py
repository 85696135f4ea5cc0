"""Dynamixel protocol 1.0 servos (Poppy Torso's AX-12A and MX-28) come back under torque only after
their profile is written and read back, also after a power dip too short for any check to find
them silent (< 100 ms: the presence checks run every 0.1 s). After the dip their RAM is at
power-on values: torque off, Moving Speed 0 (an AX/MX's "no limit": the motor's full speed) and,
on an MX-28, Goal Acceleration 0 ("no control over acceleration"). Judged at the servos: every
torque-on after the dip finds the servo's Moving Speed (and an MX's Goal Acceleration) at the
values the bus wrote, never 0, and the servo was asked to read them back after the dip and before
that torque-on; every goal received keeps the joint limits."""

from __future__ import annotations

import time

import numpy as np
from bus_helpers import emulated_hardware, torqued_bus
from e2e_helpers import wait_for
from fault_helpers import received_limit_check
from test_reconnect import IN_PROCESS_JITTER_S, LoopThread

from gesture_robot.description import load_robot
from gesture_robot.robot.ticks import TickMap
from gesture_robot.sim.servo_table import VirtualServo

#: How long the servos have no power (s): shorter than the bus's presence checks' 0.1 s.
DIP_S = 0.04
PROFILE = ("moving_speed", "goal_acceleration")


class ProfileAtTorqueOn:
    """Logs, for one emulated servo, every read of a profile register and, at every torque-on, the
    profile registers' values then (time.monotonic)."""

    def __init__(self, servo: VirtualServo):
        self.servo = servo
        self.names = [name for name in PROFILE if servo.has(name)]
        self.reads_s: dict[str, list[float]] = {name: [] for name in self.names}
        self.torque_ons: list[tuple[float, dict[str, int]]] = []
        read, torque_write = servo.read, servo.on_torque_write

        def logged_read(address: int, length: int) -> bytes:
            for name in self.names:
                register = servo.table[name]
                if address <= register.address and register.address + register.size <= address + length:
                    self.reads_s[name].append(time.monotonic())
            return read(address, length)

        def logged_torque_write() -> None:
            if servo.get("torque_enable"):
                self.torque_ons.append((time.monotonic(), {n: servo.get(n) for n in self.names}))
            torque_write()

        servo.read = logged_read  # type: ignore[method-assign]
        servo.on_torque_write = logged_torque_write  # type: ignore[method-assign]


def test_ax_and_mx_servos_come_back_under_torque_only_with_their_profile_read_back_after_a_short_dip(
    short_gil_slices, tmp_path
) -> None:
    robot = load_robot("poppy_torso")
    tick_map = TickMap.from_robot(robot)
    with emulated_hardware(robot, tmp_path) as emulator:
        with torqued_bus(robot, emulator) as bus:
            logs = {sid: ProfileAtTorqueOn(servo) for sid, servo in emulator.servos.items()}
            with LoopThread(robot, bus, bus.read_positions()) as run:
                time.sleep(0.3)
                emulator.faults.unpowered_ids.update(emulator.servos)
                dipped_s = time.monotonic()
                time.sleep(DIP_S)
                slumped = tick_map.angles_to_ticks(np.clip(robot.rest_pose - 0.2, robot.pos_min, robot.pos_max))
                emulator.power_loss(dict(zip(tick_map.servo_ids, (int(t) for t in slumped))))
                emulator.faults.unpowered_ids.clear()
                back = lambda: all(any(t > dipped_s for t, _ in log.torque_ons) for log in logs.values())  # noqa: E731
                assert wait_for(back, 10.0), "not every servo came back under torque"
                time.sleep(0.3)
            wire_s = run.wire_stamps()
        check = received_limit_check(emulator, robot, arrival_jitter_s=IN_PROCESS_JITTER_S, sent_s=wire_s)
    for sid, log in logs.items():
        joint = robot.joints[tick_map.servo_ids.index(sid)].name
        first_on_s, profile = next((t, p) for t, p in log.torque_ons if t > dipped_s)
        assert log.names and all(profile[name] > 0 for name in log.names), (joint, profile)
        for name, reads_s in log.reads_s.items():
            assert any(dipped_s < t < first_on_s for t in reads_s), f"{joint}: torque on before {name} was read back"
    assert any("goal_acceleration" in log.names for log in logs.values())  # the MX-28s were judged too
    assert check.ok, check.summary()
