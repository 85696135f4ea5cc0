"""The control API's guards, with real HTTP over real sockets: a web page cannot drive it
(Host, Origin, Content-Type), a token guards it beyond loopback, /speak reads only configured
directories without saying what exists elsewhere, and hostile or idle clients hold no more
than the bounded connections. The robot side is a small recording implementation of the
API's `RobotControl` interface (the daemon's own is exercised in test_api.py)."""

from __future__ import annotations

import http.client
import json
import socket
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from gesture_robot.api.server import ApiSettings, ControlApiServer, SpeakStarted
from gesture_robot.errors import ConfigError


class RecordingControl:
    """Does what a daemon would, as state, and keeps every call the API made."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, Any]] = []
        self.gestures_enabled = True

    def status(self) -> dict[str, Any]:
        return {"gestures_enabled": self.gestures_enabled}

    def stats(self) -> dict[str, Any]:
        return {"cycles": len(self.calls)}

    def set_gestures_enabled(self, enabled: bool) -> None:
        self.calls.append(("gestures", enabled))
        self.gestures_enabled = enabled

    def set_amplitude(self, amplitude: float) -> float:
        self.calls.append(("amplitude", amplitude))
        return amplitude

    def speak(self, path: Path) -> SpeakStarted:
        self.calls.append(("speak", path))
        return SpeakStarted(str(path), 1.0)

    def request_shutdown(self, reason: str) -> None:
        self.calls.append(("shutdown", reason))


@pytest.fixture
def api(tmp_path):
    speak_dir = tmp_path / "utterances"
    speak_dir.mkdir()
    control = RecordingControl()
    server = ControlApiServer(
        control, ApiSettings(port=0, speak_dirs=(speak_dir,), max_connections=8, request_timeout_s=0.5)
    )
    server.start()
    yield server, control, speak_dir
    server.stop()


def request(
    port: int,
    method: str,
    path: str,
    body: bytes | None = None,
    headers: dict[str, str] | None = None,
    host: str = "127.0.0.1",
) -> tuple[int, dict]:
    connection = http.client.HTTPConnection(host, port, timeout=10)
    all_headers = {"Content-Type": "application/json", **(headers or {})}
    connection.request(method, path, body=body, headers={k: v for k, v in all_headers.items() if v is not None})
    reply = connection.getresponse()
    status, data = reply.status, json.loads(reply.read() or b"{}")
    connection.close()
    return status, data


def raw_exchange(port: int, data: bytes) -> bytes:
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(data)
        chunks = []
        while chunk := sock.recv(4096):
            chunks.append(chunk)
    return b"".join(chunks)


def test_a_json_post_from_loopback_is_served(api):
    server, control, _ = api
    assert request(server.port, "POST", "/gestures/stop") == (200, {"gestures_enabled": False})
    assert control.calls == [("gestures", False)]


@pytest.mark.parametrize("host", ["evil.example:{port}", "127.0.0.1:1", "", "attacker.test"])
def test_a_host_that_is_not_the_bound_address_is_refused(api, host):
    server, control, _ = api
    status, body = request(server.port, "POST", "/shutdown", b"{}", {"Host": host.format(port=server.port)})
    assert status == 403 and "Host" in body["error"]
    assert control.calls == []


@pytest.mark.parametrize("origin", ["http://evil.example", "null", "http://127.0.0.1:1"])
def test_a_foreign_origin_is_refused(api, origin):
    server, control, _ = api
    status, body = request(server.port, "POST", "/gestures/stop", b"{}", {"Origin": origin})
    assert status == 403 and "other sites" in body["error"]
    assert control.calls == []


def test_the_api_s_own_origin_is_served(api):
    server, control, _ = api
    status, _ = request(server.port, "GET", "/status", headers={"Origin": f"http://127.0.0.1:{server.port}"})
    assert status == 200


@pytest.mark.parametrize(
    "content_type", ["text/plain", "application/x-www-form-urlencoded", "multipart/form-data", None]
)
def test_a_post_whose_body_is_not_declared_json_is_refused(api, content_type):
    server, control, _ = api
    status, body = request(server.port, "POST", "/amplitude", b'{"amplitude": 0.1}', {"Content-Type": content_type})
    assert status == 415 and "application/json" in body["error"]
    assert control.calls == []


@pytest.mark.parametrize("length, status", [("-1", 400), ("abc", 400), ("1" + "0" * 400, 413), ("99999999", 413)])
def test_a_bad_content_length_gets_an_answer_not_a_hang_or_a_traceback(api, length, status):
    server, _, _ = api
    reply = raw_exchange(
        server.port,
        f"POST /amplitude HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\n"
        f"Content-Type: application/json\r\nContent-Length: {length}\r\n\r\n".encode(),
    )
    assert reply.startswith(f"HTTP/1.0 {status}".encode()), reply[:200]
    assert b"Traceback" not in reply


def test_deeply_nested_json_is_a_bad_request(api):
    server, control, _ = api
    status, body = request(server.port, "POST", "/amplitude", b"[" * 100_000 + b"]" * 100_000)
    assert status == 413 or (status == 400 and "deeper" in body["error"])
    status, body = request(server.port, "POST", "/amplitude", b"[" * 5000 + b"]" * 5000)
    assert status == 400 and "deeper" in body["error"]
    assert control.calls == []


def test_speak_reads_a_file_under_the_configured_directories(api):
    server, control, speak_dir = api
    wav = speak_dir / "hello.wav"
    wav.write_bytes(b"RIFF")
    status, body = request(server.port, "POST", "/speak", json.dumps({"path": str(wav)}).encode())
    assert status == 200 and body["speaking"] == str(wav)
    assert control.calls == [("speak", wav)]


def test_speak_outside_the_directories_answers_the_same_whether_or_not_the_file_exists(api, tmp_path):
    server, control, speak_dir = api
    existing = tmp_path / "secret.wav"
    existing.write_bytes(b"RIFF")
    link = speak_dir / "link.wav"
    link.symlink_to(existing)
    answers = {
        str(p): request(server.port, "POST", "/speak", json.dumps({"path": str(p)}).encode())
        for p in (existing, tmp_path / "missing.wav", speak_dir / ".." / "secret.wav", link, Path("/etc/shadow"))
    }
    assert len({json.dumps(a) for a in answers.values()}) == 1, answers
    status, body = next(iter(answers.values()))
    assert status == 403 and "speak_dirs" in body["error"]
    assert control.calls == []


def test_speak_is_off_when_no_directory_is_configured():
    server = ControlApiServer(RecordingControl(), ApiSettings(port=0))
    server.start()
    try:
        status, body = request(server.port, "POST", "/speak", b'{"path": "/tmp/a.wav"}')
    finally:
        server.stop()
    assert status == 403 and "speak_dirs" in body["error"]


def test_listening_beyond_loopback_without_a_token_is_a_config_error():
    with pytest.raises(ConfigError, match="api.token"):
        ControlApiServer(RecordingControl(), ApiSettings(host="0.0.0.0", port=0))


def test_beyond_loopback_every_request_needs_the_token():
    control = RecordingControl()
    server = ControlApiServer(control, ApiSettings(host="0.0.0.0", port=0, token="s3cret-token"))
    server.start()
    try:
        host = {"Host": f"localhost:{server.port}"}
        without = request(server.port, "POST", "/gestures/stop", b"{}", host)
        wrong = request(server.port, "POST", "/gestures/stop", b"{}", {**host, "Authorization": "Bearer guess"})
        right = request(server.port, "POST", "/gestures/stop", b"{}", {**host, "Authorization": "Bearer s3cret-token"})
    finally:
        server.stop()
    assert without[0] == 401 and wrong[0] == 401 and "token" in without[1]["error"]
    assert right[0] == 200 and control.calls == [("gestures", False)]


def _api_threads() -> int:
    return sum("process_request_thread" in t.name for t in threading.enumerate())


def _closed_by_server(sock: socket.socket) -> bool:
    sock.settimeout(5.0)
    try:
        return sock.recv(4096) == b""
    except ConnectionResetError:
        return True
    except TimeoutError:
        return False


def test_idle_connections_are_bounded_and_timed_out_and_the_api_answers_again(api):
    server, _, _ = api
    idle = [socket.create_connection(("127.0.0.1", server.port), timeout=10) for _ in range(300)]
    try:
        time.sleep(0.2)
        assert _api_threads() <= server.settings.max_connections
        still_open = [sock for sock in idle if not _closed_by_server(sock)]
    finally:
        for sock in idle:
            sock.close()
    assert still_open == []  # refused at once past the bound, or cut at the request time-out
    assert server.refused_connections > 0
    assert request(server.port, "GET", "/status")[0] == 200


def test_a_request_trickled_byte_by_byte_is_cut_at_the_request_time_out(api):
    server, control, _ = api
    with socket.create_connection(("127.0.0.1", server.port), timeout=10) as sock:
        sent = 0
        head = f"POST /shutdown HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nX-Pad: ".encode()
        sock.sendall(head)
        try:
            for _ in range(100):  # 10 s of trickle at most; the time-out is 0.5 s
                sock.sendall(b"a")
                sent += 1
                time.sleep(0.1)
        except (BrokenPipeError, ConnectionResetError):
            pass
    assert sent < 100
    assert control.calls == []


def _trickler(port: int, head: bytes) -> socket.socket:
    """A client that sends `head` and then nothing more (a slow-loris connection)."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    sock.sendall(head)
    return sock


