"""Small helpers for tests that watch a running daemon or emulator from outside."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any, Callable, TypeVar

from cli_helpers import gesture_robot_command

from gesture_robot.sim.emulator import ServoEmulator


def wait_for(condition: Callable[[], bool], timeout_s: float) -> bool:
    """Poll `condition` until it holds (True) or `timeout_s` passes (False)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.02)
    return False


def holds_while_stopped(pid: int, condition: Callable[[], bool], timeout_s: float) -> bool:
    """Freeze process `pid` (SIGSTOP), poll `condition` up to `timeout_s`, then let it go on: a
    stalled stage, made for real, without waiting on the OS's scheduling to produce one."""
    os.kill(pid, signal.SIGSTOP)
    try:
        return wait_for(condition, timeout_s)
    finally:
        os.kill(pid, signal.SIGCONT)


def goal_ticks(emulator: ServoEmulator) -> dict[int, int]:
    """Each emulated servo's goal position register, by id."""
    return {sid: servo.get("goal_position") for sid, servo in emulator.servos.items()}


def gesturing(emulator: ServoEmulator, rest: dict[int, int]) -> bool:
    """The daemon is gesturing: at least two servos' goals more than 40 ticks (3.5 degrees on a
    4096-tick turn) from `rest` (their `goal_ticks` before it started), more than a hold's drift."""
    return sum(abs(ticks - rest[sid]) > 40 for sid, ticks in goal_ticks(emulator).items()) >= 2


def goals_changed_over(emulator: ServoEmulator, seconds: float, leaving_out: tuple[int, ...] = ()) -> int:
    """How many servos' goals (but those of the ids `leaving_out`) changed over the next `seconds`."""
    before = goal_ticks(emulator)
    time.sleep(seconds)
    return sum(ticks != before[sid] for sid, ticks in goal_ticks(emulator).items() if sid not in leaving_out)


def start_daemon_on(
    emulator: ServoEmulator,
    robot: str,
    wav: Path,
    model: Path,
    *arguments: str,
    stdout: int | IO[str] = subprocess.PIPE,
    stderr: int | IO[str] = subprocess.PIPE,
    env: dict[str, str] | None = None,
    **options: object,
) -> subprocess.Popen[str]:
    """`gesture-robot ARGUMENTS... --port EMULATOR --robot ROBOT --input WAV --model MODEL FLAGS...`
    started as its own process: the daemon driving the emulator's servos from a WAV heard live."""
    command = gesture_robot_command(
        *arguments, port=emulator.device_path, robot=robot, input=wav, model=model, **options
    )
    return subprocess.Popen(command, stdout=stdout, stderr=stderr, env=env, text=True)


Process = TypeVar("Process", bound="subprocess.Popen[Any]")


@contextmanager
def reaped(process: Process) -> Iterator[Process]:
    """The process, killed on the way out if it still runs (a check failed, or a stop hung): no
    daemon outlives its test to hold the emulator's port or the audio server."""
    try:
        yield process
    finally:
        if process.poll() is None:
            process.kill()


def names_by_code(answers: dict[str, tuple[int, Any]]) -> dict[int, list[str]]:
    """The named requests each HTTP status answered, in the order they were sent (the answers
    as `http` gave them: code, body): a test's table of the codes expected reads as which
    requests are refused how."""
    names: dict[int, list[str]] = {}
    for name, (code, _) in answers.items():
        names.setdefault(code, []).append(name)
    return names
