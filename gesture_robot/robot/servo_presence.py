"""Which servos are there, and getting them back: silent servos and their re-probe, reboots,
torque found off after a power loss, reconnecting after a pulled cable; each servo that comes
back is set up anew (`servo_setup`) and re-seeded.
"""

from __future__ import annotations

import logging
import os
import threading
import time

from gesture_robot.errors import BusError
from gesture_robot.robot.servo_setup import ServoSetup

log = logging.getLogger(__name__)

#: After this many failed reads in a row a servo is reported as not responding and left out of
#: the sync reads (each miss would cost a timeout per cycle) until it answers a ping again.
MISSES_BEFORE_NOT_RESPONDING = 3
REPROBE_EVERY_S = 1.0
RECONNECT_BACKOFF_S = (0.05, 0.1, 0.2, 0.5, 1.0, 2.0)
#: While torque is wanted, every servo's Torque Enable is read this often (one sync read), to
#: find those that lost power (its RAM, torque included, came back at power-on values).
TORQUE_CHECK_EVERY_S = 0.1
#: With several servos silent (a power loss), all of them are probed together this often: the
#: power's return is found within this, and they are set up together.
GROUP_PROBE_EVERY_S = 0.1
#: A profile register this close after Torque Enable (bytes) is read with it in one sync read.
PROFILE_NEAR_TORQUE_BYTES = 16


