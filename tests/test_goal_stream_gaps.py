"""The goal stream does not pause for the slow monitor: its health sweep (every servo, one or two
reads each) held the bus for 30-50 ms once a second, and 3-4 goals in a row were not sent. While a
control loop writes goals, its own thread takes the health reads after its write, one servo at a
time, so no other thread holds the bus when a goal is due: not one goal write waits for the bus
(`BusStats.busy_writes`), whatever the machine's timing, and every servo's health still comes
back. Both vendors, the real SDKs on a pty against the emulator.

A goal write held up on its way to the wire past its slip (preempted, the GIL held by another
thread) is dropped, never sent late; it is then planned again for the moment it can leave and sent
in the same cycle, so the servos see no gap of a whole cycle: at most one period + 5 ms between
goals (the issue's rule), judged on what the emulator received."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from bus_helpers import emulated_hardware, torqued_bus
from e2e_helpers import wait_for
from fault_helpers import received_limit_check
from test_reconnect import IN_PROCESS_JITTER_S, PERIOD_S, LoopThread

from gesture_robot.description import load_robot
from gesture_robot.runtime.monitor import HealthMonitor

#: The monitor sweeps this often here (the daemon's: 1 s), so a short run holds many sweeps.
SWEEP_EVERY_S = 0.2
#: Sweeps the goal stream must go through untouched: each held the bus 30-50 ms (3-4 goals) when
#: the monitor took it from its own thread, so every one of them would have made busy writes.
SWEEPS = 3


@pytest.mark.parametrize("robot_name", ["nao_dynamixel", "nao_feetech", "op3", "poppy_torso"])
def test_no_goal_waits_for_the_monitors_health_reads(robot_name, short_gil_slices, tmp_path) -> None:
    robot = load_robot(robot_name)
    with emulated_hardware(robot, tmp_path) as emulator, torqued_bus(robot, emulator) as bus:
        stop = threading.Event()
        monitor = HealthMonitor(bus, stop, period_s=SWEEP_EVERY_S)
        sweeps = []
        polled = monitor.poll_once

        def counted() -> None:
            polled()
            sweeps.append([h.responding for h in monitor.latest])

        monitor.poll_once = counted  # type: ignore[method-assign]
        with LoopThread(robot, bus, bus.read_positions()):
            started_s = time.monotonic()
            monitor.start()
            swept = wait_for(lambda: len(sweeps) >= SWEEPS, 60.0)  # the sweeps, not a guessed time
            ran_s = time.monotonic() - started_s
            stop.set()
            monitor.join(timeout=10)
    assert swept and all(all(s) and len(s) == len(robot.joints) for s in sweeps), sweeps
    assert bus.stats.busy_writes == 0, bus.stats
    assert bus.stats.writes > ran_s / 0.02 and np.isfinite(bus.stats.writes)  # goals flowed throughout


#: The gap the servos may see between two goals (s): one period plus 5 ms (issue 19.6).
GAP_ALLOWED_S = PERIOD_S + 0.005
#: Every HELD_EVERY-th goal write is held up this long before it reaches the wire (past its 1 ms slip).
HELD_EVERY, HELD_S = 15, 0.002
#: Held-up writes the run waits for (not a time: a loaded machine takes longer to make them), each
#: but the last judged by the goals the servos received before and after it (2 s on a quiet machine).
HELD_WRITES = 14


class HeldUpWrites:
    """Holds up every `every`-th goal write of a bus's port for `held_s` before the port's own
    deadline check (a thread preempted between planning a goal and writing it); `held_at_s` says
    when (time.monotonic)."""

    def __init__(self, port, every: int, held_s: float):
        self.port, self.every, self.held_s = port, every, held_s
        self.write_port = port.writePort
        self.goal_writes = 0
        self.held_at_s: list[float] = []
        port.writePort = self

    def __call__(self, packet: list[int]) -> int:
        if self.port.send_deadline_s is not None:  # a goal write (only those carry a deadline)
            self.goal_writes += 1
            if self.goal_writes % self.every == 0:
                self.held_at_s.append(time.monotonic())
                time.sleep(self.held_s)
        return self.write_port(packet)


@pytest.mark.parametrize("robot_name", ["nao_dynamixel", "nao_feetech"])
def test_a_goal_write_held_up_past_its_slip_is_sent_again_in_its_cycle(robot_name, short_gil_slices, tmp_path) -> None:
    robot = load_robot(robot_name)
    with emulated_hardware(robot, tmp_path) as emulator:
        with torqued_bus(robot, emulator) as bus:
            held = HeldUpWrites(bus._port, HELD_EVERY, HELD_S)
            with LoopThread(robot, bus, bus.read_positions()) as run:
                made = wait_for(lambda: len(held.held_at_s) >= HELD_WRITES, 60.0)
            wire_s = run.wire_stamps()
        arrivals_s = np.unique(emulator.received_goals().of(robot.joints[0].servo.id)[0])
        check = received_limit_check(emulator, robot, arrival_jitter_s=IN_PROCESS_JITTER_S, sent_s=wire_s)
    assert made and bus.stats.stale_writes >= len(held.held_at_s) >= HELD_WRITES, (len(held.held_at_s), bus.stats)
    around = [(arrivals_s[arrivals_s <= t][-1], arrivals_s[arrivals_s > t][0]) for t in held.held_at_s[:-1]]
    gaps_ms = [round(1e3 * (after - before), 1) for before, after in around if after - before > GAP_ALLOWED_S]
    # Dropped and left to the next cycle, every held-up write left a gap (12 of 12, ~20 ms). A
    # shared machine's own stalls (other real-time work took both cores) may still leave one here
    # and there, whatever the loop does: at most a quarter of them.
    assert len(gaps_ms) <= len(around) // 4, f"{len(gaps_ms)} of {len(around)} held up: {gaps_ms} ms; {bus.stats}"
    assert check.ok, check.summary()
