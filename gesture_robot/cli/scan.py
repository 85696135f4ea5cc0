"""`gesture-robot scan`: which servos answer on a port, as a table."""

from __future__ import annotations

import argparse
import math

from gesture_robot.config import load_config
from gesture_robot.description import RobotDescription, load_robot
from gesture_robot.description.servo_models import SERVO_MODELS
from gesture_robot.errors import BusError
from gesture_robot.robot.bus import ServoInfo
from gesture_robot.robot.registry import PROTOCOLS, open_bus
from gesture_robot.text_table import format_text_table
from gesture_robot.vendors import example_robot

EPILOG = """\
examples:
  gesture-robot scan --port /dev/ttyUSB0                      Dynamixel 2.0 at the robot file's baud, ids 0..252
  gesture-robot scan --port /dev/ttyUSB0 --protocol feetech   Feetech STS at 1 Mbps
  gesture-robot scan --port /dev/ttyACM0 --baud 57600 --ids 1-20
  gesture-robot emulate --protocol dynamixel --robot nao_dynamixel &   then scan the path it prints
"""


DESCRIPTION = (
    "Ping every id on a servo bus and print what answers: id, model, the joint the robot file "
    "gives it, present angle and hardware errors in words. Use it to check wiring, ids and baud "
    "rate before running the robot."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyUSB0 (or an emulator's path)")
    p.add_argument(
        "--protocol",
        choices=PROTOCOLS,
        default=PROTOCOLS[0],
        help=f"wire protocol: dynamixel (2.0) or feetech (STS/SCS); default {PROTOCOLS[0]}",
    )
    p.add_argument(
        "--baud",
        type=int,
        default=None,
        help="baud rate (default: the robot file's [bus] baud, 1000000 for the shipped robots)",
    )
    p.add_argument("--ids", default="0-252", help="ids to ping, e.g. 1-14 or 1,2,5 (default %(default)s)")
    examples = " / ".join(example_robot(protocol) for protocol in PROTOCOLS)
    p.add_argument("--robot", help=f"robot file naming the joints (default: {examples})")
    p.add_argument(
        "--timeout-ms",
        type=float,
        default=10.0,
        help="extra wait for each reply beyond wire time and adapter latency (default %(default)g)",
    )


def parse_ids(text: str) -> list[int]:
    """'1-3,7' -> [1, 2, 3, 7]; ids must be 0..252."""
    ids: list[int] = []
    try:
        for part in text.split(","):
            low, _, high = part.partition("-")
            ids.extend(range(int(low), int(high or low) + 1))
    except ValueError:
        raise BusError(f"--ids {text!r}: give ids like 1-14 or 1,2,5") from None
    if not ids or min(ids) < 0 or max(ids) > 252:
        raise BusError(f"--ids {text!r}: ids run from 0 to 252")
    return ids


def baud_hint(robot: RobotDescription, tried_baud: int) -> str:
    """What to try when nothing answered: servos at another baud rate stay silent, so the rates a
    servo is likely set to (the robot file's, each model's factory setting) that were not tried."""
    reasons: dict[int, list[str]] = {robot.bus.baud: [robot.path.name]}
    for model in sorted({joint.servo.model for joint in robot.joints if joint.servo}):
        reasons.setdefault(SERVO_MODELS[model].factory_baud_bps, []).append(f"{model} factory setting")
    untried = [f"--baud {rate} ({', '.join(why)})" for rate, why in reasons.items() if rate != tried_baud]
    if not untried:
        return "check servo power and wiring, --protocol and --ids"
    return f"check servo power and wiring, then try {' or '.join(untried)}"


def format_scan(found: list[ServoInfo]) -> str:
    header = ("id", "model", "joint", "angle (rad)", "errors")
    rows = [header] + [
        (
            str(i.servo_id),
            i.model_name or f"#{i.model_number}",
            i.joint_name or "-",
            "-" if i.position_rad is None or math.isnan(i.position_rad) else f"{i.position_rad:+.3f}",
            ", ".join(i.errors) or "none",
        )
        for i in found
    ]
    return format_text_table(rows)


def run(args: argparse.Namespace) -> int:
    robot = load_robot(args.robot or example_robot(args.protocol))
    if robot.bus.protocol != args.protocol:
        raise BusError(
            f"--robot {args.robot} is a {robot.bus.protocol} robot but --protocol is {args.protocol}; make them agree"
        )
    ids = parse_ids(args.ids)
    baud = args.baud or robot.bus.baud
    # A scan runs no control loop; the period only sizes the bus's lock waits, as the daemon's would.
    period_s = load_config().control.control_period_s
    bus = open_bus(
        robot, args.port, probe_only=True, baud=baud, timeout_margin_ms=args.timeout_ms, control_period_s=period_s
    )
    try:
        found = bus.scan(ids)
    finally:
        bus.close()
    if not found:
        print(f"no servo answered on {args.port} at {baud} baud ({args.protocol}); {baud_hint(robot, baud)}")
        return 1
    print(format_scan(found))
    return 0
