"""The bounds hold whatever the scheduler does: the daemon (its own process, the real CLI) is
stopped outright by SIGSTOP for 0.05 to 2 s while the robot gestures, and so is its model
process for 2 s; every goal the servos received is inside the joint, velocity, acceleration and
jerk limits for the time since the one before (tests/fault_helpers.py), and SIGTERM still ends
at rest with torque off. What holds it: a write that would leave after its deadline is dropped,
never sent late; the next step is bounded by the real time since the last goal that left; after
a gap the servos count as standing (`MotionLimiter` HOLD_GAP_PERIODS) and the motion restarts
from rest; a stalled model makes the robot rest (the watchdog).

The emulator's own serving thread is stalled too (its lock held for 60 ms, `EMULATOR_STALLS`): it
then reads several goals at once under one stamp, as it does by itself on a loaded machine, and the
judge must place each at its own send (`fault_helpers.arrivals_from_sends`). Judged by the stamps
alone, such a stall read as the servos standing still and then taking 60 ms of motion in one period
(acceleration up to 21x, jerk 102x at several joints at one instant: the breach this test first
reported about half the time at load 15) although the daemon's writes left 10 ms apart. The thread
stamps a read when it wakes, before it takes its lock: when it woke for a read request and then
waited, the goals written meanwhile carry a stamp earlier than their own sends (4 of 12 vendor-runs
of the full sequence, acceleration up to 44x at one instant, while the daemon's sends were 10 ms
apart); the judge takes them as the sends after the last one matched.

CI runs one daemon stop (0.05 s, just past the hold gap), the model's and one emulator stall per
vendor; the soak (GESTURE_ROBOT_SOAK=1, tools/soak.sh) the whole range."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from e2e_helpers import start_daemon_on, wait_for
from fault_evidence import evidence_if_breached
from fault_helpers import LimitCheck, as_hardware, received_limit_check
from test_daemon import model_path  # noqa: F401  (session fixture)

from gesture_robot.bench.runtime import speech_with_pauses
from gesture_robot.description import load_robot
from gesture_robot.robot.ticks import TickMap
from gesture_robot.runtime.recorder import load_record
from gesture_robot.sim import dxl_wire
from gesture_robot.sim.emulator import ServoEmulator

SOAK = os.environ.get("GESTURE_ROBOT_SOAK") == "1"
#: How long the daemon is stopped each time (s): the issue's range, 0.05 to 2 s, in the soak
#: (tools/soak.sh); CI runs the shortest sequence through both stops: the edge just past the hold
#: gap, then the model process.
DAEMON_STOPS_S = (0.05, 0.2, 0.7, 2.0) if SOAK else (0.05,)
MODEL_STOP_S = 2.0
#: How often, and how long, the emulator's serving thread is held up (its lock held) while gesturing.
EMULATOR_STALLS, EMULATOR_STALL_S = (3 if SOAK else 1), 0.06


def _gesturing(emulator: ServoEmulator) -> bool:
    """At least two servos' goals move by 20 ticks within 0.3 s."""
    before = {sid: servo.get("goal_position") for sid, servo in emulator.servos.items()}
    time.sleep(0.3)
    return sum(abs(servo.get("goal_position") - before[sid]) > 20 for sid, servo in emulator.servos.items()) >= 2


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(p) for p in path.read_text().split()] if path.exists() else []


def _stop_for(pid: int, seconds: float) -> None:
    os.kill(pid, signal.SIGSTOP)
    time.sleep(seconds)
    os.kill(pid, signal.SIGCONT)


