"""SIGINT / SIGTERM: ask the daemon to blend to rest, switch torque off and exit 0.

Why a flag and not an exception: the signal arrives on the main thread at any point; raising
there could skip the torque-off. The handler only sets an event; the daemon's main loop sees it
and shuts down in order. A second signal while shutting down is logged and ignored (the rest
blend is bounded in time anyway).
"""

from __future__ import annotations

import logging
import signal
import threading
from types import FrameType

log = logging.getLogger(__name__)


class ShutdownRequest:
    """`event` is set by SIGINT/SIGTERM (or by `request()` from the API or a test)."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.reason = ""
        self._previous: dict[int, object] = {}

    def request(self, reason: str) -> None:
        if self.event.is_set():
            log.warning("%s received while already stopping: still blending to rest", reason)
            return
        self.reason = reason
        log.info("%s: blending to rest, then torque off", reason)
        self.event.set()

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.request(signal.Signals(signum).name)

    def install(self) -> None:
        """Install the handlers (main thread only; elsewhere this is a no-op)."""
        if threading.current_thread() is not threading.main_thread():
            return
        for signum in (signal.SIGINT, signal.SIGTERM):
            self._previous[signum] = signal.signal(signum, self._handle)

    def restore(self) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()
