"""Fault injection: the daemon (its own process, the real CLI) drives emulated servos on a pty
while the faults a lab meets happen, and every check is made where the servos are: each goal
they applied, at the time it arrived, against the joint, velocity, acceleration and jerk limits
for the time since the one before (tests/fault_helpers.py).

One run per bus (Dynamixel, Feetech), faults in sequence, each while the robot gestures:
late cycles (the daemon is stopped by SIGSTOP for 9, 25 and 60 ms, the scheduler wakes late), a
silent servo for 1 s, the cable pulled for 5 s and plugged back, a power loss (every servo silent
and slumped to its minimum for 1 s, RAM and torque back at power-on values), then SIGTERM. The
signals and API abuse during a gesture are tests/test_daemon_signals.py's and test_api.py's.

Each sequence runs on a starved machine (`fault_helpers.Starvation`: two busy processes at the
daemon's nice level and a 50 ms SIGSTOP of the daemon every few seconds, through every phase);
`tools/soak.sh` runs the whole matrix, a quiet machine too, held to the same bounds, repeated
(its `GESTURE_ROBOT_SOAK_SEED` gives each round its own stop schedule).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from e2e_helpers import start_daemon_on, wait_for
from fault_evidence import evidence_if_breached
from fault_helpers import STARVED_EVERY_S, Starvation, as_hardware, received_limit_check
from test_daemon import model_path  # noqa: F401  (session fixture)

from gesture_robot.bench.runtime import speech_with_pauses
from gesture_robot.description import load_robot
from gesture_robot.robot.ticks import TickMap
from gesture_robot.runtime.recorder import limit_ratios, load_record
from gesture_robot.sim.emulator import ServoEmulator

pytestmark = pytest.mark.slow  # a daemon run of about 25 s per vendor and machine

LATE_CYCLES_S = (0.009, 0.025, 0.06)
SILENT_S = 1.0
CABLE_PULLED_S = 5.0
POWER_LOST_S = 1.0
#: How long the daemon may take to start gesturing (the model loads at the machine's pace).
START_S = 180.0


def _gesturing(emulator: ServoEmulator) -> bool:
    """At least two servos' goals move by 20 ticks within 0.3 s (the robot gestures). Reads the
    goal registers only: the emulator shares this process, and must keep reading its pty."""
    before = {sid: servo.get("goal_position") for sid, servo in emulator.servos.items()}
    time.sleep(0.3)
    moved = [abs(servo.get("goal_position") - before[sid]) > 20 for sid, servo in emulator.servos.items()]
    return sum(moved) >= 2


def _torque(emulator: ServoEmulator) -> list[int]:
    return [servo.get("torque_enable") for servo in emulator.servos.values()]


def _machine(mode: str, daemon: subprocess.Popen) -> Starvation:
    """The machine the daemon runs on: "quiet", or "starved" (`fault_helpers.Starvation`)."""
    if mode == "quiet":
        return Starvation(daemon, busy=0, every_s=None)
    return Starvation(daemon, seed=int(os.environ.get("GESTURE_ROBOT_SOAK_SEED", "0")))


def _faults(
    robot_name: str, emulator: ServoEmulator, machine: Starvation, process: subprocess.Popen, seen: dict
) -> None:
    """The fault sequence, in order, each while the robot gestures; the phases' start times in
    `seen["phases"]` (the checks name the phase a violation fell in)."""
    robot = load_robot(robot_name)
    # A bound for a hang, not a speed: the model loads time-shared, and a starved machine is slow.
    assert wait_for(lambda: _gesturing(emulator) or process.poll() is not None, START_S) and process.poll() is None, (
        f"the robot never gestured (daemon exit status {process.poll()})"
    )
    phases = seen["phases"] = [("late cycles", time.monotonic())]
    for stop_s in LATE_CYCLES_S:  # late cycles: the OS did not run the daemon
        time.sleep(0.3)
        machine.stopped(stop_s)
    phases.append(("silent servo", time.monotonic()))
    arm = robot.chains["right_arm"]
    silent = robot.joint(arm[min(3, len(arm) - 1)]).servo.id  # the right elbow (NAO's RElbowRoll)
    emulator.faults.silent_ids.add(silent)
    time.sleep(SILENT_S)
    emulator.faults.silent_ids.discard(silent)
    assert wait_for(lambda: _gesturing(emulator), 20), "no gestures after silence"
    phases.append(("cable pulled", time.monotonic()))
    emulator.close_port()  # the cable is pulled ...
    time.sleep(CABLE_PULLED_S)
    emulator.reopen_port()  # ... and plugged back
    seen["gesturing_after_replug"] = wait_for(lambda: _gesturing(emulator), 30)
    tick_map = TickMap.from_robot(robot)
    phases.append((POWER_LOSS_PHASE, time.monotonic()))
    emulator.faults.unpowered_ids.update(emulator.servos)  # power lost: nobody hears or answers ...
    emulator.power_loss(dict(zip(tick_map.servo_ids, (int(t) for t in tick_map.angles_to_ticks(robot.pos_min)))))
    time.sleep(POWER_LOST_S)
    emulator.faults.unpowered_ids.clear()  # ... power back, RAM reset, slumped
    seen["torque_back"] = wait_for(lambda: all(_torque(emulator)), 20)
    seen["gesturing_after_power"] = wait_for(lambda: _gesturing(emulator), 30)
    phases.append(("SIGTERM", time.monotonic()))
    process.terminate()
    process.wait(timeout=30)


def _run_faults(robot_name: str, mode: str, model: Path, folder: Path) -> dict:
    robot = load_robot(robot_name)
    wav = speech_with_pauses(60.0, folder / "speech.wav")
    record = folder / "run.npz"
    log_path = folder / "daemon.log"
    seen: dict = {"mode": mode}
    saved_switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)  # the emulator's thread shares this process (conftest.short_gil_slices)
    with ServoEmulator(robot, link_path=folder / "ttyEMU") as emulator, open(log_path, "w") as log_file:
        as_hardware(emulator)
        process = start_daemon_on(
            emulator, robot_name, wav, model, record=record, api_port=0, stdout=log_file, stderr=subprocess.STDOUT
        )
        try:
            with _machine(mode, process) as machine:
                _faults(robot_name, emulator, machine, process, seen)
        except AssertionError as exc:  # the sequence could not go on: say what the daemon said
            raise AssertionError(f"{exc}\ndaemon log (end):\n{log_path.read_text()[-2000:]}") from None
        finally:
            if process.poll() is None:
                process.kill()
                process.wait()
        seen["stops"] = machine.stops
        seen["returncode"] = process.returncode
        seen["torque_at_exit"] = _torque(emulator)
        seen["record"] = load_record(record)
        seen["check"] = received_limit_check(emulator, robot, record=seen["record"])
        seen["evidence"] = evidence_if_breached(
            emulator, robot, seen["check"], seen["record"], folder, f"{robot_name}-{mode}", seen["phases"]
        )
    sys.setswitchinterval(saved_switch)
    seen["log"] = log_path.read_text()
    return seen


SOAK = os.environ.get("GESTURE_ROBOT_SOAK") == "1"
#: The machines each vendor's sequence runs on: in CI the starved one (it holds whatever the quiet
#: one does, and more); `tools/soak.sh` (GESTURE_ROBOT_SOAK=1) runs the whole matrix.
MODES = ("quiet", "starved") if SOAK else ("starved",)
#: In CI one sequence per vendor (NAO on Dynamixel 2.0 and on Feetech, issue 19.2); the soak adds
#: Poppy Torso (Dynamixel 1.0) and OP3 (a second Dynamixel 2.0 body). Their cable pulls, power
#: losses and dips, goal deadlines and goal-stream gaps run in CI in their own tests
#: (test_reconnect.py, test_protocol1_power_dip.py, test_goal_deadline.py, test_goal_stream_gaps.py).
ROBOTS = ("nao_dynamixel", "nao_feetech", "op3", "poppy_torso") if SOAK else ("nao_dynamixel", "nao_feetech")


@pytest.fixture(
    scope="module",
    params=[(robot, mode) for robot in ROBOTS for mode in MODES],
    ids=lambda param: "-".join(param),
)
def fault_run(request, model_path, tmp_path_factory):  # noqa: F811
    robot_name, mode = request.param
    return _run_faults(robot_name, mode, model_path, tmp_path_factory.mktemp(f"{robot_name}-{mode}"))


#: The power-loss phase, checked on its own (its own test) so a failure says which it was.
POWER_LOSS_PHASE = "power lost"


def _phase_of(fault_run: dict, time_s: float) -> str:
    names = [name for name, start in fault_run["phases"] if start <= time_s]
    return names[-1] if names else "start"


def test_no_goal_the_servos_received_broke_a_limit_through_the_faults(fault_run) -> None:
    """Late cycles, a silent servo, the cable pulled and plugged back, SIGTERM (the power loss is
    the next test's): every goal inside every limit at the servos (arrival stamps corrected for
    this test process's own stalls with the bus's wire stamps, `fault_helpers.arrivals_from_sends`);
    the test names the phase when it fails."""
    check = fault_run["check"]
    assert check.goals_checked > 1000
    outside_power_loss = [v for v in check.violations if _phase_of(fault_run, v.time_s) != POWER_LOSS_PHASE]
    where = sorted({_phase_of(fault_run, v.time_s) for v in outside_power_loss})
    assert not outside_power_loss, (where, check.summary(), f"evidence: {fault_run['evidence']}")


def test_no_goal_the_servos_received_broke_a_limit_after_the_power_came_back(fault_run) -> None:
    """The servos come back one by one, each set up while the others move; a set-up holds the
    bus for a cycle or two, and the write after it (about the limiter's hold gap after the last
    one) used to reach the servos at up to 24x the acceleration limit (`GoalWrites._at_hold_edge`)."""
    check = fault_run["check"]
    after_power = [v for v in check.violations if _phase_of(fault_run, v.time_s) == POWER_LOSS_PHASE]
    assert not after_power, (check.summary(), f"evidence: {fault_run['evidence']}")


def test_the_robot_gestures_again_after_the_cable_and_the_power_come_back(fault_run) -> None:
    assert fault_run["gesturing_after_replug"] and fault_run["torque_back"] and fault_run["gesturing_after_power"]
    log = fault_run["log"]
    assert "serial port lost" in log and "servos back, torque on where each one is" in log
    assert "re-seeded" in log and "does not answer" in log


def test_the_record_holds_what_was_sent_and_keeps_every_limit_at_its_send_times(fault_run) -> None:
    record = fault_run["record"]
    assert (~record["sent"]).any() and np.isfinite(record["sent_t"][record["sent"]]).all()
    assert np.isfinite(record["reseed"]).any(axis=1).sum() >= 2  # start, and servos back after faults
    ratios = limit_ratios(record)
    # A servo found outside its range (slumped past a limit by the power loss, up to a tick's
    # rounding) is commanded from there back in, never further out than where it was found.
    found = record["reseed"]  # where each re-seed found the servos (NaN: not)
    excess = np.maximum(record["pos_min"] - found, found - record["pos_max"])
    found_outside = float(np.max(np.where(np.isfinite(excess), excess, 0.0), initial=0.0))
    assert ratios["position"] <= found_outside + 1e-12, (ratios, found_outside)
    assert max(ratios[k] for k in ("velocity", "acceleration", "jerk")) <= 1 + 1e-3, (ratios, fault_run["evidence"])


def test_sigterm_after_the_faults_ends_at_rest_with_torque_off_and_status_zero(fault_run) -> None:
    assert fault_run["returncode"] == 0, fault_run["log"][-2000:]
    assert not any(fault_run["torque_at_exit"])


def test_the_starved_machine_froze_the_daemon_every_few_seconds(fault_run) -> None:
    """The harness is not a no-op: a starved run's daemon was stopped once per few seconds of it."""
    run_s = fault_run["phases"][-1][1] - fault_run["phases"][0][1]
    if fault_run["mode"] == "quiet":
        assert fault_run["stops"] == 0
    else:
        assert fault_run["stops"] >= run_s / (2 * STARVED_EVERY_S), (fault_run["stops"], run_s)
