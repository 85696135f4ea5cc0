"""`say TEXT` to a running daemon is the command's path to first sound (issue 24: <= 0.3 s from
the command): it finds the daemon's address file and posts the text, building no more than that.
Checked in a fresh interpreter against a real listener here: what it imports (no numpy, no
config validation, no TTS engine, not run's parser nor logging), what it sends, and that any
other command line is left to the whole command line, whose parser defines the same options."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import gesture_robot
from gesture_robot.api.address_file import ApiAddress, NoDaemon, write_address
from gesture_robot.cli import build_parser
from gesture_robot.cli.say import setup_options_given
from gesture_robot.cli.say_client import daemon_request, to_running_daemon

#: What the path may import from the package: the command line's table, say's client, the
#: address file and the API's client (no subcommand module but say's, no runtime, no model).
LIGHT = {
    "gesture_robot",
    "gesture_robot.errors",
    "gesture_robot.cli",
    "gesture_robot.cli.say_client",
    "gesture_robot.api",
    "gesture_robot.api.address_file",
    "gesture_robot.api.client",
}
#: Modules of hundreds of milliseconds (or that open devices); and what the command's own start
#: was made of before: logging's set-up, argparse (its help formatter pulls in shutil and lzma),
#: typing and pathlib (a user's interpreter does not import them at its start as this one may).
HEAVY = ("numpy", "pydantic", "torch", "scipy", "mujoco", "sounddevice", "soundfile", "ctypes", "logging")
HEAVY += ("argparse", "typing", "pathlib", "shutil", "lzma")

#: Where this checkout's gesture_robot is (without site, no editable install's finder runs).
PACKAGE_ROOT = str(Path(gesture_robot.__file__).resolve().parents[1])
TEXT = "The train leaves at nine, so you should hurry now."


class Listener:
    """A daemon's API as the command sees it: an address file naming a loopback listener that
    keeps each request and answers as /say does once the sound has started."""

    def __init__(self) -> None:
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.requests: list[bytes] = []
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        while True:
            try:
                connection, _ = self.sock.accept()
            except OSError:
                return
            with connection:
                data = b""
                while b"\r\n\r\n" not in data or len(data.partition(b"\r\n\r\n")[2]) < self._length(data):
                    data += connection.recv(65536)
                self.requests.append(data)
                body = json.dumps({"saying": TEXT, "duration_s": 2.7}).encode()
                connection.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: %d\r\n\r\n%s" % (len(body), body))

    @staticmethod
    def _length(data: bytes) -> int:
        head = data.partition(b"\r\n\r\n")[0].lower()
        return sum(int(line.split(b":")[1]) for line in head.split(b"\r\n") if line.startswith(b"content-length:"))

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def daemon(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    listener = Listener()
    write_address(ApiAddress("127.0.0.1", listener.sock.getsockname()[1], "lab-token", os.getpid()))
    yield listener
    listener.close()


def _command(*args: str) -> tuple[subprocess.CompletedProcess, dict]:
    """`gesture-robot say ARGS` in a fresh interpreter; what it loaded is its stdout's last line."""
    script = (  # -S: no site, whose .pth files import typing, pathlib and more in some installs
        "import json, sys; from gesture_robot.cli import main; code = main(sys.argv[1:]); "
        f"print(json.dumps({{'code': code, 'heavy': [m for m in {HEAVY!r} if m in sys.modules], "
        "'package': sorted(m for m in sys.modules if m.startswith('gesture_robot'))}))"
    )
    done = subprocess.run(
        [sys.executable, "-S", "-c", script, "say", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PYTHONPATH": os.pathsep.join([PACKAGE_ROOT, *sys.path])},
    )
    return done, json.loads(done.stdout.strip().splitlines()[-1])


def test_the_text_goes_to_the_running_daemon_importing_nothing_heavy(daemon):
    done, loaded = _command(TEXT, "--voice", "festival")
    assert loaded["code"] == 0, done.stderr
    assert loaded["heavy"] == [] and set(loaded["package"]) <= LIGHT, loaded
    assert done.stdout.startswith(f"saying: {TEXT} (2.7 s)")
    [request] = daemon.requests
    head, _, body = request.partition(b"\r\n\r\n")
    assert head.startswith(b"POST /say HTTP/1.1\r\n") and b"Authorization: Bearer lab-token" in head
    assert json.loads(body) == {"text": TEXT, "voice": "festival"}


@pytest.mark.parametrize(
    "args",
    [
        [TEXT, "--sim"],  # sets up a daemon of its own
        [TEXT, "--no-daemon"],
        [TEXT, "--record", "said.npz", "--to-daemon"],  # refused by the whole command line
        [TEXT, "--vo", "festival"],  # an abbreviation: the whole command line knows what it names
        [TEXT, "--api-port", "eighty"],  # a bad value: the whole command line's error
        [TEXT, "--help"],
        [TEXT, "another text"],
        [],
    ],
    ids=lambda args: " ".join(args[1:]) or "no text",
)
def test_any_other_command_line_is_left_to_the_whole_one(daemon, args):
    assert to_running_daemon(args) is None
    assert daemon.requests == []


def test_without_a_daemon_plain_say_goes_on_and_to_daemon_says_so(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    assert to_running_daemon([TEXT]) is None  # the whole command starts a daemon of its own
    with pytest.raises(NoDaemon, match="no daemon with an API is running"):
        to_running_daemon([TEXT, "--to-daemon"])


#: Pieces of command lines: what a running daemon takes, spelled every way, and what it does not.
PIECES = st.sampled_from(
    [
        TEXT,
        "Hello.",
        "",
        "a=b",
        "-5",
        "- no",
        "--",
        "-",
        "--to-daemon",
        "--no-daemon",
        "--sim",
        "--voice",
        "festival",
        "--voice=flite:slt",
        "--voice=",
        "--vo",
        "--config",
        "lab.toml",
        "--config=lab.toml",
        "--api-port",
        "8765",
        "--api-port=9100",
        "--api-port=-1",
        "eighty",
        "--record",
        "said.npz",
        "-h",
        "--to-daemon=1",
        "--speak",
    ]
)


@settings(max_examples=400, deadline=None)
@given(st.lists(PIECES, max_size=6))
def test_what_the_daemon_takes_is_read_as_the_whole_command_line_reads_it(argv):
    """Where `daemon_request` takes a command line, `say`'s whole parser takes it too, with the same
    values and no option that sets up a daemon; anything else is left to that parser."""
    request = daemon_request(argv)
    if request is None:
        return
    parser = build_parser(full=("say",))
    args = parser.parse_args(["say", *argv])
    assert setup_options_given(args) == [] and not args.no_daemon
    for name in ("text", "voice", "config", "api_port", "to_daemon"):
        assert getattr(request, name) == getattr(args, name), (argv, name)