@pytest.mark.slow
@pytest.mark.parametrize("robot_name", ["nao_dynamixel", "nao_feetech"])
def test_no_goal_breaks_a_limit_when_the_daemon_or_its_model_is_stopped(
    robot_name,
    model_path,  # noqa: F811
    tmp_path,
) -> None:
    robot = load_robot(robot_name)
    wav = speech_with_pauses(60.0, tmp_path / "speech.wav")
    record = tmp_path / "run.npz"
    saved_switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)  # the emulator's thread shares this process (conftest.short_gil_slices)
    try:
        with (
            ServoEmulator(robot, link_path=tmp_path / "ttyEMU") as emulator,
            open(tmp_path / "daemon.log", "w") as log_file,
        ):
            as_hardware(emulator)
            process = start_daemon_on(
                emulator,
                robot_name,
                wav,
                model_path,
                record=record,
                api_port=0,
                stdout=log_file,
                stderr=subprocess.STDOUT,
            )
            phases: list[tuple[str, float]] = []
            try:
                assert wait_for(lambda: _gesturing(emulator), 60), "the robot never gestured"
                for stall in range(EMULATOR_STALLS):
                    phases.append((f"emulator stall {stall + 1}", time.monotonic()))
                    with emulator._lock:
                        time.sleep(EMULATOR_STALL_S)
                    time.sleep(0.3)
                for seconds in DAEMON_STOPS_S:
                    phases.append((f"daemon stopped {seconds} s", time.monotonic()))
                    _stop_for(process.pid, seconds)
                    assert wait_for(lambda: _gesturing(emulator), 20), f"no gestures after a {seconds} s stop"
                models = _children(process.pid)
                assert models, "no model process"
                phases.append((f"model stopped {MODEL_STOP_S} s", time.monotonic()))
                _stop_for(models[0], MODEL_STOP_S)
                assert wait_for(lambda: _gesturing(emulator), 20), "no gestures after the model was stopped"
                phases.append(("SIGTERM", time.monotonic()))
                process.send_signal(signal.SIGTERM)
                process.wait(timeout=30)
            finally:
                if process.poll() is None:
                    process.kill()
                    process.wait()
            torque = [servo.get("torque_enable") for servo in emulator.servos.values()]
            run = load_record(record)
            check = received_limit_check(emulator, robot, record=run)
            evidence = evidence_if_breached(emulator, robot, check, run, tmp_path, f"stopped-{robot_name}", phases)
    finally:
        sys.setswitchinterval(saved_switch)
    assert process.returncode == 0 and not any(torque), (tmp_path / "daemon.log").read_text()[-2000:]
    assert check.goals_checked > 1000 and check.ok, (check.summary(), f"evidence: {evidence}")


# --- the judge: goals the emulator's stalled thread read together are judged at their own sends ---
#: Where the emulator's stamp of a stalled read lies: 1 ms after the newest goal (it woke late), at
#: the first goal's arrival (it woke for that one, then waited on its lock), or before any of them
#: was sent (it woke for a read request sent after the previous goal, then waited on its lock).
STALL_STAMPS = ("late", "first", "before")


def _judged_motion(stall_packets: int, host_bunched: bool = False, stamp: str = "late") -> LimitCheck:
    """HeadYaw moves smoothly from rest, one Write per 10 ms, handed to ServoEmulator.receive with
    arrival times (a virtual clock). In the middle, `stall_packets` writes are read in one go under
    one stamp (`STALL_STAMPS`); with `host_bunched` the host itself sent them within 0.1 ms (a real
    burst). Judged against the host's send times."""
    robot = load_robot("nao_dynamixel")
    tick_map = TickMap.from_robot(robot)
    emulator = ServoEmulator(robot, wire_timing=False)
    baud = robot.bus.baud
    emulator.receive(dxl_wire.build_packet(1, 0x03, bytes([64, 0, 1])), 100.0, client_bps=baud)  # torque on
    period_s, amplitude_rad, omega = 0.01, 0.3, np.pi  # v <= 1.9 rad/s, a <= 9 rad/s^2, j <= 40 rad/s^3
    sends_s = 100.1 + period_s * np.arange(150)
    middle = np.arange(70, 70 + stall_packets)
    if host_bunched:
        sends_s[middle] = sends_s[middle[0]] + 2e-5 * np.arange(stall_packets)
    arrivals_s = sends_s + 2e-4
    stamps_s = {
        "late": sends_s[middle[-1]] + 1e-3,
        "first": arrivals_s[middle[0]],
        "before": sends_s[middle[0]] - 1e-3,
    }
    arrivals_s[middle] = stamps_s[stamp]
    start_rad = float(tick_map.ticks_to_angles(np.array([emulator.servo(1).get("present_position")] * 14))[0])
    for k, at_s in enumerate(arrivals_s):
        angle = start_rad + amplitude_rad * (1 - np.cos(omega * k * period_s)) ** 2
        ticks = int(round(tick_map.zero_offset_ticks[0] + tick_map.direction[0] * angle * tick_map.ticks_per_rad[0]))
        emulator.receive(dxl_wire.build_packet(1, 0x03, bytes([116, 0]) + ticks.to_bytes(4, "little")), at_s)
    return received_limit_check(emulator, robot, sent_s=sends_s)


def test_goals_a_stalled_emulator_read_together_are_judged_at_their_own_sends() -> None:
    assert _judged_motion(stall_packets=1).ok  # the smooth motion itself keeps every limit
    for stamp in STALL_STAMPS:  # a 60 ms stall: longer than the hold gap
        stalled = _judged_motion(stall_packets=6, stamp=stamp)
        assert stalled.goals_checked >= 150 and stalled.ok, (stamp, stalled.summary())


def test_goals_the_host_sent_together_still_break_the_limits() -> None:
    for stamp in STALL_STAMPS:
        burst = _judged_motion(stall_packets=6, host_bunched=True, stamp=stamp)
        assert not burst.ok and burst.worst["velocity"] > 1, (stamp, burst.summary())