class ServoPresence(ServoSetup):
    """Silent servos, reboots, power-loss checks, reconnect."""

    def _report_silent(self, servo_id: int) -> None:
        name = self._joint_of[servo_id]
        if name not in self.stats.not_responding:
            log.warning("%s (id %d) does not answer on %s; the other joints keep going", name, servo_id, self.port_name)
        self.stats.not_responding.add(name)

    # --------------------------------------------------------------------- probes and checks --
    def _service_pending(self) -> None:
        """Between cycles: reboot servos in error (if asked) and re-probe silent ones, one at a time."""
        if self._pending_reboots and self._lock.acquire(timeout=0):
            try:
                sid = self._pending_reboots.pop()
                self._reboot_locked(sid)
            finally:
                self._lock.release()
            return
        now = time.monotonic()
        if (
            self._torque_wanted
            and now - self._last_torque_check >= TORQUE_CHECK_EVERY_S
            and self._lock.acquire(timeout=0)
        ):
            self._last_torque_check = now
            try:
                self._check_torque_locked()
            finally:
                self._lock.release()
            return
        if self.group_set_up:
            if self._silent and now - self._last_probe >= GROUP_PROBE_EVERY_S and self._lock.acquire(timeout=0):
                self._last_probe = now
                try:
                    self._probe_silent_group_locked()
                finally:
                    self._lock.release()
            return
        interval_s = max(0.05, REPROBE_EVERY_S / max(1, len(self._silent)))
        if self._silent and now - self._last_probe >= interval_s and self._lock.acquire(timeout=0):
            # One ping per call (each may cost a timeout); silent servos take turns, each about once a second.
            self._last_probe = now
            try:
                candidates = sorted(self._silent)
                sid = candidates[self._probe_turn % len(candidates)]
                self._probe_turn += 1
                # It gets goals again only once it is set up anew (else it stays silent, retried).
                if self._ping_locked(sid) is not None and self._restore_torque_locked(sid):
                    self._silent.discard(sid)
                    self._misses[sid] = 0
                    self.stats.not_responding.discard(self._joint_of[sid])
                    log.info("%s (id %d) answers again", self._joint_of[sid], sid)
            finally:
                self._lock.release()

    def _reboot_locked(self, servo_id: int) -> None:
        if not self._transaction(lambda: self._wire_reboot(servo_id)):
            log.warning("reboot of %s (id %d) failed", self._joint_of[servo_id], servo_id)
            return
        deadline = time.monotonic() + 0.5
        while time.monotonic() < deadline:
            if self._ping_locked(servo_id) is not None:
                break
            time.sleep(0.01)
        self.hardware_errors.pop(servo_id, None)
        self._restore_torque_locked(servo_id)
        log.info("%s (id %d) rebooted", self._joint_of[servo_id], servo_id)

    def _restore_torque_locked(self, servo_id: int, lost_power: bool = False) -> bool:
        """After a reboot, reconnect or power loss: the servo is treated as new (torque on where
        it is, and re-seeded from there), never sent back to the last goal. False when a step of
        the set-up got no reply: the servo is then left out of the goals as a silent one until
        the re-probe sets it up again (its torque may have come on at its present position while
        the caller's plan was never re-seeded from there: the next goal would be a jump, seen as
        35x the velocity limit at a servo back from a power loss)."""
        if not self._torque_wanted:
            return True
        if self._torque_on_at_present_locked(servo_id, lost_power=lost_power):
            return True
        self._left_silent_after_set_up(servo_id)
        return False

    def _left_silent_after_set_up(self, servo_id: int) -> None:
        """A servo whose set-up got no reply: no goals until the re-probe sets it up again."""
        log.warning(
            "%s (id %d): torque not restored (no reply while setting it up); no goals until it is",
            self._joint_of[servo_id],
            servo_id,
        )
        self._silent.add(servo_id)
        self._report_silent(servo_id)

    def _check_torque_locked(self) -> None:
        """Every holding servo at once (one or two sync reads): torque found off while wanted, or
        its profile at its power-on 0, means it lost power or was reset; those are set up anew
        together (`_restore_group_locked`), all within one check of the power coming back."""
        candidates = [sid for sid in self.servo_ids if sid not in self._silent and sid not in self.hardware_errors]
        if not candidates:
            return
        if not self.group_set_up:  # no Sync Read: one servo per check, in turn
            candidates = [candidates[self._torque_check_turn % len(candidates)]]
            self._torque_check_turn += 1
        reset, off = self._found_reset_locked(candidates, remember=True)
        if reset or off:
            # Asked again: a late reply to an earlier read of the same length (a 1-byte hardware
            # error 0) passes for Torque Enable 0, and setting up a servo that holds while it moves
            # would stop it dead (its goal set to where it is). A real reset answers the same twice.
            reset, off = self._found_reset_locked(reset + off, remember=False)
        if not self._torque_wanted or not (reset or off):
            return
        now_s = time.monotonic()
        for sid in reset + off:
            self._note_unapplied(sid, self._holding_seen_s.get(sid, now_s))
        log.warning(
            "%s %s though they should hold (power loss or reset?); treating them as new: torque on where each is",
            ", ".join(f"{self._joint_of[sid]} (id {sid})" for sid in reset + off),
            "have their power-on settings" if reset else "have torque off",
        )
        self._restore_group_locked(reset + off, lost_power=True)

    def _found_reset_locked(self, ids: list[int], remember: bool) -> tuple[list[int], list[int]]:
        """(reset, off): the servos among `ids` whose profile reads its power-on 0 (our profile
        registers are RAM and never 0), and those whose Torque Enable reads 0; with `remember`,
        when each of the others was last seen holding."""
        torque, profile = self._torque_and_profile_locked(ids)
        reset = [sid for sid in ids if profile.get(sid) == 0]
        off = [sid for sid in ids if torque.get(sid) == 0 and sid not in reset]
        if remember:
            now_s = time.monotonic()
            for sid in ids:
                if torque.get(sid) == 1 and sid not in reset:
                    self._holding_seen_s[sid] = now_s
        return reset, off

    def _torque_and_profile_locked(self, ids: list[int]) -> tuple[dict[int, int], dict[int, int]]:
        """Torque Enable, and the first profile register where it lies within a few bytes after it,
        in one sync read: ({id: torque}, {id: profile value}) of the servos that answered. The
        profile tells a servo that turns torque on with its next goal (Feetech) after a reset;
        a Dynamixel X keeps torque off until it is told, so its torque alone says it was reset."""
        torque_reg = self.table["torque_enable"]
        names = self._profile_registers(self.servo_ids.index(ids[0]))
        profile_reg = self.table[names[0][0]] if names else None
        start = torque_reg.address
        near = profile_reg is not None and 0 < profile_reg.address - start <= PROFILE_NEAR_TORQUE_BYTES
        end = profile_reg.address + profile_reg.size if near and profile_reg else start + torque_reg.size
        replies = self._transaction(lambda: self._wire_sync_read(start, end - start, ids)) or {}
        torque = {sid: reply.data[0] for sid, reply in replies.items()}
        if not near or profile_reg is None:
            return torque, {}
        offset = profile_reg.address - start
        return torque, {
            sid: self._from_bytes(reply.data[offset : offset + profile_reg.size]) for sid, reply in replies.items()
        }

    def _note_unapplied(self, servo_id: int, since_s: float) -> None:
        """Goals sent to `servo_id` at or after `since_s` were never applied (`take_unapplied`)."""
        self._unapplied.append((self.servo_ids.index(servo_id), since_s))

    def take_unapplied(self) -> list[tuple[int, float]]:
        taken, self._unapplied = self._unapplied, []
        return taken

    def _restore_group_locked(self, servo_ids: list[int], lost_power: bool = False) -> set[int]:
        """`_restore_torque_locked` for many servos in one set-up (`_set_up_group_locked`); the
        ids set up (all of them when torque is not wanted)."""
        if not self._torque_wanted:
            return set(servo_ids)
        done = set(self._set_up_group_locked(servo_ids, lost_power=lost_power))
        for sid in servo_ids:
            if sid not in done:
                self._left_silent_after_set_up(sid)
        return done

    def _probe_silent_group_locked(self) -> None:
        """Every silent servo in one sync read of Torque Enable (one timeout for all of them); those
        that answer are set up together and get goals again."""
        answering = list(self._sync_read_locked("torque_enable", sorted(self._silent)))
        if not answering:
            return
        for sid in self._restore_group_locked(answering):
            self._silent.discard(sid)
            self._misses[sid] = 0
            self.stats.not_responding.discard(self._joint_of[sid])
        log.info("%s answer again", ", ".join(f"{self._joint_of[sid]} (id {sid})" for sid in answering))

    def _lost_connection(self, exc: BaseException) -> None:
        if self._connected:
            log.error("%s: serial port lost (%s); holding every joint and reconnecting", self.port_name, exc)
        self._connected = False
        self._close_port_locked()
        if (
            self.reconnect
            and not self._stop.is_set()
            and (self._reconnect_thread is None or not self._reconnect_thread.is_alive())
        ):
            self._reconnect_thread = threading.Thread(target=self._reconnect_loop, name="bus-reconnect", daemon=True)
            self._reconnect_thread.start()

    def _reconnect_loop(self) -> None:
        attempt = 0
        last_reason = ""
        while not self._stop.is_set():
            delay = RECONNECT_BACKOFF_S[min(attempt, len(RECONNECT_BACKOFF_S) - 1)]
            if self._stop.wait(delay):
                return
            attempt += 1
            reason = self._reconnect_once()
            if reason is None:
                break
            if reason != last_reason:  # each new reason once, not every try
                log.warning("%s: reconnect try %d failed: %s; retrying", self.port_name, attempt, reason)
                last_reason = reason
        else:
            return
        log.info("%s: reconnected after %d tries", self.port_name, attempt)

    def _reconnect_once(self) -> str | None:
        """One reconnect try: None when the bus is back, else why not (for the log)."""
        if not os.path.exists(self.port_name):
            return "the device is gone (cable unplugged?)"
        with self._lock:
            try:
                self._open_port_locked()
            except BusError as exc:
                return str(exc).removeprefix(f"{self.port_name}: ")
            answering = [sid for sid in self.servo_ids if self._ping_locked(sid) is not None]
            if not answering or self._port is None:
                self._close_port_locked()
                return "the port opens but no servo answers (power off?)"
            # Each servo is treated as new (torque on where it is, re-seeded) before any goal goes.
            self._silent |= set(self.servo_ids) - set(answering)
            self._restore_group_locked(answering)
            self._connected = True
            self.stats.reconnects += 1
        log.info("%s: %d servos back, torque on where each one is", self.port_name, len(answering))
        return None
