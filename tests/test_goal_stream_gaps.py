"""The goal stream does not pause for the slow monitor: its health sweep (every servo, one or two
reads each) held the bus for 30-50 ms once a second, and 3-4 goals in a row were not sent. While a
control loop writes goals, its own thread takes the health reads after its write, one servo at a
time, so no other thread holds the bus when a goal is due: not one goal write waits for the bus
(`BusStats.busy_writes`), whatever the machine's timing, and every servo's health still comes
back. Both vendors, the real SDKs on a pty against the emulator.

A goal write held up on its way to the wire past its slip (preempted, the GIL held by another
thread) is dropped, never sent late; it is then planned again for the moment it can leave and sent
in the same cycle, so the servos do not wait a whole cycle for a goal (the issue's rule: at most
one period + 5 ms between goals), judged per held-up write from the loop's own decisions."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from bus_helpers import emulated_hardware, torqued_bus
from e2e_helpers import wait_for
from fault_helpers import received_limit_check
from test_reconnect import IN_PROCESS_JITTER_S, LoopThread

from gesture_robot.description import load_robot
from gesture_robot.runtime.goal_writes import AT_HOLD_EDGE, REFUSED, SENT, GoalWrites, WriteResult
from gesture_robot.runtime.monitor import HealthMonitor

#: The monitor sweeps this often here (the daemon's: 1 s), so a short run holds many sweeps.
SWEEP_EVERY_S = 0.2
#: Sweeps the goal stream must go through untouched: each held the bus 30-50 ms (3-4 goals) when
#: the monitor took it from its own thread, so every one of them would have made busy writes.
SWEEPS = 3


@pytest.mark.parametrize("robot_name", ["nao_dynamixel", "nao_feetech", "op3", "poppy_torso"])
def test_no_goal_waits_for_the_monitors_health_reads(robot_name, short_gil_slices, tmp_path) -> None:
    """Judged by who made each health read, not by how many goals went out in a time: every one
    was made by the control loop's thread (after its write), none by the monitor's (which held
    the bus when a goal was due, before)."""
    robot = load_robot(robot_name)
    with emulated_hardware(robot, tmp_path) as emulator, torqued_bus(robot, emulator) as bus:
        stop = threading.Event()
        monitor = HealthMonitor(bus, stop, period_s=SWEEP_EVERY_S)
        sweeps = []
        polled = monitor.poll_once
        read_by: list[threading.Thread] = []
        health_of = bus._health_of

        def counted() -> None:
            polled()
            sweeps.append([h.responding for h in monitor.latest])

        def health_read(servo_id: int):
            read_by.append(threading.current_thread())
            return health_of(servo_id)

        monitor.poll_once = counted  # type: ignore[method-assign]
        with LoopThread(robot, bus, bus.read_positions()) as run:
            bus._health_of = health_read  # type: ignore[method-assign]
            monitor.start()
            swept = wait_for(lambda: len(sweeps) >= SWEEPS, 60.0)  # the sweeps, not a guessed time
            stop.set()
            monitor.join(timeout=10)
    assert swept and all(all(s) and len(s) == len(robot.joints) for s in sweeps), sweeps
    assert len(read_by) >= SWEEPS * len(robot.joints) and set(read_by) == {run.thread}, set(read_by)
    assert bus.stats.busy_writes == 0, bus.stats


#: Every HELD_EVERY-th goal write is held up this long before it reaches the wire (past its 1 ms slip).
HELD_EVERY, HELD_S = 15, 0.002
#: Held-up writes the run waits for (not a time: a loaded machine takes longer to make them).
HELD_WRITES = 14


class HeldUpWrites:
    """Holds up every `every`-th goal write of a bus's port for `held_s` before the port's own
    deadline check (a thread preempted between planning a goal and writing it); `held` counts them."""

    def __init__(self, port, every: int, held_s: float):
        self.port, self.every, self.held_s = port, every, held_s
        self.write_port = port.writePort
        self.goal_writes = 0
        self.held = 0
        port.writePort = self

    def __call__(self, packet: list[int]) -> int:
        if self.port.send_deadline_s is not None:  # a goal write (only those carry a deadline)
            self.goal_writes += 1
            if self.goal_writes % self.every == 0:
                self.held += 1
                time.sleep(self.held_s)
        return self.write_port(packet)


class CycleWrites:
    """Each cycle's goal write as the loop's `GoalWrites.send` decided it: (whether a write of it
    was held up, its outcome, how many of its writes the bus dropped as stale)."""

    def __init__(self, writes: GoalWrites, held: HeldUpWrites):
        self.writes, self.held, self.send = writes, held, writes.send
        self.cycles: list[tuple[bool, str, int]] = []
        writes.send = self  # type: ignore[method-assign]

    def __call__(self, now_s: float, last_commanded: np.ndarray) -> WriteResult:
        held, dropped = self.held.held, self.writes.bus.stats.stale_writes
        result = self.send(now_s, last_commanded)
        self.cycles.append((self.held.held > held, result.outcome, self.writes.bus.stats.stale_writes - dropped))
        return result


@pytest.mark.parametrize("robot_name", ["nao_dynamixel", "nao_feetech"])
def test_a_goal_write_held_up_past_its_slip_is_sent_again_in_its_cycle(robot_name, short_gil_slices, tmp_path) -> None:
    """Judged per held-up write from what the loop decided in its cycle, not from how long the
    gaps at the servos were (a busy machine can stretch any gap): every cycle whose write was
    held up sent a goal, re-planned after the hold. The rules that send nothing still hold in
    such a cycle and are the only exceptions: the re-planned write would leave at the limiter's
    hold edge (`GoalWrites._at_hold_edge`), or it was held up past its slip as well (the machine)
    and dropped too, never sent late. Dropped and left to the next cycle (before), every held-up
    cycle sent nothing (14 of 14, reverted locally). Every goal the servos received keeps every limit."""
    robot = load_robot(robot_name)
    with emulated_hardware(robot, tmp_path) as emulator:
        with torqued_bus(robot, emulator) as bus:
            held = HeldUpWrites(bus._port, HELD_EVERY, HELD_S)
            run = LoopThread(robot, bus, bus.read_positions())
            cycles = CycleWrites(run.loop.writes, held)
            with run:
                made = wait_for(lambda: held.held >= HELD_WRITES, 60.0)
            wire_s = run.wire_stamps()
        check = received_limit_check(emulator, robot, arrival_jitter_s=IN_PROCESS_JITTER_S, sent_s=wire_s)
    assert made and bus.stats.stale_writes >= held.held >= HELD_WRITES, (held.held, bus.stats)
    held_cycles = [(outcome, dropped) for was_held, outcome, dropped in cycles.cycles if was_held]
    assert len(held_cycles) == held.held, held_cycles
    unsent = [c for c in held_cycles if c[0] != SENT and c[0] != AT_HOLD_EDGE and not (c[0] == REFUSED and c[1] >= 2)]
    assert not unsent, f"{len(unsent)} of {len(held_cycles)} held-up cycles sent nothing: {unsent}; {bus.stats}"
    assert check.ok, check.summary()
