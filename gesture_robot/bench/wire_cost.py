"""Bytes on the wire of one control cycle, per vendor: the bench's wire-time model.

One cycle is a sync write of every servo's goal and a read of every present position. Each
function takes the robot and whether the bus uses Fast Sync Read, and returns (bytes on the
wire, status packets); `gesture_robot.vendors` names one per vendor. Packet layouts: ROBOTIS
e-Manual "Protocol 2.0" and "Protocol 1.0", Feetech SCS protocol manual; each servo's part of the
goal write is what the bus sends (`tests/test_bus_bench.py` counts the bytes of a cycle against
the emulator).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from gesture_robot.robot import control_tables as ct

if TYPE_CHECKING:
    from gesture_robot.description import RobotDescription

#: Protocol 2.0 framing: header 4 + id 1 + length 2 + instruction 1 + CRC 2.
_DXL2_OVERHEAD = 10
#: Protocol 1.0 / Feetech framing: header 2 + id 1 + length 1 + instruction 1 + checksum 1.
_ONE_ZERO_OVERHEAD = 6


def dynamixel2_cycle(robot: RobotDescription, fast_sync_read: bool) -> tuple[int, int]:
    """Sync write 14 + n*(1+4); sync read request 14 + n; replies n*(11+4), or one Fast Sync Read
    reply 8 + n*(4+4) (4-byte positions)."""
    n_servos = len(robot.joints)
    request = (_DXL2_OVERHEAD + 4) + n_servos * 5 + (_DXL2_OVERHEAD + 4) + n_servos
    if fast_sync_read:
        return request + 8 + n_servos * 8, 1
    return request + n_servos * (_DXL2_OVERHEAD + 1 + 4), n_servos


def dynamixel1_cycle(robot: RobotDescription, fast_sync_read: bool) -> tuple[int, int]:
    """Protocol 1.0 (AX / MX) has no Sync Read: sync write 8 + n*(1+2), then per servo a Read
    request of 8 bytes and its 8-byte status (2-byte positions)."""
    n_servos = len(robot.joints)
    return (_ONE_ZERO_OVERHEAD + 2) + n_servos * 3 + n_servos * (8 + 8), n_servos


def feetech_cycle(robot: RobotDescription, fast_sync_read: bool) -> tuple[int, int]:
    """Sync write 8 + n*(1+g), g the goal block (`ct.feetech_goal_block`: 7 bytes on STS, which
    carry the profile with every goal, 2 on SCS); Sync Read request 8 + n; replies n*(6+2)
    (2-byte positions)."""
    n_servos = len(robot.joints)
    goal_bytes = ct.feetech_goal_block(int(robot.servos()[0].model.protocol_version))[1]
    write = (_ONE_ZERO_OVERHEAD + 2) + n_servos * (1 + goal_bytes)
    return write + (_ONE_ZERO_OVERHEAD + 2) + n_servos + n_servos * (_ONE_ZERO_OVERHEAD + 2), n_servos
