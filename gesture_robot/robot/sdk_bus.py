"""`SdkServoBus`: the `ServoBus` contract once for every SDK-driven bus (open, torque, goals,
present positions, health, close), on top of the wire (`sdk_wire`) and servo presence
(`servo_presence`); `DynamixelBus`, `DynamixelProtocol1Bus` and `FeetechBus` subclass it.

Threads: the control thread calls `write_goals` / `read_positions`, a monitor thread may call
`read_health`; one lock covers every transaction (the SDKs are not thread-safe), and
`write_goals` waits for it at most `write_budget_s` (`WRITE_BUDGET_SHARE` of the control
period, in seconds), then gives up with False rather than stall the loop (nothing is sent later
behind the caller's back: the caller's limiter bounds the next step from what really left), and
sends nothing that would go on the wire after the caller's `not_after_s` (the port checks it
where the bytes go out, `TimedPortMixin.writePort`);
`read_positions` waits at most `read_wait_s` (one period: the next cycle reads again). A cable
pull makes the bus hold (no writes, NaN reads) while a background thread reconnects with
exponential backoff (`servo_presence`).
"""

from __future__ import annotations

import logging
import time

import numpy as np

from gesture_robot.description import SERVO_MODELS
from gesture_robot.errors import BusError, SafetyError
from gesture_robot.robot.health_reads import HealthReads
from gesture_robot.robot.sdk_packets import Reply
from gesture_robot.robot.servo_presence import MISSES_BEFORE_NOT_RESPONDING

log = logging.getLogger(__name__)

#: After this many position reads in a row given up at their deadline before a servo answered,
#: the next reads wait for it as long as its own timeout says (a cycle may start late), so a
#: servo that stopped answering is still found silent (`MISSES_BEFORE_NOT_RESPONDING` such reads).
CUT_READS_BEFORE_FULL = 4
CLOSE_RETRIES = 3
#: Ping passes over the robot's ids when the bus opens: a servo is absent only when it answered
#: none of them. One lost reply (a host too busy to read it before its timeout, a servo still
#: booting after power-on) is not yet an absent servo, and with every reply of one pass lost the
#: daemon would refuse to start.
OPEN_PING_PASSES = 3
#: While closing, servos that did not confirm torque off are tried again this often (s).
CLOSE_RETRY_EVERY_S = 0.1


