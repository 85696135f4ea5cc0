"""After a power fault every servo comes back under torque together, not one after another (the
last of 14 was re-enabled 3.85 s after the power returned; a Dynamixel brownout left torque off
up to 1.70 s): the bus finds them all in one probe or torque check and sets them up in one set-up
of sync writes and reads, the profile written and read back before torque goes on. Judged at the
servos: every servo's torque-on after the power returned arrives in the same packet (one time
stamp in the emulator's log), and every goal stays inside the limits. Both vendors; a power loss
(the servos silent meanwhile) and a brownout (they keep answering, their RAM reset). The record
(`--record`) marks the commands the servos never applied (sent while they had no power)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from bus_helpers import emulated_hardware, torqued_bus
from e2e_helpers import wait_for
from fault_helpers import received_limit_check
from test_reconnect import IN_PROCESS_JITTER_S, LoopThread

from gesture_robot.description import RobotDescription, load_robot
from gesture_robot.robot.ticks import TickMap
from gesture_robot.sim.emulator import ServoEmulator

#: How long the power is off in the power-loss case (the issue's: 2 s).
POWER_OFF_S = 2.0
#: The in-process emulator stamps a packet up to this long after it was sent (a thread wake-up):
#: a command sent this close before a torque-on stamp may be the one that carried it (a Feetech
#: servo turns torque on with a position goal).
ARRIVAL_LAG_S = 0.005


def _torque(emulator: ServoEmulator) -> list[int]:
    return [servo.get("torque_enable") for servo in emulator.servos.values()]


def _present_rad(robot: RobotDescription, emulator: ServoEmulator) -> np.ndarray:
    tick_map = TickMap.from_robot(robot)
    ticks = emulator.present_ticks()
    return tick_map.ticks_to_angles(np.array([ticks[sid] for sid in tick_map.servo_ids], dtype=np.float64))


def _torque_ons_after(emulator: ServoEmulator, since_s: float) -> dict[int, float]:
    """Servo id -> arrival time of its first torque-on at or after `since_s`."""
    switches = emulator.received_torque()
    firsts: dict[int, float] = {}
    for t, sid, on in zip(switches.time_s, switches.servo_id, switches.enabled):
        if on and t >= since_s and int(sid) not in firsts:
            firsts[int(sid)] = float(t)
    return firsts


@pytest.mark.parametrize("robot_name", ["nao_dynamixel", "nao_feetech"])
@pytest.mark.parametrize("fault", ["power loss", "brownout"])
def test_every_servo_is_back_under_torque_in_one_set_up_after_a_power_fault(
    robot_name, fault, short_gil_slices, tmp_path
) -> None:
    robot = load_robot(robot_name)
    tick_map = TickMap.from_robot(robot)
    slumped = dict(zip(tick_map.servo_ids, (int(t) for t in tick_map.angles_to_ticks(robot.pos_min))))
    with emulated_hardware(robot, tmp_path) as emulator, torqued_bus(robot, emulator) as bus:
        with LoopThread(robot, bus, bus.read_positions()) as run:
            time.sleep(0.5)  # the loop runs, goals flow
            fault_s = time.monotonic()
            if fault == "power loss":
                emulator.faults.unpowered_ids.update(emulator.servos)
                emulator.power_loss(slumped)
                time.sleep(POWER_OFF_S)
                power_back_s = time.monotonic()
                emulator.faults.unpowered_ids.clear()
            else:
                power_back_s = time.monotonic()
                emulator.power_loss(slumped)  # RAM at power-on values; they never stopped answering
            assert wait_for(lambda: all(_torque(emulator)), 10.0), _torque(emulator)
            assert wait_for(lambda: np.abs(_present_rad(robot, emulator) - robot.rest_pose).max() < 0.02, 15.0)
        check = received_limit_check(emulator, robot, arrival_jitter_s=IN_PROCESS_JITTER_S, sent_s=run.wire_stamps())
        rows, origin_s = run.loop.recorder.rows(), run.loop.recorder.origin_s
    torque_on = _torque_ons_after(emulator, power_back_s)
    assert sorted(torque_on) == sorted(tick_map.servo_ids), torque_on
    assert len(set(torque_on.values())) == 1, {sid: round(t - power_back_s, 3) for sid, t in torque_on.items()}
    assert check.ok, check.summary()
    # The record: no command sent between the fault and a servo's torque-on is marked applied there.
    sent_s = rows["sent_t"] + origin_s
    for index, sid in enumerate(tick_map.servo_ids):
        unpowered = rows["sent"] & (sent_s >= fault_s) & (sent_s < torque_on[sid] - ARRIVAL_LAG_S)
        assert not rows["applied"][unpowered, index].any(), robot.joint_names[index]
        assert rows["applied"][rows["sent"] & (sent_s > torque_on[sid] + 0.1), index].all()
