"""The daemon's local HTTP control API (JSON in and out, loopback by default).

Why HTTP: every dialogue system and shell can speak it (`curl`), it needs nothing beyond the
standard library, and loopback keeps it off the network unless the user binds it elsewhere.

Endpoints:
- `GET  /status`            what the robot is doing: gesturing or resting (and why), amplitude,
                            the file being spoken.
- `GET  /stats`             latency / jitter / deadline-miss figures (as `--stats` prints).
- `POST /gestures/start`    gesture while speech is heard (the default).
- `POST /gestures/stop`     blend to rest and stay there, whatever is heard.
- `POST /amplitude`         body `{"amplitude": 0.8}` (0 still .. 1.5 exaggerated).
- `POST /speak`             body `{"path": "/abs/path/utterance.wav"}`: say it through the
                            speakers and gesture to it (gestures computed with full lookahead).
                            Only files under `[api] speak_dirs` are read. With `"text"` (its
                            transcript) its words' gestures too (docs/words.md).
- `POST /say`               body `{"text": "No, I did not.", "voice": "espeak-ng:en"}` (voice
                            optional): say the text (TTS) and gesture to it and its words.
- `POST /words`             body `{"words": [{"word", "start_s", "end_s"}, ...]}`: words a
                            recogniser heard, times on this machine's time.monotonic(); their
                            gestures join the live motion (late ones: head shakes and nods only).
- `POST /shutdown`          blend to rest, torque off, exit 0 (as SIGTERM).
- `GET  /` and the console's routes (`api.console`): the lab console page, its telemetry, servo
                            health, speakable files and records.
Errors come back as `{"error": "..."}` with status 400 (bad request), 401 (token), 403 (Host,
Origin or a path outside speak_dirs), 404, 405, 408 (too slow), 409, 413 or 415.

Why the checks: any web page open in a browser on the robot's computer can send requests to
127.0.0.1. A browser always names the page's site in `Origin` on a cross-site POST, cannot send
`Content-Type: application/json` cross-site without the server's consent (a CORS preflight this
server never grants), and a DNS-rebinding page reaches us with its own name in `Host`. So a
request must name the bound address in `Host`, carry no foreign `Origin`, and POST JSON; beyond
loopback it must also carry `Authorization: Bearer <[api] token>`.

Resources: at most `max_connections` requests are served at once; each must arrive whole within
`request_timeout_s`; bodies are at most `MAX_BODY_BYTES` and JSON at most `MAX_JSON_DEPTH` deep.
When every slot is taken, a new connection takes the slot of the one that has been arriving
longest (it is cut, answered 408): slow clients trickling bytes cannot lock a stop out, since a
real client's request (curl's `/shutdown`) arrives whole at once and is never the oldest.
"""

from __future__ import annotations

import hmac
import io
import ipaddress
import json
import logging
import os
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol
from urllib.parse import parse_qs

from gesture_robot.api.address_file import ApiAddress, remove_address, write_address
from gesture_robot.api.console import PUBLIC_PATHS, ConsoleControl, console_routes
from gesture_robot.api.replies import ApiError, RawReply, refused
from gesture_robot.errors import ConfigError, GestureRobotError
from gesture_robot.ranges import AMPLITUDE_RANGE

if TYPE_CHECKING:
    from _typeshed import WriteableBuffer

log = logging.getLogger(__name__)

MAX_BODY_BYTES = 64 * 1024
#: Digits a Content-Length may have (MAX_BODY_BYTES has 5): longer is refused before parsing.
MAX_CONTENT_LENGTH_DIGITS = 9
#: Nesting a request body may have; every endpoint takes a flat object.
MAX_JSON_DEPTH = 8


@dataclass(frozen=True)
class SpeakStarted:
    """What `/speak` answers: the file being said and how long its gestures last."""

    path: str
    duration_s: float


class RobotControl(Protocol):
    """What the API may do to the robot; the daemon implements it (`runtime.daemon.DaemonControl`)."""

    def status(self) -> dict[str, Any]: ...

    def stats(self) -> dict[str, Any]: ...

    def set_gestures_enabled(self, enabled: bool) -> None: ...

    def set_amplitude(self, amplitude: float) -> float: ...

    def speak(self, path: Path, text: str | None = None) -> SpeakStarted: ...

    def say(self, text: str, voice: str | None = None) -> SpeakStarted: ...

    def add_words(self, words: object) -> dict[str, Any]: ...

    def request_shutdown(self, reason: str) -> None: ...