class SdkServoBus(HealthReads):
    """The task-shaped bus (goals, positions, health) over `HealthReads`, `ServoPresence` and `SdkWire`; vendor
    subclasses define the `_wire_*` calls and table facts."""

    # ------------------------------------------------------------------------- open/close --
    def open(self) -> None:
        if not self._closed:
            return
        self._find_port()
        with self._lock:
            self._open_port_locked()
            found = self._ping_passes_locked()
        if not found:
            self._close_port_locked()
            raise BusError(
                f"{self.port_name}: no servo answered at {self.baud} baud (ids {list(self.servo_ids)}); "
                "check servo power, the baud rate (--baud), the protocol (--protocol) and the ids"
            )
        self._check_models(found)
        self._silent = set(self.servo_ids) - set(found)
        for sid in self._silent:
            self._report_silent(sid)
        self._closed = False
        self._connected = True
        self._probe_only = False
        self._stop.clear()
        self._configure()
        log.info("%s bus on %s: %d of %d servos answer", self.protocol, self.port_name, len(found), len(self.servo_ids))

    def _ping_passes_locked(self) -> dict[int, int]:
        """Model numbers of the servos that answered a ping in any of `OPEN_PING_PASSES` passes, each
        pass asking only those that have not answered yet."""
        found: dict[int, int] = {}
        for _ in range(OPEN_PING_PASSES):
            for sid in self.servo_ids:
                if sid not in found and (model := self._ping_locked(sid)) is not None:
                    found[sid] = model
            if len(found) == len(self.servo_ids):
                break
        return found

    def open_port(self) -> None:
        """Open the port only, for tools that probe an unknown bus (`scan`): no servo needs to answer,
        nothing is written, and `close()` leaves every torque as it is."""
        if not self._closed:
            return
        self._find_port()
        with self._lock:
            self._open_port_locked()
        self._probe_only = True
        self._closed = False
        self._connected = True
        self._stop.clear()

    def close(self) -> None:
        """Torque off on every servo, confirmed by its reply: while one has not confirmed (the port
        gone, the servo silent) keep reconnecting and trying for `torque_off_within_s`; then
        release the port. `torque_off_confirmed` / `torque_off_unconfirmed` say how it went."""
        if self._closed:
            return
        self._torque_wanted = False  # from here on nothing switches torque back on
        self._stop.set()  # the background reconnect ends; we try ourselves
        if self._reconnect_thread is not None:
            self._reconnect_thread.join(timeout=3.0)
            self._reconnect_thread = None
        if not self._probe_only:
            self.torque_off_confirmed = self._torque_off_within(self.torque_off_within_s)
            if self._connected:
                self._restore_position_limits()
        with self._lock:
            self._close_port_locked()
        self._connected = False
        self._closed = True

    def _check_models(self, found: dict[int, int]) -> None:
        for servo in self.robot.servos():
            number = found.get(servo.id)
            if number is not None and number != servo.model.model_number:
                actual = next(
                    (m.name for m in SERVO_MODELS.values() if m.model_number == number and m.protocol == self.protocol),
                    f"model number {number}",
                )
                self._close_port_locked()
                raise BusError(
                    f"{self.robot.path}: joint {servo.joint_name} expects a {servo.spec.model} at id "
                    f"{servo.id} but {actual} answers; fix joints.{servo.joint_name}.servo.model "
                    "or the servo's id"
                )

    def _torque_off_within(self, within_s: float) -> bool:
        """Torque off, each servo until it confirms; reconnecting while the port is gone, every
        `CLOSE_RETRY_EVERY_S`, until `within_s` has passed (at least one round). True when all
        confirmed."""
        deadline = time.monotonic() + within_s
        pending = list(self.servo_ids)
        last_reason = ""
        while True:
            if not self._connected:
                reason = self._reconnect_once() or ""
                if reason and reason != last_reason:
                    log.warning(
                        "%s: stopping, but %s; trying for %.0f s more to turn torque off",
                        self.port_name,
                        reason,
                        max(0.0, deadline - time.monotonic()),
                    )
                    last_reason = reason
            if self._connected:
                pending = [sid for sid in pending if not self._torque_off_confirmed_by(sid)]
            if not pending or time.monotonic() >= deadline:
                break
            time.sleep(CLOSE_RETRY_EVERY_S)
        self.torque_off_unconfirmed = tuple(self._joint_of[sid] for sid in pending)
        for sid in pending:
            log.warning("could not disable torque of %s (id %d); it may still hold", self._joint_of[sid], sid)
        return not pending

    def _torque_off_confirmed_by(self, servo_id: int) -> bool:
        """Torque Enable = 0 written and acknowledged, within `CLOSE_RETRIES` tries."""
        address, size = self._torque_register()
        for _ in range(CLOSE_RETRIES):
            with self._lock:
                if self._transaction(lambda: self._wire_write(servo_id, address, size, 0)) is not None:
                    return True
            if not self._connected:
                return False
        return False

    # ------------------------------------------------------------------------------ torque --
    def enable_torque(self, enabled: bool) -> None:
        """Torque on: per servo, profile written, goal set to where it is, then torque (see the
        module docstring); `read_positions()` gives where they are. Torque off: at once."""
        self._require_open()
        self._torque_wanted = enabled
        failed = []
        for sid in self.servo_ids:
            if sid in self._silent:
                failed.append(sid)
                continue
            for _ in range(1 + self.read_retries):
                with self._lock:
                    done = (
                        self._torque_on_at_present_locked(sid, reseed=False)
                        if enabled
                        else self._torque_off_locked(sid)
                    )
                if done:
                    break
            else:
                failed.append(sid)
        if failed:
            log.warning(
                "torque %s failed for %s",
                "on" if enabled else "off",
                ", ".join(f"{self._joint_of[s]} (id {s})" for s in failed),
            )

    def _torque_off_locked(self, servo_id: int) -> bool:
        address, size = self._torque_register()
        error = self._transaction(lambda: self._wire_write(servo_id, address, size, 0))
        return error is not None

    # ------------------------------------------------------------------------------ goals --
    def write_goals(self, goal_rad: np.ndarray, not_after_s: float | None = None) -> bool:
        goal = np.asarray(goal_rad, dtype=np.float64)
        if goal.shape != (len(self.servo_ids),):
            raise SafetyError(
                f"write_goals needs {len(self.servo_ids)} angles in robot joint order, got shape {goal.shape}"
            )
        ticks = self.tick_map.angles_to_ticks(
            np.where(np.isfinite(goal), goal, 0.0), self._admitted_low_rad, self._admitted_high_rad
        )
        bad = ~np.isfinite(goal)
        if bad.any():
            if self._last_goal_ticks is None:
                log.warning("write_goals: non-finite goals and no previous goal to hold; nothing sent")
                self.stats.failed_writes += 1
                return False
            ticks = np.where(bad, self._last_goal_ticks, ticks)
        if not self._connected:
            self.stats.failed_writes += 1
            return False
        if not self._lock.acquire(timeout=self.write_budget_s):
            self.stats.failed_writes += 1  # not within the budget: not sent at all
            self.stats.busy_writes += 1
            return False
        try:
            if self._pending_reseed is not None:
                # The servos are not where the caller believes: it must re-seed first.
                self.stats.refused_writes += 1
                ok = False
            else:
                ok = self._send_goal_locked(ticks, not_after_s)
                if ok:
                    self._narrow_admitted(np.clip(goal, self._admitted_low_rad, self._admitted_high_rad))
        finally:
            self._lock.release()
        self.stats.writes += 1
        if not ok:
            self.stats.failed_writes += 1
        return ok

    def _send_goal_locked(self, ticks: np.ndarray, not_after_s: float | None = None) -> bool:
        # A servo that stopped answering gets no goals until it answers again and is set up anew:
        # it may have lost power, and some servos (Feetech STS) go to a goal at full speed even
        # with torque never enabled. Holding its last goal meanwhile is the safe thing it can do.
        payload = {sid: int(t) for sid, t in zip(self.servo_ids, ticks) if sid not in self._silent}
        if not payload:
            return False  # every servo silent: nothing went out (the record must not say it did)
        port = self._port
        if port is None:
            return False
        port.send_deadline_s = not_after_s  # checked where the bytes go out
        try:
            ok = bool(self._transaction(lambda: self._wire_sync_write_goals(payload)))
        finally:
            port.send_deadline_s = None
        if ok:
            self.last_goal_sent_s = port.last_write_s
            self.last_goal_sent_end_s = port.last_write_end_s
            self._last_goal_ticks = ticks
            self.last_goal_applied = np.array([sid in payload for sid in self.servo_ids])
        elif not_after_s is not None and time.monotonic() > not_after_s:
            self.stats.stale_writes += 1
        return ok

    # -------------------------------------------------------------------------- positions --
    def read_positions(self, not_after_s: float | None = None) -> np.ndarray:
        ticks = np.full(len(self.servo_ids), np.nan)
        self.stats.reads += 1
        wait_s = self.read_wait_s if not_after_s is None else min(self.read_wait_s, not_after_s - time.monotonic())
        if not self._connected or wait_s <= 0 or not self._lock.acquire(timeout=wait_s):
            self.stats.failed_reads += 1
            return ticks
        port = self._port
        if any(self._cut_misses[sid] >= CUT_READS_BEFORE_FULL for sid in self.servo_ids if sid not in self._silent):
            not_after_s = None  # a servo unheard for several cut reads: wait for it in full
        try:
            if port is not None:
                port.read_deadline_s = not_after_s
            replies = self._read_positions_locked(not_after_s)
        finally:
            if port is not None:
                port.read_deadline_s = None
            self._lock.release()
        for index, sid in enumerate(self.servo_ids):
            reply = replies.get(sid)
            if reply is not None:
                ticks[index] = self._decode_position(reply.data)
        if np.isnan(ticks).any():
            self.stats.failed_reads += 1
        self._service_pending()
        return self.tick_map.ticks_to_angles(ticks)

    def _read_positions_locked(self, not_after_s: float | None = None) -> dict[int, Reply]:
        address, length = self._position_register()
        asking = [sid for sid in self.servo_ids if sid not in self._silent]
        replies: dict[int, Reply] = {}
        waited_in_full = False  # one attempt had its whole timeout: a servo missing from it missed
        for attempt in range(1 + self.read_retries):
            missing = [sid for sid in asking if sid not in replies]
            if not missing or not self._connected:
                break
            if not_after_s is not None and time.monotonic() >= not_after_s:
                break  # the next goal is due: no retry
            if attempt:
                self.stats.retries += 1
            got = self._transaction(lambda: self._wire_sync_read(address, length, missing)) or {}
            replies.update(got)
            waited_in_full = waited_in_full or not getattr(self._port, "timeout_cut", False)
        now_s = time.monotonic()
        for sid in asking:  # a miss in a full read leaves the count: the next reads wait in full too
            if sid in replies:
                self._cut_misses[sid] = 0
            elif not waited_in_full:
                self._cut_misses[sid] += 1
        if len(replies) < len(asking) and not waited_in_full:
            # Given up at the deadline before any servo had its reply's whole time: the rest stay
            # unread, and none of them counts as silent for it.
            self.stats.reads_cut_short += 1
            asking = [sid for sid in asking if sid in replies]
        for sid in asking:
            if sid in replies:
                self._answered_s[sid] = now_s
                self._misses[sid] = 0
                if replies[sid].error and self._alert(replies[sid].error):
                    self._note_alert(sid, replies[sid].error)
            else:
                self._misses[sid] += 1
                if self._misses[sid] >= MISSES_BEFORE_NOT_RESPONDING:
                    self._silent.add(sid)
                    self._report_silent(sid)
                    self._note_unapplied(sid, self._answered_s.get(sid, now_s))
        return replies
