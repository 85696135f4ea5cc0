"""`gesture-robot emulate`: virtual servos of a robot file on a pseudo-terminal, until Ctrl-C."""

from __future__ import annotations

import argparse
import logging
import signal
import threading
import time
from typing import TYPE_CHECKING

from gesture_robot.errors import BusError
from gesture_robot.sim.faults import FAULT_HELP, FaultPlan
from gesture_robot.vendors import SERIAL_PROTOCOLS as PROTOCOLS  # data only: the parser builds without numpy
from gesture_robot.vendors import example_robot

if TYPE_CHECKING:
    from gesture_robot.description import RobotDescription
    from gesture_robot.sim.servo_backend import ServoMotionBackend

log = logging.getLogger(__name__)

EPILOG = f"""\
examples:
  gesture-robot emulate --protocol dynamixel            14 XL330 servos (robots/nao_dynamixel.toml)
  gesture-robot emulate --protocol feetech --link /tmp/ttyEMU
                                                        STS3215 servos at a fixed path
  gesture-robot emulate --protocol dynamixel --fault no-reply:5 --fault noise:500
  gesture-robot emulate --protocol dynamixel --sim      servos moved by the MuJoCo robot's physics
then, in another terminal:
  gesture-robot scan --port /dev/pts/N
  gesture-robot --port /dev/pts/N --robot nao_dynamixel

{FAULT_HELP}
"""


DESCRIPTION = (
    "Open a pseudo-terminal pair, print the device path, and answer on it as the robot file's "
    "servos would: real packets (CRC / checksum checked), every instruction of the protocol, "
    "whole control tables, ids and baud rates from the servos' own registers (a client at "
    "another baud rate gets no answer), goal -> present motion, wire timing at the baud rate, "
    "and injected faults. Any program that talks to a serial servo bus (gesture-robot, the "
    "vendors' SDKs and tools, LeRobot) can use the path."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--protocol", choices=PROTOCOLS, default=PROTOCOLS[0], help=f"wire protocol (default {PROTOCOLS[0]})"
    )
    examples = " / ".join(example_robot(protocol) for protocol in PROTOCOLS)
    p.add_argument("--robot", help=f"robot file whose servos to emulate (default {examples})")
    p.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND[:ID][:VALUE]",
        help="inject a fault (repeatable; see the list below)",
    )
    p.add_argument("--link", metavar="PATH", help="also make PATH a symlink to the device (stable name)")
    p.add_argument(
        "--no-wire-timing",
        action="store_true",
        help="answer at once instead of at the time a real wire at the baud rate would",
    )
    p.add_argument("--sim", action="store_true", help="move the servos with the MuJoCo robot (physics)")
    p.add_argument("--seconds", type=float, default=0.0, help="stop after this long (default: until Ctrl-C)")


def _physics_backend(robot: RobotDescription) -> ServoMotionBackend:
    """The robot's own body model (`robot.model_path`) behind the servos (imported only with --sim:
    MuJoCo is heavy)."""
    from gesture_robot.sim.mujoco_backend import MujocoServoBackend
    from gesture_robot.sim.world import SimWorld

    return MujocoServoBackend(SimWorld(robot), robot)


def run(args: argparse.Namespace) -> int:
    from gesture_robot.description import load_robot
    from gesture_robot.sim.emulator import ServoEmulator

    robot = load_robot(args.robot or example_robot(args.protocol))
    if robot.bus.protocol != args.protocol:
        raise BusError(
            f"robot file {robot.path} is a {robot.bus.protocol} robot but --protocol is "
            f"{args.protocol}; make them agree"
        )
    faults = FaultPlan.parse(args.fault)
    backend = _physics_backend(robot) if args.sim else None
    emulator = ServoEmulator(
        robot, backend=backend, faults=faults, wire_timing=not args.no_wire_timing, link_path=args.link
    )
    # SIGTERM / SIGHUP end the emulator as Ctrl-C does, so the `with` block removes --link's symlink.
    if threading.current_thread() is threading.main_thread():  # signals reach the main thread only
        for signum in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(signum, signal.default_int_handler)
    with emulator:
        print(emulator.device_path, flush=True)
        print(
            f"{len(emulator.servos)} {args.protocol} servos (ids {min(emulator.servos)}..{max(emulator.servos)}) "
            f"from {robot.path} at {emulator.baud} baud; Ctrl-C to stop",
            flush=True,
        )
        deadline = time.monotonic() + args.seconds if args.seconds > 0 else None
        try:
            while deadline is None or time.monotonic() < deadline:
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
    log.info("emulator served %d packets", emulator.stats.packets)
    return 0
