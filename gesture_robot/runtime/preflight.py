"""What the daemon checks before it touches the bus: a problem found after the bus opened means
seconds of a stiff robot (torque on, the model loading) before the one-line error.

- The control rate: the busiest cycle (a goal to every servo, then a read of every present
  position) must fit in one control period on the wire (the vendor entry's wire-cost model,
  `gesture_robot.bench.wire_cost`, at the bus's baud, with Fast Sync Read where the vendor has it:
  the best case, so a rate refused here cannot be served by any bus of that kind). A faster rate
  stalls the bus from its first cycle.
- The speech files (`--input`, `--speak`): their headers (the file exists and decodes, its rate is
  in range, it is not empty), which the model process would otherwise find after the model loaded.
- The control API's address and token: its socket is bound here (`ControlApiServer` refuses a
  reachable API without a token, and a host or port it cannot listen on).
"""

from __future__ import annotations

import math
from pathlib import Path

from gesture_robot.description import RobotDescription
from gesture_robot.errors import ConfigError
from gesture_robot.vendors import SIMULATED_PROTOCOL

#: UART framing: start bit + 8 data bits + stop bit.
BITS_PER_BYTE = 10


def cycle_wire_s(robot: RobotDescription, baud: int) -> float:
    """Seconds on the wire of one write-and-read cycle of every servo of `robot` at `baud`."""
    from gesture_robot.robot.registry import bus_entry, load_part

    wire_cost = load_part(bus_entry(robot).wire_cost)
    total_bytes, replies = wire_cost(robot, True)
    return total_bytes * BITS_PER_BYTE / baud + replies * robot.bus.return_delay_us * 1e-6


def check_rate_served(
    robot: RobotDescription, control_period_s: float, baud: int | None = None, simulated: bool = False
) -> None:
    """A `ConfigError` naming `[control] rate_hz` when the bus cannot serve one cycle per period."""
    if simulated or robot.bus.protocol == SIMULATED_PROTOCOL:
        return
    baud = baud or robot.bus.baud
    wire_s = cycle_wire_s(robot, baud)
    if wire_s <= control_period_s:
        return
    most_hz = math.floor(1.0 / wire_s)
    raise ConfigError(
        None,
        "control.rate_hz",
        f"{1.0 / control_period_s:g} Hz is faster than the {robot.bus.protocol} bus can serve: a cycle "
        f"(a goal to each of {len(robot.joints)} servos, a read of every position) takes "
        f"{wire_s * 1e3:.2f} ms on the wire at {baud} baud",
        f"set [control] rate_hz to at most {most_hz}, or raise the bus baud",
    )


def check_speech_files(*paths: Path | None) -> None:
    """An `AudioError` for the first of `paths` (None: not given) whose header is unusable."""
    from gesture_robot.audio.loading import AudioReader

    for path in paths:
        if path is not None:
            AudioReader(path)
