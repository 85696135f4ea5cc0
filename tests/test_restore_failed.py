"""A servo whose set-up after a power loss or reconnect got no reply (its torque may have come on
at its present position, while the caller's plan was never re-seeded from there) gets no goals
until it is set up anew: it is left out as a silent servo, and the re-probe sets it up again.
Before, it was back in the sync writes at once, and the next goal was a jump: 35x the velocity
limit at a servo back from a power loss on a loaded machine. Both vendors, on the emulator."""

from __future__ import annotations

import time

import numpy as np
import pytest
from bus_helpers import open_on_emulator
from e2e_helpers import wait_for

from gesture_robot.description import load_robot
from gesture_robot.sim.emulator import ServoEmulator


@pytest.mark.parametrize("robot_name", ["nao_dynamixel", "nao_feetech"])
def test_a_servo_whose_set_up_failed_gets_no_goal_until_it_is_set_up_again(robot_name: str) -> None:
    robot = load_robot(robot_name)
    sid = robot.joint("RElbowYaw").servo.id
    with ServoEmulator(robot) as emulator:
        bus = open_on_emulator(robot, emulator)
        try:
            bus.enable_torque(True)
            goal = bus.read_positions()
            emulator.faults.late_ids[sid] = 1.0  # its replies come too late: every step times out
            with bus._lock:
                assert not bus._restore_torque_locked(sid, lost_power=True)
            assert robot.joint_names[robot.index("RElbowYaw")] in bus.stats.not_responding
            before = emulator.received_goals().time_s.size
            assert bus.write_goals(goal + 0.01)
            assert wait_for(lambda: emulator.received_goals().time_s.size >= before + len(robot.joints) - 1, 10.0)
            time.sleep(0.05)
            received = emulator.received_goals()
            assert not np.any(received.servo_id[before:] == sid)  # nothing for the one being set up
            emulator.faults.late_ids.clear()
            assert wait_for(lambda: (bus.read_positions() is not None) and bus.take_reseed() is not None, 5.0)
            assert sid not in bus._silent
        finally:
            bus.close()
