"""`gesture-robot say` refuses bad input with one line naming what is wrong and the fix, before
the bus opens (so no servo is ever stiffened for a say that cannot be said): empty text, 100 kB
of text, bytes that are not UTF-8 on the command line, an unknown engine or voice of any engine."""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import sys

import pytest

NOT_UTF8 = b"caf\xe9"  # Latin-1 bytes: Python hands them over as surrogate escapes
CASES = [
    ([b""], "--say: is empty"),
    ([b"   "], "--say: is empty"),
    ([b"word " * 20_000], "more than 5000"),
    ([NOT_UTF8], "--say: is not UTF-8 text"),
    ([b"hello", b"--voice", b"klingon"], "unknown TTS engine 'klingon'"),
    ([b"hello", b"--voice", b"espeak-ng:xx-nope"], "espeak-ng has no voice 'xx-nope'"),
    ([b"hello", b"--voice", b"festival:nope"], "festival has no voice 'nope'"),
    ([b"hello", b"--voice", b"flite:nope"], "flite has no voice 'nope'"),
]


#: The cases also run as the real command (a fresh interpreter, argv as the OS hands it over): bytes
#: that are not UTF-8 only reach Python that way, and an engine's voice list is asked in that process.
END_TO_END = [CASES[3], CASES[4]]


def _skip_without_engine(args: list[bytes]) -> None:
    engine = args[-1].split(b":")[0].decode() if b"--voice" in args else "espeak-ng"
    if engine in ("festival", "flite") and shutil.which(engine) is None:
        pytest.skip(f"{engine} not installed")


def _assert_refused_before_the_bus(code: int, stderr: str, problem: str) -> None:
    assert code == 2, stderr[-2000:]
    assert "Traceback" not in stderr
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("gesture-robot: error:") and problem in last, stderr[-2000:]
    assert "torque" not in stderr  # refused before the bus opened: no servo was stiffened


@pytest.mark.parametrize(("args", "problem"), CASES, ids=[c[1] for c in CASES])
def test_a_bad_say_is_one_line_before_the_bus_opens(args, problem, capfd, caplog, monkeypatch, tmp_path):
    """The command's own main in this process (a fresh interpreter per case cost 1.3 s each);
    every log line it would print is kept too, so a bus opened (a torque line) still fails."""
    from gesture_robot.cli import main

    _skip_without_engine(args)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))  # no running daemon takes the say
    caplog.set_level(logging.INFO)
    code = main(["say", *(a.decode("utf-8", "surrogateescape") for a in args), "--sim", "--no-viewer"])
    logged = "".join(f"{record.getMessage()}\n" for record in caplog.records)  # before what it printed
    _assert_refused_before_the_bus(code, logged + capfd.readouterr().err, problem)


@pytest.mark.parametrize(("args", "problem"), END_TO_END, ids=[c[1] for c in END_TO_END])
def test_the_command_refuses_a_bad_say_in_one_line(args, problem):
    _skip_without_engine(args)
    done = subprocess.run(
        [sys.executable.encode(), b"-m", b"gesture_robot", b"say", *args, b"--sim", b"--no-viewer"],
        capture_output=True,
        timeout=120,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    _assert_refused_before_the_bus(done.returncode, done.stderr.decode("utf-8", errors="replace"), problem)
