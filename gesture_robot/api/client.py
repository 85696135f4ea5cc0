"""A client for the daemon's local API, for commands that hand work to a daemon already running.

`gesture-robot say TEXT` posts to the running daemon instead of starting one (where one runs): its bus
is open, its model loaded and its TTS engine warm, so the sound starts within the API's own
figure (docs/words.md), not after a daemon's start-up. Only the standard library's socket and
json are imported here (http.client pulls in email and ssl: a tenth of a second), so the command
itself starts at once.
"""

from __future__ import annotations

import json
import socket

from gesture_robot.api.address_file import NoDaemon
from gesture_robot.errors import GestureRobotError

TYPE_CHECKING = False  # for the type checker only: no typing at the command's start
if TYPE_CHECKING:
    from typing import Any


class NoDaemonListens(NoDaemon):
    """Nothing listens at the address (the connection was refused, so nothing was sent)."""


#: How long to wait for an answer: /say answers once the utterance's first part is prepared
#: (a fraction of a second; seconds on a machine loaded with other work).
ANSWER_TIMEOUT_S = 60.0


def post_json(host: str, port: int, path: str, body: dict[str, Any], token: str = "") -> dict[str, Any]:
    """POST `body` as JSON to the daemon's API on `host:port` and return its JSON answer.

    The request carries what the API's guards ask of every client (Host naming the address,
    a JSON content type, the `[api] token` when one is set); an error answer raises with the
    daemon's own one-line reason.
    """
    where = f"{host}:{port}"
    data = json.dumps(body).encode("utf-8")
    head = f"POST {path} HTTP/1.1\r\nHost: {where}\r\nContent-Type: application/json\r\nConnection: close\r\n"
    if token:
        head += f"Authorization: Bearer {token}\r\n"
    head += f"Content-Length: {len(data)}\r\n\r\n"
    try:
        with socket.create_connection((host, port), timeout=ANSWER_TIMEOUT_S) as connection:
            connection.sendall(head.encode("utf-8") + data)
            reply = b""
            while chunk := connection.recv(65536):
                reply += chunk
    except OSError as exc:
        kind = NoDaemonListens if isinstance(exc, ConnectionRefusedError) else GestureRobotError
        raise kind(
            f"no daemon answers on {where} ({exc.strerror or exc}): start one with `gesture-robot run ...` "
            "(its [api] port not 0), or say it with a daemon of its own (--no-daemon)"
        ) from exc
    status, answer = _status_and_json(reply)
    if status != 200:
        reason = answer.get("error", f"an answer that is not the API's ({reply[:80]!r})")
        raise GestureRobotError(f"the daemon on {where} refused {path} (HTTP {status}): {reason}")
    return answer


def _status_and_json(reply: bytes) -> tuple[int, dict[str, Any]]:
    head, _, data = reply.partition(b"\r\n\r\n")
    words = head.split(maxsplit=2)
    status = int(words[1]) if len(words) > 1 and words[1].isdigit() else 0
    try:
        answer = json.loads(data or b"{}")
    except ValueError:
        return status, {}
    return status, answer if isinstance(answer, dict) else {}
