"""The `bus` bench module: well-formed rows and the wire-time model it compares against."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from bus_helpers import open_on_emulator, write_ax12_robot_file, write_scs_head_robot

from gesture_robot.bench import BENCH_MODULES, BenchOptions
from gesture_robot.bench import bus as bus_bench
from gesture_robot.description import load_robot
from gesture_robot.sim.emulator import ServoEmulator


def test_wire_time_of_a_14_servo_dynamixel_cycle_is_232_bytes_at_1_mbps() -> None:
    # sync write 14 + 14*5 = 84, fast sync read request 14 + 14 = 28, reply 8 + 14*8 = 120.
    robot = load_robot("nao_dynamixel")
    assert bus_bench.cycle_wire_bytes(robot, fast_sync_read=True) == (232, 1)
    assert bus_bench.wire_seconds(robot, 1_000_000, fast_sync_read=True) == pytest.approx(2.32e-3)
    # Plain sync read: one 15-byte status packet per servo.
    assert bus_bench.cycle_wire_bytes(robot, fast_sync_read=False) == (322, 14)


def test_wire_time_of_a_14_servo_feetech_sts_cycle_is_254_bytes(tmp_path: Path) -> None:
    # STS: sync write 8 + 14*(1+7) = 120 (each goal carries Acceleration .. Goal Speed), sync read
    # request 8 + 14 = 22, replies 14 * 8 = 112. SCS, whose goal is Goal Position alone: 8 + 3*3.
    assert bus_bench.cycle_wire_bytes(load_robot("nao_feetech"), fast_sync_read=False) == (254, 14)
    assert bus_bench.cycle_wire_bytes(write_scs_head_robot(tmp_path), fast_sync_read=False) == (17 + 11 + 24, 3)


@pytest.mark.parametrize("kind", ["nao_dynamixel", "nao_feetech", "scs", "ax12"])
def test_the_wire_model_counts_the_bytes_a_cycle_puts_on_the_wire(kind: str, tmp_path: Path) -> None:
    """The bench's wire time is the bytes the bus really exchanges in one goal write and position
    read (the emulator counts them), for every vendor's cycle: a goal block the model leaves out
    would make the host look slower than it is."""
    if kind == "scs":
        robot = write_scs_head_robot(tmp_path)
    elif kind == "ax12":
        robot = load_robot(write_ax12_robot_file(tmp_path))
    else:
        robot = load_robot(kind)
    with ServoEmulator(robot, wire_timing=False) as emulator:
        bus = open_on_emulator(robot, emulator)
        try:
            bus.enable_torque(True)
            counts = []
            for _ in range(5):  # the fewest: a cycle with a background read beside it counts more
                before = emulator.stats.packet_bytes + emulator.stats.reply_bytes
                bus.write_goals(robot.rest_pose)
                assert np.isfinite(bus.read_positions()).all()
                counts.append(emulator.stats.packet_bytes + emulator.stats.reply_bytes - before)
            fast = bool(getattr(bus, "use_fast_sync_read", False))
        finally:
            bus.close()
    assert min(counts) == bus_bench.cycle_wire_bytes(robot, fast_sync_read=fast)[0], counts


@pytest.mark.slow
def test_bus_bench_produces_rows_for_both_protocols_against_the_emulator() -> None:
    assert "bus" in BENCH_MODULES
    rows = bus_bench.run(BenchOptions(quick=True))
    figures = {row.figure: row for row in rows}
    assert len(rows) == 10
    for protocol in ("dynamixel", "feetech"):
        # Well formed only: how fast this (shared, loaded) machine was is the bench's to report.
        ratio = figures[f"{protocol} cycle / wire time"]
        assert ratio.unit == "x" and math.isfinite(ratio.value) and ratio.value > 0
        assert ratio.met == (ratio.value <= bus_bench.GOAL_RATIO)
        silent = figures[f"{protocol} read of a silent servo (timeout)"]
        assert silent.unit == "ms" and math.isfinite(silent.value) and silent.value > 0


def test_bus_bench_with_a_port_measures_that_bus() -> None:
    with ServoEmulator(load_robot("nao_feetech")) as emulator:
        rows = bus_bench.run(BenchOptions(quick=True, port=emulator.device_path, robot="nao_feetech"))
    assert [row.figure for row in rows] == [
        "feetech wire time, sync write + sync read, 14 servos",
        "feetech cycle median, 14 servos",
        "feetech cycle p99",
        "feetech cycle / wire time",
    ]
    assert rows[0].value == pytest.approx(2.54)
    assert all(row.note.startswith("real bus on") for row in rows[1:])
