"""A goal that would go on the wire after the caller's deadline is not sent at all (a goal planned
for an earlier moment that leaves late breaks its own acceleration at the servo: under a loaded
machine a write left 9.5 ms after its plan, 1.8x the acceleration limit at the servo). The port
checks the deadline where the bytes go out; both vendors, on the emulator's pty."""

from __future__ import annotations

import time

import pytest
from bus_helpers import open_on_emulator
from e2e_helpers import wait_for

from gesture_robot.description import load_robot
from gesture_robot.sim.emulator import ServoEmulator


@pytest.mark.parametrize("robot_name", ["nao_dynamixel", "nao_feetech", "op3", "poppy_torso"])
def test_a_goal_past_its_deadline_is_not_sent_and_one_within_it_is(robot_name: str) -> None:
    robot = load_robot(robot_name)
    with ServoEmulator(robot) as emulator:
        bus = open_on_emulator(robot, emulator)
        try:
            bus.enable_torque(True)
            goal = bus.read_positions()
            before = emulator.received_goals().time_s.size
            assert not bus.write_goals(goal, not_after_s=time.monotonic() - 1e-3)
            assert bus.stats.stale_writes == 1 and bus.last_goal_sent_s is None
            time.sleep(0.05)
            assert emulator.received_goals().time_s.size == before  # nothing reached a servo
            deadline = time.monotonic() + 1.0
            assert bus.write_goals(goal + 0.01, not_after_s=deadline)
            assert bus.last_goal_sent_s is not None and bus.last_goal_sent_s <= deadline
            assert wait_for(lambda: emulator.received_goals().time_s.size >= before + len(robot.joints), 10.0)
            assert bus.stats.stale_writes == 1
        finally:
            bus.close()