def test_slow_clients_holding_every_slot_cannot_lock_out_a_shutdown():
    """16 connections (the default bound) trickling their requests, half in the headers and half
    in a declared body, and renewing themselves as they are cut: `/shutdown` and `/status` are
    still answered, each taking the slot of the slowest, which is answered 408."""
    control = RecordingControl()
    server = ControlApiServer(control, ApiSettings(port=0))  # the daemon's bounds: 16, 5 s
    server.start()
    port, limit = server.port, server.settings.max_connections
    heads = [
        b"GET /status HTTP/1.1\r\nHost: 127.0.0.1:%d\r\nX-Pad: a" % port,
        b"POST /shutdown HTTP/1.1\r\nHost: 127.0.0.1:%d\r\nContent-Type: application/json\r\n"
        b"Content-Length: 60000\r\n\r\n{" % port,
    ]
    slow = [_trickler(port, heads[i % 2]) for i in range(limit)]
    try:
        time.sleep(0.2)  # every slot is taken by a slow client
        status = request(port, "GET", "/status")
        slow += [_trickler(port, heads[i % 2]) for i in range(limit)]  # they come back
        stop = request(port, "POST", "/shutdown", b"{}")
        cut = [sock for sock in slow[:2] if _closed_or_answered(sock)]
    finally:
        for sock in slow:
            sock.close()
        server.stop()
    assert status[0] == 200 and stop == (200, {"stopping": True})
    assert control.calls == [("shutdown", "API shutdown")]
    assert len(cut) == 2 and server.refused_connections >= 2


