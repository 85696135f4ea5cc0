"""The slow, per-servo reads off the control path: each servo's health (temperature, voltage,
load, hardware errors) for the monitor thread, and `scan` for the `scan` command. Each read
takes the bus lock for one servo at a time, so a goal write waits at most one servo's exchange.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable
from typing import Any

import numpy as np
from tqdm import tqdm

from gesture_robot.description import SERVO_MODELS
from gesture_robot.robot.bus import ServoHealth, ServoInfo
from gesture_robot.robot.servo_presence import ServoPresence

#: A goal sent this recently means a control loop is running: it takes the health reads.
GOALS_FLOWING_S = 0.2
#: A sweep the control loop has not finished by then is finished here (a loop that stopped
#: reading present positions must not leave the monitor waiting).
HEALTH_SWEEP_LIMIT_S = 5.0


class HealthReads(ServoPresence):
    """`read_health` and `scan`, one servo per lock hold; health in the control thread while it runs."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self._health_lock = threading.Lock()
        self._health_todo: list[int] = []
        #: Servos of the sweep whose read is under way (taken from `_health_todo`, not yet answered).
        self._health_reading: set[int] = set()
        #: How many more times each servo of the sweep is read after a read that got no reply.
        self._health_tries_left: dict[int, int] = {}
        self._health_got: dict[int, ServoHealth] = {}
        self._health_served = threading.Event()

    def read_health(self) -> list[ServoHealth]:
        """Every servo's health. While a control loop writes goals, its own thread takes the reads,
        one servo each time it reads present positions (`_service_pending`), after its write:
        then no other thread holds the bus when a goal is due (the monitor's sweep, 14 servos
        back to back, held it for 30-50 ms once a second: 3-4 goals unsent). Without goals
        flowing the reads are made here, one servo per lock hold. The sweep ends when every
        servo's read has come back, not when the last one was taken: a read still under way in
        the control thread is waited for (the monitor woken a cycle late used to report that
        servo not responding). A read that got no reply is made once more (`read_retries`) before
        the servo counts as not responding: one lost reply is not a silent servo."""
        self._require_open()
        with self._health_lock:
            self._health_todo = list(self.servo_ids)
            self._health_reading = set()
            self._health_tries_left = {sid: self.read_retries for sid in self.servo_ids}
            self._health_got = {}
            got = self._health_got
        deadline_s = time.monotonic() + HEALTH_SWEEP_LIMIT_S
        while True:
            with self._health_lock:
                if not self._health_todo and (not self._health_reading or time.monotonic() >= deadline_s):
                    break
                served_by_loop = self._goals_flowing() and time.monotonic() < deadline_s
                sid = None if served_by_loop or not self._health_todo else self._take_health_turn()
            if sid is None:
                self._health_served.wait(GOALS_FLOWING_S)
                self._health_served.clear()
                continue
            self._answer_health_turn(sid, self._health_of(sid))
        if not self._goals_flowing():
            self._service_pending()
        return [got.get(sid) or ServoHealth(self._joint_of[sid], responding=False) for sid in self.servo_ids]

    def _take_health_turn(self) -> int:
        """The next servo of the sweep to read, marked as under way (caller holds `_health_lock`)."""
        sid = self._health_todo.pop(0)
        self._health_reading.add(sid)
        return sid

    def _answer_health_turn(self, sid: int, health: ServoHealth) -> None:
        """Keep a servo's health for the sweep, or queue its read once more when it got no reply
        from a servo not known to be silent; then wake `read_health`."""
        with self._health_lock:
            self._health_reading.discard(sid)
            unanswered = not health.responding and self._connected and sid not in self._silent
            if unanswered and self._health_tries_left.get(sid, 0) > 0:
                self._health_tries_left[sid] -= 1
                self._health_todo.append(sid)
            else:
                self._health_got[sid] = health
        self._health_served.set()

    def _goals_flowing(self) -> bool:
        """A goal went out within `GOALS_FLOWING_S`: a control loop is writing (and reading)."""
        sent_s = self.last_goal_sent_s
        return sent_s is not None and time.monotonic() - sent_s < GOALS_FLOWING_S

    def _service_pending(self) -> None:
        """Between cycles (after the write, in the control thread): what `ServoPresence` does, and one
        servo's health read of a sweep `read_health` is waiting for."""
        super()._service_pending()
        with self._health_lock:
            sid = self._take_health_turn() if self._health_todo else None
        if sid is not None:
            self._answer_health_turn(sid, self._health_of(sid))

    def _health_of(self, servo_id: int) -> ServoHealth:
        """One servo's health (one lock hold); a hardware error is noted (and its reboot queued)."""
        name = self._joint_of[servo_id]
        if not self._connected or servo_id in self._silent:
            return ServoHealth(name, responding=False)
        with self._lock:
            item = self._transaction(lambda: self._read_health_of(servo_id))
        if item is None:
            return ServoHealth(name, responding=False)
        if item.hardware_error:
            self.hardware_errors[servo_id] = item.hardware_error
            if self.reboot_on_error:
                self._pending_reboots.add(servo_id)
        return item

    # ---------------------------------------------------------------------------- scanning --
    def scan(self, ids: Iterable[int] | None = None) -> list[ServoInfo]:
        wanted = list(ids) if ids is not None else list(self.servo_ids)
        found: list[ServoInfo] = []
        by_number = {m.model_number: m.name for m in SERVO_MODELS.values() if m.protocol == self.protocol}
        address, length = self._position_register()
        for sid in tqdm(wanted, desc="scan", unit="id", leave=False, disable=len(wanted) < 32):
            with self._lock:
                number = self._ping_locked(sid)
                if number is None:
                    continue
                reply = self._transaction(lambda: self._wire_read(sid, address, length))
                hardware = self._transaction(lambda: self._hardware_error_of(sid, reply.error if reply else 0)) or 0
            joint = self._joint_of.get(sid)
            position = None
            if reply is not None and joint is not None:
                index = self.robot.index(joint)
                ticks = np.full(len(self.servo_ids), np.nan)
                ticks[index] = self._decode_position(reply.data)
                position = float(self.tick_map.ticks_to_angles(ticks)[index])
            found.append(
                ServoInfo(sid, number, by_number.get(number), joint, position, hardware, self._error_words(hardware))
            )
        return found
