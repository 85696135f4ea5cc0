"""Every signal that would end the daemon stops it cleanly: the daemon (a real process) drives
emulated Dynamixel servos over a pty, the signal arrives mid-gesture, and the emulator's side
shows torque off on every servo and last goals at rest inside the joint limits; the --record
file is written. SIGKILL cannot be caught: then the model process must still not outlive it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from e2e_helpers import gesturing, goal_ticks, reaped, start_daemon_on, wait_for
from fault_helpers import as_hardware, received_limit_check
from test_daemon import assert_limits_held, load_record, model_path  # noqa: F401  (session fixture)

from gesture_robot.bench.runtime import speech_with_pauses
from gesture_robot.description import load_robot
from gesture_robot.robot.ticks import TickMap
from gesture_robot.runtime.signals import ShutdownRequest, stop_signals
from gesture_robot.sim.emulator import ServoEmulator

ROBOT = "nao_dynamixel"
#: The signals sent to a gesturing daemon here: SIGTERM (a supervisor's stop) and SIGHUP (a clean
#: stop too, never a reload). Every stop signal reaches the same handler (which ones, and that a
#: delivered one requests the clean stop: the last two tests), so the others end to end repeat that
#: path: GESTURE_ROBOT_SOAK=1 runs them too.
END_TO_END_SIGNALS = [signal.SIGTERM, signal.SIGHUP] + (
    [signal.SIGUSR1, signal.SIGQUIT, signal.SIGALRM] if os.environ.get("GESTURE_ROBOT_SOAK") == "1" else []
)


def _children(pid: int) -> list[int]:
    found: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        found += [int(c) for c in (task / "children").read_text().split()]
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start_daemon(emulator: ServoEmulator, wav: Path, model: Path, record: Path) -> subprocess.Popen:
    return start_daemon_on(emulator, ROBOT, wav, model, record=record, api_port=0)


def _wait_until_gesturing(emulator: ServoEmulator, process: subprocess.Popen) -> None:
    rest_goals = goal_ticks(emulator)
    if not wait_for(lambda: gesturing(emulator, rest_goals), 40):
        process.kill()
        pytest.fail("the arms never moved: " + process.communicate()[1][-2000:])


@pytest.mark.slow
@pytest.mark.parametrize("signum", END_TO_END_SIGNALS)
def test_a_signal_mid_gesture_rests_turns_torque_off_writes_the_record_and_exits_zero(
    model_path, tmp_path, signum, short_gil_slices
):  # noqa: F811
    robot = load_robot(ROBOT)
    wav = speech_with_pauses(30.0, tmp_path / "speech.wav")
    record = tmp_path / "run.npz"
    with ServoEmulator(robot, link_path=tmp_path / "ttyEMU") as emulator:
        as_hardware(emulator)  # arrivals stamped when they arrive, whatever this process does
        with reaped(_start_daemon(emulator, wav, model_path, record)) as process:
            _wait_until_gesturing(emulator, process)
            sent_s = time.monotonic()
            process.send_signal(signum)
            _, stderr = process.communicate(timeout=30)
        torque = {sid: servo.get("torque_enable") for sid, servo in emulator.servos.items()}
        last_goal_ticks = goal_ticks(emulator)
        received = received_limit_check(emulator, robot, since_s=sent_s)
    assert process.returncode == 0, stderr[-2000:]
    name = signal.Signals(signum).name
    assert f"{name}: blending to rest" in stderr and "torque off" in stderr, stderr[-2000:]
    assert all(value == 0 for value in torque.values()), torque
    tick_map = TickMap.from_robot(robot)
    last_goal_rad = tick_map.ticks_to_angles(np.array([last_goal_ticks[j.servo.id] for j in robot.joints]))
    assert np.all(last_goal_rad >= robot.pos_min - 1e-3) and np.all(last_goal_rad <= robot.pos_max + 1e-3)
    assert np.abs(last_goal_rad - robot.rest_pose).max() < 0.01  # one tick is ~1.5 mrad
    # Every goal the servos applied from the signal on, at its arrival time: inside the joint
    # range and the velocity limit. (Acceleration and jerk over jittery arrival times are the
    # limiter's real-send-time bound, checked in the fault-injection suite.)
    assert received.goals_checked > 0
    assert received.worst["position"] <= 1.0 and received.worst["velocity"] <= 1.0, received.summary()
    data = load_record(record)
    assert np.abs(data["commanded"][-1] - robot.rest_pose).max() < 0.01
    assert_limits_held(data)


@pytest.mark.slow
def test_the_model_process_ends_when_the_daemon_is_killed(model_path, tmp_path):  # noqa: F811
    robot = load_robot(ROBOT)
    wav = speech_with_pauses(30.0, tmp_path / "speech.wav")
    with ServoEmulator(robot, link_path=tmp_path / "ttyEMU") as emulator:
        process = _start_daemon(emulator, wav, model_path, tmp_path / "run.npz")
        try:
            _wait_until_gesturing(emulator, process)
            children = _children(process.pid)
            assert children, "no model process found"
            process.kill()
            process.wait(timeout=10)
            ended = wait_for(lambda: not any(_alive(pid) for pid in children), 10.0)
        finally:
            if process.poll() is None:
                process.kill()
            for pid in children:
                if _alive(pid):
                    os.kill(pid, signal.SIGKILL)
    assert ended, f"model process {children} outlived the daemon"


#: The signals whose default action does not end a process (signal(7): Ign, Stop, Cont).
DEFAULT_DOES_NOT_END = {"SIGCHLD", "SIGCONT", "SIGURG", "SIGWINCH", "SIGSTOP", "SIGTSTP", "SIGTTIN", "SIGTTOU"}
#: Those that do but are left out, as runtime/signals.py says why: uncatchable, a fault the kernel
#: raises inside the process, and SIGPIPE (Python ignores it).
LEFT_OUT = {"SIGKILL", "SIGSEGV", "SIGBUS", "SIGFPE", "SIGILL", "SIGSYS", "SIGPIPE"}


def test_every_signal_that_ends_a_process_by_default_is_caught():
    """Read from this platform's signal list, not from the daemon's own table: a signal the table
    forgets is found here."""
    caught = set(stop_signals())
    ending = {sig for sig in signal.Signals if sig.name not in DEFAULT_DOES_NOT_END | LEFT_OUT}
    assert not ending - caught, sorted(sig.name for sig in ending - caught)
    assert set(range(signal.SIGRTMIN, signal.SIGRTMAX + 1)) <= caught
    assert not caught & {getattr(signal, name) for name in DEFAULT_DOES_NOT_END | LEFT_OUT}


@pytest.mark.parametrize("signum", [signal.SIGHUP, signal.SIGUSR2, signal.SIGXCPU, signal.SIGRTMIN + 3])
def test_a_delivered_signal_requests_the_clean_stop_instead_of_ending_the_process(signum):
    assert threading.current_thread() is threading.main_thread()
    request = ShutdownRequest()
    request.install()
    try:
        os.kill(os.getpid(), signum)
        assert request.event.wait(2.0)
        assert request.reason.startswith("SIG")
    finally:
        request.restore()
    assert signal.getsignal(signum) == signal.SIG_DFL  # restored as it was