def _closed_or_answered(sock: socket.socket) -> bool:
    """The server cut this connection: it answered (408) and closed it, or reset it."""
    sock.settimeout(5.0)
    try:
        data = b""
        while chunk := sock.recv(4096):
            data += chunk
        return data == b"" or data.startswith(b"HTTP/1.0 408")
    except ConnectionResetError:
        return True
    except TimeoutError:
        return False


class OpeningControl(RecordingControl):
    """Opens the file first, as the daemon's speak mode does (`SpeakMode.start`)."""

    def speak(self, path: Path) -> SpeakStarted:
        from gesture_robot.audio.loading import AudioReader

        AudioReader(path)
        return super().speak(path)


def test_hostile_bodies_and_paths_get_a_one_line_answer_not_a_500(tmp_path):
    """A 5000-digit integer amplitude, a lone surrogate in a /speak path, a 5000-character file
    name under a speak directory: 400 or 409 with one line, never 500."""
    speak_dir = tmp_path / "utterances"
    speak_dir.mkdir()
    server = ControlApiServer(OpeningControl(), ApiSettings(port=0, speak_dirs=(speak_dir,)))
    server.start()
    try:
        answers = [
            request(server.port, "POST", "/amplitude", b'{"amplitude": 1' + b"0" * 5000 + b"}"),
            request(server.port, "POST", "/speak", json.dumps({"path": f"{speak_dir}/\ud800.wav"}).encode()),
            request(server.port, "POST", "/speak", json.dumps({"path": f"{speak_dir}/{'a' * 5000}.wav"}).encode()),
        ]
    finally:
        server.stop()
    for status, body in answers:
        assert status in (400, 409) and "\n" not in body["error"] and len(body["error"]) < 400, (status, body)