class ApiControl(RobotControl, ConsoleControl, Protocol):
    """What the whole API asks of the daemon: the robot's routes and the console's."""


@dataclass(frozen=True)
class ApiSettings:
    """`[api]` in the config: where to listen, the token, what /speak may read, resource bounds."""

    host: str = "127.0.0.1"
    port: int = 8765
    token: str = ""
    speak_dirs: tuple[Path, ...] = ()
    max_connections: int = 16
    request_timeout_s: float = 5.0

    @property
    def loopback(self) -> bool:
        return _is_loopback(self.host)


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _host_names(settings: ApiSettings) -> set[str]:
    """The names a request may give in `Host` (lower case, without the port)."""
    host = settings.host.lower()
    if settings.loopback:
        return {"127.0.0.1", "localhost", "[::1]"}
    if host in ("0.0.0.0", "::", ""):
        names = {"localhost", "127.0.0.1", "[::1]", socket.gethostname().lower(), socket.getfqdn().lower()}
        try:
            names |= {str(info[4][0]) for info in socket.getaddrinfo(socket.gethostname(), None)}
        except OSError:
            pass
        return {f"[{n}]" if ":" in n and not n.startswith("[") else n for n in names}
    return {f"[{host}]" if ":" in host else host}


def resolve_speak_path(raw: str, speak_dirs: tuple[Path, ...]) -> Path:
    """The file `/speak` may read, or an ApiError that says the same whether or not `raw` exists
    (symbolic links are followed before the check, so a link cannot lead outside)."""
    if not speak_dirs:
        raise ApiError(
            HTTPStatus.FORBIDDEN, "/speak is off: list the directories it may read in [api] speak_dirs in the config"
        )
    if not os.path.isabs(raw) or "\x00" in raw:
        raise ApiError(HTTPStatus.BAD_REQUEST, 'give an absolute path: {"path": "/dir/utterance.wav"}')
    try:
        os.fsencode(raw)  # a lone surrogate (JSON "\ud800") names no file on any file system
    except UnicodeEncodeError:
        raise ApiError(HTTPStatus.BAD_REQUEST, "the path is not valid text (a lone surrogate)") from None
    real = os.path.realpath(raw)
    for folder in speak_dirs:
        root = os.path.realpath(folder)
        if os.path.commonpath([root, real]) == root and real != root:
            return Path(real)
    raise ApiError(HTTPStatus.FORBIDDEN, "the path is not under a directory listed in [api] speak_dirs")


def _json_depth_ok(text: str, limit: int) -> bool:
    """Whether brackets nest at most `limit` deep (counted outside strings), before parsing."""
    depth, in_string, escaped = 0, False, False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            if depth > limit:
                return False
        elif ch in "]}":
            depth -= 1
    return True


def _amplitude(control: RobotControl, body: dict[str, Any]) -> dict[str, Any]:
    value = body.get("amplitude")
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise ApiError(HTTPStatus.BAD_REQUEST, 'give {"amplitude": NUMBER}')
    lo, hi = AMPLITUDE_RANGE
    if not lo <= float(value) <= hi:
        raise ApiError(HTTPStatus.BAD_REQUEST, f"amplitude {value} is outside {lo}..{hi}")
    return {"amplitude": control.set_amplitude(float(value))}


def _speak(control: RobotControl, settings: ApiSettings, body: dict[str, Any]) -> dict[str, Any]:
    raw = body.get("path")
    if not isinstance(raw, str) or not raw:
        raise ApiError(HTTPStatus.BAD_REQUEST, 'give {"path": "/path/to/utterance.wav"}')
    path = resolve_speak_path(raw, settings.speak_dirs)
    text = body.get("text")
    if text is not None and not isinstance(text, str):
        raise ApiError(HTTPStatus.BAD_REQUEST, '"text" must be the transcript as a string')
    try:
        started = refused(lambda: control.speak(path) if text is None else control.speak(path, text))
    except OSError as exc:  # under a speak directory, but no readable file (a name too long, ...)
        raise ApiError(HTTPStatus.BAD_REQUEST, f"cannot read {path.name[:80]!r} ({exc.strerror})") from exc
    return {"speaking": started.path, "duration_s": started.duration_s}


