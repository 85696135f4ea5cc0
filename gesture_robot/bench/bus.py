"""Servo bus speed: one control cycle (sync write of 14 goals + sync read of 14 positions).

Goal: against the emulator with the wire's timing modelled (10 bits per
byte at 1 Mbps, plus each servo's return delay) a cycle takes at most 1.5x the wire time, i.e.
the host side (SDK, our bus layer, the pty) adds at most half again. With `--port` the same
cycle is measured on a real bus. Also measured: what one servo that does not answer costs in a
read (our packet timeout, against the ~34 ms the SDKs' fixed 16 ms latency assumption gives).
"""

from __future__ import annotations

import logging
import time

import numpy as np
from tqdm import tqdm

from gesture_robot.bench import BenchOptions, BenchRow, Goal
from gesture_robot.description import RobotDescription, load_robot
from gesture_robot.robot.registry import PROTOCOLS, bus_entry, load_part, open_bus
from gesture_robot.robot.sdk_bus import SdkServoBus
from gesture_robot.vendors import example_robot

log = logging.getLogger(__name__)

AREA = "bus"
GOAL_RATIO = 1.5  # cycle within 1.5x of the wire time
SDK_MISSING_SERVO_MS = 34.0  # both SDKs: 2 * LATENCY_TIMER(16 ms) + 2 ms per timed-out reply
BITS_PER_BYTE = 10


def cycle_wire_bytes(robot: RobotDescription, fast_sync_read: bool) -> tuple[int, int]:
    """(bytes on the wire, status packets) of one sync write + read of every Present Position,
    from the robot's vendor entry's wire-cost model (`gesture_robot.bench.wire_cost`)."""
    wire_cost = load_part(bus_entry(robot).wire_cost)
    return wire_cost(robot, fast_sync_read)


def wire_seconds(robot: RobotDescription, baud: int, fast_sync_read: bool) -> float:
    total_bytes, replies = cycle_wire_bytes(robot, fast_sync_read)
    return total_bytes * BITS_PER_BYTE / baud + replies * robot.bus.return_delay_us * 1e-6


def measure_cycles(bus: SdkServoBus, robot: RobotDescription, cycles: int) -> np.ndarray:
    """Seconds per write_goals + read_positions, over small strokes around the rest pose."""
    durations = np.empty(cycles)
    phase = np.linspace(0, 2 * np.pi, len(robot.joints), endpoint=False)
    for cycle in tqdm(range(cycles), desc=f"bus: {robot.bus.protocol}", unit="cycle", leave=False):
        goal = np.clip(robot.rest_pose + 0.1 * np.sin(cycle * 0.05 + phase), robot.pos_min, robot.pos_max)
        started = time.perf_counter()
        bus.write_goals(goal)
        bus.read_positions()
        durations[cycle] = time.perf_counter() - started
        time.sleep(0.002)  # a gap like the control loop's, so every cycle starts on a quiet wire
    return durations


def _cycle_rows(
    label: str, robot: RobotDescription, bus: SdkServoBus, durations: np.ndarray, note: str
) -> list[BenchRow]:
    fast = bool(getattr(bus, "use_fast_sync_read", False))
    wire_ms = 1e3 * wire_seconds(robot, bus.baud, fast)
    median_ms = 1e3 * float(np.median(durations))
    reads = "fast sync read" if fast else "sync read"
    return [
        BenchRow(
            AREA,
            f"{label} wire time, sync write + {reads}, {len(robot.joints)} servos",
            wire_ms,
            "ms",
            note=f"{bus.baud} baud, 10 bits/byte, return delay {robot.bus.return_delay_us} us",
        ),
        BenchRow.judged(
            AREA,
            f"{label} cycle median, {len(robot.joints)} servos",
            median_ms,
            "ms",
            Goal(GOAL_RATIO * wire_ms, "ms", label=f"{GOAL_RATIO:g}x wire"),
            note,
        ),
        BenchRow(AREA, f"{label} cycle p99", 1e3 * float(np.percentile(durations, 99)), "ms", note=note),
        BenchRow.judged(
            AREA,
            f"{label} cycle / wire time",
            median_ms / wire_ms,
            "x",
            Goal(GOAL_RATIO),
            note,
        ),
    ]


def _missing_servo_row(robot: RobotDescription, reads: int, control_period_s: float) -> BenchRow:
    """Cost of one read of a servo that never answers (before the bus leaves it out)."""
    from gesture_robot.sim.emulator import ServoEmulator

    silent_id = robot.servos()[0].id
    with ServoEmulator(robot) as emulator:
        bus = open_bus(robot, emulator.device_path, control_period_s=control_period_s)
        try:
            emulator.faults.silent_ids.add(silent_id)
            costs = []
            for _ in range(reads):
                address, length = bus._position_register()
                with bus._lock:
                    started = time.perf_counter()
                    bus._transaction(lambda: bus._wire_read(silent_id, address, length))
                    costs.append(time.perf_counter() - started)
        finally:
            emulator.faults.silent_ids.clear()
            bus.close()
    cost_ms = 1e3 * float(np.median(costs))
    return BenchRow.judged(
        AREA,
        f"{robot.bus.protocol} read of a silent servo (timeout)",
        cost_ms,
        "ms",
        Goal(1e3 * control_period_s, "ms", label="one control cycle"),
        f"the SDK's own timeout would be {SDK_MISSING_SERVO_MS:.0f} ms",
    )


def run(options: BenchOptions) -> list[BenchRow]:
    cycles = 50 if options.quick else 1000
    if options.port:
        robot = load_robot(options.robot if options.robot != "nao_sim" else "nao_dynamixel")
        bus = open_bus(robot, options.port, control_period_s=options.control_period_s)
        with bus:
            bus.enable_torque(True)
            durations = measure_cycles(bus, robot, cycles)
            return _cycle_rows(robot.bus.protocol, robot, bus, durations, f"real bus on {options.port}")
    from gesture_robot.sim.emulator import ServoEmulator

    rows: list[BenchRow] = []
    for protocol in PROTOCOLS:  # every registered vendor, on its shipped robot
        robot = load_robot(example_robot(protocol))
        with ServoEmulator(robot, wire_timing=True) as emulator:
            with open_bus(robot, emulator.device_path, control_period_s=options.control_period_s) as bus:
                bus.enable_torque(True)
                durations = measure_cycles(bus, robot, cycles)
                rows += _cycle_rows(robot.bus.protocol, robot, bus, durations, "emulator, wire timing modelled")
        rows.append(_missing_servo_row(robot, 3 if options.quick else 15, options.control_period_s))
    return rows
