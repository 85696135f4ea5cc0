"""`say --to-daemon` finds the running daemon by the address file its API writes: the file is
this user's only (it holds the token), names the daemon's process, is removed by that daemon
alone, and a missing or stale one is one line saying what to do, before any request is made."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import pytest

from gesture_robot.api.address_file import (
    ApiAddress,
    address_file_path,
    configured_address,
    read_address,
    remove_address,
    write_address,
)
from gesture_robot.errors import GestureRobotError


@pytest.fixture
def runtime_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    return tmp_path


def test_the_address_is_written_for_this_user_only_and_read_back(runtime_dir):
    path = write_address(ApiAddress("127.0.0.1", 8765, "secret", os.getpid()))
    assert path == address_file_path() == runtime_dir / "gesture-robot" / "api.json"
    assert path.stat().st_mode & 0o777 == 0o600 and path.parent.stat().st_mode & 0o777 == 0o700
    assert read_address() == ApiAddress("127.0.0.1", 8765, "secret", os.getpid())


def test_only_the_daemon_it_names_removes_it(runtime_dir):
    write_address(ApiAddress("127.0.0.1", 8765, "", os.getpid()))
    remove_address(os.getpid() + 1)  # another daemon stopping leaves the running one's address
    assert address_file_path().exists()
    remove_address(os.getpid())
    assert not address_file_path().exists()


def test_a_missing_or_stale_address_says_what_to_do(runtime_dir):
    with pytest.raises(GestureRobotError, match="no daemon with an API is running"):
        read_address()
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    write_address(ApiAddress("127.0.0.1", 8765, "", gone.pid))
    with pytest.raises(GestureRobotError, match=rf"\(pid {gone.pid}\) is not running"):
        read_address()


def test_say_to_no_daemon_is_one_line_and_exit_2(runtime_dir):
    done = subprocess.run(
        [sys.executable, "-m", "gesture_robot", "say", "Hello there.", "--to-daemon"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "XDG_RUNTIME_DIR": str(runtime_dir)},
    )
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines() == [
        f"gesture-robot: error: no daemon with an API is running ({address_file_path()} is missing): "
        "start one with `gesture-robot run ...` (its [api] port not 0), or give --api-port"
    ]


def _closed_port() -> int:
    """A loopback port nothing listens on (a connection to it is refused at once)."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_a_named_api_is_read_as_plain_toml_and_anything_not_plainly_valid_is_left_to_the_config(tmp_path):
    assert configured_address(None, None) == ("127.0.0.1", 8765, "")  # config/default.toml's [api]
    lab = tmp_path / "lab.toml"
    lab.write_text('[api]\nport = 9100\ntoken = "lab-secret"\n')
    assert configured_address(lab, None) == ("127.0.0.1", 9100, "lab-secret")
    assert configured_address(lab, 9200) == ("127.0.0.1", 9200, "lab-secret")  # --api-port over the file
    for bad in ('port = "9100"', "port = true", "port = 70000", "token = 5", 'host = ["a"]'):
        lab.write_text(f"[api]\n{bad}\n")
        assert configured_address(lab, None) is None, bad
    lab.write_text("api = 3\n")
    assert configured_address(lab, None) is None


def _say(*args: str, runtime_dir, verbose: bool = False) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gesture_robot", *(["-v"] if verbose else []), "say", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "XDG_RUNTIME_DIR": str(runtime_dir)},
    )


def test_a_bad_api_value_in_the_named_config_is_the_configs_own_one_line_error(runtime_dir):
    lab = runtime_dir / "lab.toml"
    lab.write_text('[api]\nport = "8765"\n')
    done = _say("Hello there.", "--to-daemon", "--config", str(lab), runtime_dir=runtime_dir)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines() == [
        f"gesture-robot: error: {lab}: 'api.port': Input should be a valid integer; "
        "write a whole number without quotes (e.g. 8765)"
    ]


def test_the_command_to_a_daemon_imports_neither_the_config_nor_numpy(runtime_dir):
    """What makes it start at once: the address file or the named [api] read as plain TOML."""
    lab = runtime_dir / "lab.toml"
    lab.write_text(f"[api]\nport = {_closed_port()}\n")
    write_address(ApiAddress("127.0.0.1", _closed_port(), "", os.getpid()))
    script = (
        "import sys; from gesture_robot.cli import main; code = main(sys.argv[1:]); "
        "print(code, sorted(m for m in ('numpy', 'pydantic') if m in sys.modules))"
    )
    for where in ([], ["--config", str(lab)]):
        done = subprocess.run(
            [sys.executable, "-c", script, "say", "Hello there.", "--to-daemon", *where],
            capture_output=True,
            text=True,
            timeout=60,
            env={**os.environ, "XDG_RUNTIME_DIR": str(runtime_dir)},
        )
        assert "no daemon answers on 127.0.0.1:" in done.stderr, done.stderr
        assert done.stdout.split() == ["2", "[]"], (where, done.stdout, done.stderr)


def test_an_option_that_sets_up_a_daemon_is_refused_with_to_daemon(runtime_dir):
    done = _say("Hello there.", "--to-daemon", "--voice", "espeak-ng:en", "--record", "x.npz", runtime_dir=runtime_dir)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines() == [
        "gesture-robot: error: '--record': sets up a daemon of its own, which --to-daemon does not start; "
        "leave out --to-daemon to start one for this text, or leave out --record"
    ]


def test_plain_say_starts_a_daemon_of_its_own_where_none_listens(runtime_dir):
    """An address file naming a live process whose port refuses (a daemon stopping, a pid reused):
    plain `say` goes on to a daemon of its own (here refused at once for its unknown voice, which
    a running daemon would have been asked about), while --to-daemon says no daemon answers."""
    write_address(ApiAddress("127.0.0.1", _closed_port(), "", os.getpid()))
    own = _say("Hello there.", "--voice", "klingon", runtime_dir=runtime_dir, verbose=True)
    assert own.returncode == 2 and "Traceback" not in own.stderr
    assert "no running daemon takes the text" in own.stderr
    assert own.stderr.strip().splitlines()[-1].startswith("gesture-robot: error: 'voice': unknown TTS engine 'klingon'")
    insisted = _say("Hello there.", "--voice", "klingon", "--to-daemon", runtime_dir=runtime_dir)
    assert insisted.returncode == 2 and "no daemon answers on 127.0.0.1:" in insisted.stderr