def _say(control: RobotControl, body: dict[str, Any]) -> dict[str, Any]:
    text, voice = body.get("text"), body.get("voice")
    if not isinstance(text, str) or (voice is not None and not isinstance(voice, str)):
        raise ApiError(HTTPStatus.BAD_REQUEST, 'give {"text": "what to say"} (and "voice": "espeak-ng:en" if you like)')
    started = refused(lambda: control.say(text, voice))  # a bad text or voice: 400
    return {"saying": text if len(text) <= 80 else text[:77] + "...", "duration_s": started.duration_s}


def _words(control: RobotControl, body: dict[str, Any]) -> dict[str, Any]:
    try:
        return control.add_words(body.get("words"))
    except ConfigError as exc:
        raise ApiError(HTTPStatus.BAD_REQUEST, str(exc).splitlines()[0]) from exc


def _routes(control: ApiControl, settings: ApiSettings) -> dict[tuple[str, str], Any]:
    def set_gestures(on: bool) -> Callable[[dict[str, Any]], dict[str, Any]]:
        def handler(body: dict[str, Any]) -> dict[str, Any]:
            control.set_gestures_enabled(on)
            log.info("API: gestures %s", "on" if on else "off")
            return {"gestures_enabled": on}

        return handler

    def shutdown(body: dict[str, Any]) -> dict[str, Any]:
        control.request_shutdown("API shutdown")
        return {"stopping": True}

    routes = {
        ("GET", "/status"): lambda body: control.status(),
        ("GET", "/stats"): lambda body: control.stats(),
        ("POST", "/gestures/start"): set_gestures(True),
        ("POST", "/gestures/stop"): set_gestures(False),
        ("POST", "/amplitude"): lambda body: _amplitude(control, body),
        ("POST", "/speak"): lambda body: _speak(control, settings, body),
        ("POST", "/say"): lambda body: _say(control, body),
        ("POST", "/words"): lambda body: _words(control, body),
        ("POST", "/shutdown"): shutdown,
    }
    routes.update(console_routes(control, routes))
    return routes


class _DeadlineReader(io.RawIOBase):
    """Socket reads that share one deadline, so a client trickling a byte at a time cannot hold
    a connection longer than the request time-out; `cut` set (the server gave the slot to a newer
    connection, and shut the socket's reading side to wake us) ends the request the same way."""

    def __init__(self, sock: socket.socket, deadline_s: float, cut: threading.Event):
        self._sock = sock
        self._deadline_s = deadline_s
        self._cut = cut

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: WriteableBuffer) -> int:
        remaining = self._deadline_s - time.monotonic()
        if remaining <= 0 or self._cut.is_set():
            raise TimeoutError("request time-out")
        self._sock.settimeout(remaining)
        received = self._sock.recv_into(buffer)
        if self._cut.is_set():
            raise TimeoutError("request cut for a newer connection")
        return received


def _query(path: str) -> dict[str, str]:
    """A GET's query parameters (the last of each name)."""
    return {key: values[-1] for key, values in parse_qs(path.partition("?")[2]).items()}


