"""The servo vendors, one entry each: everything the program needs to know about a serial bus kind.

Data only (names of modules and classes as strings, no imports of them), so that every layer can
read it: `description` checks a robot file's `bus.protocol` against `ROBOT_FILE_PROTOCOLS`, the
command lines offer `SERIAL_PROTOCOLS`, and `gesture_robot.robot.registry` (the bus),
`gesture_robot.sim.emulator` (the virtual servos) and `gesture_robot.bench.bus` (the wire-time
model) import the parts an entry names only when that vendor is used, so one vendor's SDK never
loads for another's bus.

A reference is "module:attribute". The entries are named tuples, not dataclasses: every command
line reads this module, and `dataclasses` (through `inspect`) was a fifth of `say`'s own imports.
Adding a vendor is one `VendorEntry` below plus the modules it names; `tests/test_bus_registry.py`
fails for an entry whose parts are missing or of the wrong kind.
"""

from __future__ import annotations

from typing import NamedTuple

#: The protocol a robot file names for the simulated robot (no serial bus, no vendor entry).
SIMULATED_PROTOCOL = "mujoco"
#: The shipped robot file of the simulated robot: what `--sim` drives, and the robot of the offline
#: commands (render, retarget, evaluate --words, bench) where none is named.
SIMULATED_ROBOT = "nao_sim"


class EmulatorParts(NamedTuple):
    """What `ServoEmulator` needs to play a vendor's servos on a pty.

    `servo`: the `VirtualServo` subclass (its control table and rules); `wire`: the
    `PacketStream` subclass that frames the vendor's packets; `responder`: the `Responder`
    subclass that answers its instructions."""

    servo: str
    wire: str
    responder: str


class VendorEntry(NamedTuple):
    """One kind of serial bus: robot files with `protocol` (and `protocol_version`, where not
    None) are driven by `module.class_name`, emulated by `emulator`, and timed on the wire by
    `wire_cost` (a function `(robot, fast_sync_read) -> (bytes on the wire, status packets)`
    of one control cycle, for the bench). `example_robot`: the shipped robot file a command line
    uses when it names only the protocol (`--protocol feetech`), None where another entry of the
    same protocol gives it."""

    protocol: str
    protocol_version: float | None
    module: str
    class_name: str
    summary: str
    emulator: EmulatorParts
    wire_cost: str
    example_robot: str | None


VENDORS: tuple[VendorEntry, ...] = (
    VendorEntry(
        "dynamixel",
        2.0,
        "gesture_robot.robot.dynamixel",
        "DynamixelBus",
        "Dynamixel protocol 2.0 (X series) on dynamixel-sdk",
        EmulatorParts(
            "gesture_robot.sim.servo_table_x:DynamixelServo",
            "gesture_robot.sim.dxl_wire:PacketParser",
            "gesture_robot.sim.dxl2_responder:Protocol2Responder",
        ),
        "gesture_robot.bench.wire_cost:dynamixel2_cycle",
        "nao_dynamixel",
    ),
    VendorEntry(
        "dynamixel",
        1.0,
        "gesture_robot.robot.dynamixel_p1",
        "DynamixelProtocol1Bus",
        "Dynamixel protocol 1.0 (AX / MX) on dynamixel-sdk",
        EmulatorParts(
            "gesture_robot.sim.servo_table_p1:DynamixelP1Servo",
            "gesture_robot.sim.feetech_wire:PacketParser",
            "gesture_robot.sim.one_zero_responder:Protocol1Responder",
        ),
        "gesture_robot.bench.wire_cost:dynamixel1_cycle",
        None,
    ),
    VendorEntry(
        "feetech",
        None,
        "gesture_robot.robot.feetech",
        "FeetechBus",
        "Feetech STS / SCS on feetech-servo-sdk",
        EmulatorParts(
            "gesture_robot.sim.servo_table_feetech:FeetechServo",
            "gesture_robot.sim.feetech_wire:PacketParser",
            "gesture_robot.sim.one_zero_responder:FeetechResponder",
        ),
        "gesture_robot.bench.wire_cost:feetech_cycle",
        "nao_feetech",
    ),
)

#: The bus protocols a robot file may name for a serial port, in the order the CLI lists them.
SERIAL_PROTOCOLS: tuple[str, ...] = tuple(dict.fromkeys(entry.protocol for entry in VENDORS))
#: Every `bus.protocol` a robot file may give.
ROBOT_FILE_PROTOCOLS: tuple[str, ...] = (*SERIAL_PROTOCOLS, SIMULATED_PROTOCOL)


def example_robot(protocol: str) -> str:
    """The shipped robot file for a command line that names only `protocol` (one of `SERIAL_PROTOCOLS`)."""
    return next(entry.example_robot for entry in VENDORS if entry.protocol == protocol and entry.example_robot)
