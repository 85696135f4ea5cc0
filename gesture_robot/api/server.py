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
- `POST /shutdown`          blend to rest, torque off, exit 0 (as SIGTERM).
Errors come back as `{"error": "..."}` with status 400 (bad request), 404 or 409.
"""

from __future__ import annotations

import json
import logging
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from gesture_robot.errors import GestureRobotError
from gesture_robot.ranges import AMPLITUDE_RANGE

log = logging.getLogger(__name__)

MAX_BODY_BYTES = 64 * 1024


class ApiError(Exception):
    def __init__(self, status: HTTPStatus, message: str):
        super().__init__(message)
        self.status = status


def _status(daemon) -> dict[str, Any]:
    control = daemon.control
    snap = daemon.stats.snapshot()
    speak = daemon.speak
    return {"gestures_enabled": control.gestures_enabled, "speaking": snap.speaking,
            "gesturing": snap.resting_reason == "" and snap.speaking,
            "resting_reason": snap.resting_reason or ("silence" if not snap.speaking else ""),
            "amplitude": daemon.amplitude, "speaking_file": str(speak.path) if speak else None,
            "robot": daemon.robot.name, "bus": type(daemon.bus).__name__}


def _amplitude(daemon, body: dict[str, Any]) -> dict[str, Any]:
    value = body.get("amplitude")
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise ApiError(HTTPStatus.BAD_REQUEST, 'give {"amplitude": NUMBER}')
    lo, hi = AMPLITUDE_RANGE
    if not lo <= float(value) <= hi:
        raise ApiError(HTTPStatus.BAD_REQUEST, f"amplitude {value} is outside {lo}..{hi}")
    daemon.set_amplitude(float(value))
    return {"amplitude": daemon.amplitude}


def _speak(daemon, body: dict[str, Any]) -> dict[str, Any]:
    path = body.get("path")
    if not isinstance(path, str) or not path:
        raise ApiError(HTTPStatus.BAD_REQUEST, 'give {"path": "/path/to/utterance.wav"}')
    try:
        request = daemon.start_speaking(path)
    except GestureRobotError as exc:
        raise ApiError(HTTPStatus.CONFLICT, str(exc).splitlines()[0]) from exc
    return {"speaking": str(request.path), "duration_s": request.angles_rad.shape[0] / request.fps}


def _routes(daemon) -> dict[tuple[str, str], Any]:
    def set_gestures(on: bool):
        def handler(body: dict[str, Any]) -> dict[str, Any]:
            daemon.control.gestures_enabled = on
            log.info("API: gestures %s", "on" if on else "off")
            return {"gestures_enabled": on}
        return handler

    def shutdown(body: dict[str, Any]) -> dict[str, Any]:
        daemon.shutdown.request("API shutdown")
        return {"stopping": True}

    return {
        ("GET", "/status"): lambda body: _status(daemon),
        ("GET", "/stats"): lambda body: daemon.stats.snapshot().to_dict(),
        ("POST", "/gestures/start"): set_gestures(True),
        ("POST", "/gestures/stop"): set_gestures(False),
        ("POST", "/amplitude"): lambda body: _amplitude(daemon, body),
        ("POST", "/speak"): lambda body: _speak(daemon, body),
        ("POST", "/shutdown"): shutdown,
    }


def _handler_class(routes: dict[tuple[str, str], Any]) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        server_version = "gesture-robot"

        def _reply(self, status: HTTPStatus, payload: dict[str, Any]) -> None:
            data = json.dumps(payload).encode("utf-8")
            self.send_response(status)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

        def _body(self) -> dict[str, Any]:
            length = int(self.headers.get("Content-Length") or 0)
            if length > MAX_BODY_BYTES:
                raise ApiError(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, "body too large")
            if length == 0:
                return {}
            try:
                body = json.loads(self.rfile.read(length))
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise ApiError(HTTPStatus.BAD_REQUEST, f"body is not JSON ({exc})") from exc
            if not isinstance(body, dict):
                raise ApiError(HTTPStatus.BAD_REQUEST, "body must be a JSON object")
            return body

        def _dispatch(self, method: str) -> None:
            path = self.path.split("?", 1)[0].rstrip("/") or "/"
            route = routes.get((method, path))
            try:
                if route is None:
                    known = ", ".join(f"{m} {p}" for m, p in routes)
                    allowed = [m for m, p in routes if p == path]
                    if allowed:
                        raise ApiError(HTTPStatus.METHOD_NOT_ALLOWED, f"use {allowed[0]} {path}")
                    raise ApiError(HTTPStatus.NOT_FOUND, f"no endpoint {path}; endpoints: {known}")
                self._reply(HTTPStatus.OK, route(self._body() if method == "POST" else {}))
            except ApiError as exc:
                self._reply(exc.status, {"error": str(exc)})
            except Exception as exc:  # the API must never take the daemon down
                log.exception("API %s %s failed", method, path)
                self._reply(HTTPStatus.INTERNAL_SERVER_ERROR, {"error": str(exc)})

        def do_GET(self) -> None:
            self._dispatch("GET")

        def do_POST(self) -> None:
            self._dispatch("POST")

        def log_message(self, format: str, *args: Any) -> None:
            log.debug("API: " + format, *args)

    return Handler


class ControlApiServer:
    """Serves the routes for `daemon` on (host, port) in a background thread; port 0 picks one."""

    def __init__(self, daemon, host: str = "127.0.0.1", port: int = 8765):
        try:
            self._server = ThreadingHTTPServer((host, port), _handler_class(_routes(daemon)))
        except OSError as exc:
            raise GestureRobotError(f"control API cannot listen on {host}:{port} ({exc.strerror}); "
                                    "choose another with [api] port in the config, or 0 to disable it") from exc
        self._server.daemon_threads = True
        self._thread = threading.Thread(target=self._server.serve_forever, name="api", daemon=True)
        if host not in ("127.0.0.1", "localhost", "::1"):
            log.warning("control API listening on %s: reachable from the network, it has no authentication", host)

    @property
    def port(self) -> int:
        return self._server.server_address[1]

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._server.shutdown()
        self._server.server_close()