def _handler_class(routes: dict[tuple[str, str], Any], settings: ApiSettings) -> type[BaseHTTPRequestHandler]:
    hosts = _host_names(settings)
    token = settings.token.encode("utf-8")

    class Handler(BaseHTTPRequestHandler):
        server_version = "gesture-robot"
        server: _BoundedServer  # the one server class this handler is made for

        def setup(self) -> None:
            super().setup()
            deadline = time.monotonic() + settings.request_timeout_s
            self.rfile = io.BufferedReader(
                _DeadlineReader(self.connection, deadline, self.server.cut_event(self.connection))
            )

        def handle(self) -> None:
            try:
                super().handle()
            except (BrokenPipeError, ConnectionResetError):  # the client left (or was cut) before its answer
                log.debug("API: a client left before its answer")

        def _reply(self, status: HTTPStatus, payload: dict[str, Any]) -> None:
            data = json.dumps(payload).encode("utf-8")
            self.send_response(status)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.send_header("Connection", "close")
            self.end_headers()
            self.wfile.write(data)

        def _reply_raw(self, reply: RawReply) -> None:
            self.send_response(HTTPStatus.OK)
            self.send_header("Content-Type", reply.content_type)
            self.send_header("Content-Length", str(len(reply.data)))
            for name, value in reply.headers.items():
                self.send_header(name, value)
            self.send_header("Connection", "close")
            self.end_headers()
            self.wfile.write(reply.data)

        def _check_origin(self, path: str) -> None:
            host = (self.headers.get("Host") or "").strip().lower()
            name, _, given_port = host.rpartition(":") if not host.endswith("]") else (host, "", "")
            if ":" not in host or (host.endswith("]") and host.startswith("[")):
                name, given_port = host, "80"  # no port given: the scheme's default
            if name not in hosts or given_port != str(self.server.server_address[1]):
                raise ApiError(HTTPStatus.FORBIDDEN, "Host must name the address the API listens on")
            origin = self.headers.get("Origin")
            if origin is not None and origin.strip().lower() != f"http://{host}":
                raise ApiError(HTTPStatus.FORBIDDEN, "requests from web pages of other sites are refused")
            if token and path not in PUBLIC_PATHS:
                given = (self.headers.get("Authorization") or "").removeprefix("Bearer ").strip().encode("utf-8")
                if not hmac.compare_digest(given, token):
                    raise ApiError(HTTPStatus.UNAUTHORIZED, "give the [api] token: Authorization: Bearer TOKEN")

        def _body(self) -> dict[str, Any]:
            kind = (self.headers.get("Content-Type") or "").split(";", 1)[0].strip().lower()
            if kind != "application/json":
                raise ApiError(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, "POST needs Content-Type: application/json")
            text = (self.headers.get("Content-Length") or "0").strip()
            if not (text.isascii() and text.isdigit()):
                raise ApiError(HTTPStatus.BAD_REQUEST, "Content-Length must be a number of bytes")
            if len(text) > MAX_CONTENT_LENGTH_DIGITS or int(text) > MAX_BODY_BYTES:
                raise ApiError(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"body larger than {MAX_BODY_BYTES} bytes")
            length = int(text)
            if length == 0:
                return {}
            data = self.rfile.read(length)
            if len(data) < length:
                raise ApiError(HTTPStatus.BAD_REQUEST, "body shorter than its Content-Length")
            try:
                decoded = data.decode("utf-8")
                if not _json_depth_ok(decoded, MAX_JSON_DEPTH):
                    raise ApiError(HTTPStatus.BAD_REQUEST, f"body nests deeper than {MAX_JSON_DEPTH} levels")
                body = json.loads(decoded)
            except ValueError as exc:  # not UTF-8, not JSON, or an integer past Python's digit limit
                raise ApiError(HTTPStatus.BAD_REQUEST, f"body is not JSON ({str(exc).split(':')[0]})") from exc
            if not isinstance(body, dict):
                raise ApiError(HTTPStatus.BAD_REQUEST, "body must be a JSON object")
            return body

        def _dispatch(self, method: str) -> None:
            path = self.path.split("?", 1)[0].rstrip("/") or "/"
            route = routes.get((method, path))
            try:
                self._check_origin(path)
                if route is None:
                    known = ", ".join(f"{m} {p}" for m, p in routes)
                    allowed = [m for m, p in routes if p == path]
                    if allowed:
                        raise ApiError(HTTPStatus.METHOD_NOT_ALLOWED, f"use {allowed[0]} {path}")
                    raise ApiError(HTTPStatus.NOT_FOUND, f"no endpoint {path}; endpoints: {known}")
                body = self._body() if method == "POST" else _query(self.path)
                self.server.arrived(self.connection)  # whole: no newer connection cuts it now
                result = route(body)
                if isinstance(result, RawReply):
                    self._reply_raw(result)
                else:
                    self._reply(HTTPStatus.OK, result)
            except ApiError as exc:
                self._reply(exc.status, {"error": str(exc)})
            except TimeoutError:
                self._reply(HTTPStatus.REQUEST_TIMEOUT, {"error": "the request did not arrive in time"})
            except Exception as exc:  # the API must never take the daemon down
                log.exception("API %s %s failed", method, path)
                self._reply(HTTPStatus.INTERNAL_SERVER_ERROR, {"error": f"internal error ({type(exc).__name__})"})

        def do_GET(self) -> None:
            self._dispatch("GET")

        def do_POST(self) -> None:
            self._dispatch("POST")

        def log_message(self, format: str, *args: Any) -> None:
            log.debug("API: " + format, *args)

    return Handler


class _BoundedServer(ThreadingHTTPServer):
    """At most `limit` connections at once. One past it takes the slot of the connection whose
    request has been arriving longest (cut: `_DeadlineReader`); when every slot is serving a
    whole request, it is closed on accept (no thread, no fd kept)."""

    daemon_threads = True
    #: Kernel accept queue: a burst is accepted (and past the bound, closed) at once, instead of
    #: waiting in the queue while clients retry their connect for seconds.
    request_queue_size = 128
    #: How long accepting waits for a cut connection's thread to give its slot back (it is woken
    #: at once; this only bounds a thread the machine does not run).
    CUT_WAIT_S = 1.0

    def __init__(self, address: tuple[str, int], handler: type[BaseHTTPRequestHandler], limit: int):
        if ":" in address[0]:
            self.address_family = socket.AF_INET6
        super().__init__(address, handler)
        self._slots = threading.BoundedSemaphore(limit)
        self.limit = limit
        self.refused = 0  # connections closed or cut because the bound was reached
        self._warned_s = float("-inf")
        #: Connections whose request is still arriving, oldest first, each with its cut event.
        self._arriving: dict[socket.socket, threading.Event] = {}
        self._arriving_lock = threading.Lock()

    def cut_event(self, request: socket.socket) -> threading.Event:
        with self._arriving_lock:
            return self._arriving.get(request) or threading.Event()

    def arrived(self, request: socket.socket) -> None:
        """`request`'s request is read whole: it keeps its slot until it is answered."""
        with self._arriving_lock:
            self._arriving.pop(request, None)

    def _cut_oldest_arriving(self) -> bool:
        with self._arriving_lock:
            if not self._arriving:
                return False
            oldest = next(iter(self._arriving))
            self._arriving.pop(oldest).set()
        try:
            oldest.shutdown(socket.SHUT_RD)  # wakes its thread's read; the 408 can still be written
        except OSError:
            pass
        return True

    def _take_slot(self) -> bool:
        if self._slots.acquire(blocking=False):
            return True
        self.refused += 1
        now = time.monotonic()
        if now - self._warned_s > 10.0:
            log.warning(
                "control API: more than %d connections at once; cutting the slowest (%d so far)",
                self.limit,
                self.refused,
            )
            self._warned_s = now
        return self._cut_oldest_arriving() and self._slots.acquire(timeout=self.CUT_WAIT_S)

    def process_request(self, request: socket.socket | tuple[bytes, socket.socket], client_address: object) -> None:
        if not self._take_slot():
            self.shutdown_request(request)
            return
        with self._arriving_lock:
            self._arriving[_stream_socket(request)] = threading.Event()
        try:
            super().process_request(request, client_address)
        except BaseException:
            self.arrived(_stream_socket(request))
            self._slots.release()
            raise

    def process_request_thread(
        self, request: socket.socket | tuple[bytes, socket.socket], client_address: object
    ) -> None:
        try:
            super().process_request_thread(request, client_address)
        finally:
            self.arrived(_stream_socket(request))
            self._slots.release()


def _stream_socket(request: socket.socket | tuple[bytes, socket.socket]) -> socket.socket:
    """A TCP server's request: its connection's socket (only a datagram server's is a tuple)."""
    if isinstance(request, tuple):
        raise TypeError("the control API serves TCP connections only")
    return request


class ControlApiServer:
    """Serves the routes for `control` as `settings` say, in a background thread; port 0 picks one."""

    def __init__(self, control: ApiControl, settings: ApiSettings):
        if not settings.loopback and not settings.token:
            raise ConfigError(
                None,
                "api.token",
                f"the control API on {settings.host} is reachable from the network but has no token",
                "set [api] token to a long random string, or host = \"127.0.0.1\"",
            )
        self.settings = settings
        try:
            self._server = _BoundedServer(
                (settings.host, settings.port),
                _handler_class(_routes(control, settings), settings),
                settings.max_connections,
            )
        except OSError as exc:
            raise GestureRobotError(
                f"control API cannot listen on {settings.host}:{settings.port} ({exc.strerror}); "
                "choose another with [api] port in the config, or 0 to disable it"
            ) from exc
        self._thread = threading.Thread(target=self._server.serve_forever, name="api", daemon=True)
        if not settings.loopback:
            log.warning("control API listening on %s: reachable from the network (token required)", settings.host)

    @property
    def port(self) -> int:
        return self._server.server_address[1]

    @property
    def refused_connections(self) -> int:
        return self._server.refused

    def start(self) -> None:
        self._thread.start()
        where = ApiAddress(self.settings.host, self.port, self.settings.token, os.getpid())
        try:
            write_address(where)
        except OSError as exc:  # the API serves all the same; only `say` cannot find it
            log.warning("could not write the API's address file (%s): `say` needs --api-port to find it", exc)

    def stop(self) -> None:
        if self._thread.is_alive():  # bound but never started (the daemon failed before): close only
            remove_address(os.getpid())
            self._server.shutdown()
        self._server.server_close()
