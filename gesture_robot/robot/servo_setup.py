"""Setting servos up so that nothing jumps: the servo's own profile first (written and read
back), its goal at where it stands, then torque; one servo at a time or a whole group at once
with sync writes and reads (`_set_up_group_locked`: after a power loss every servo is back under
torque within one set-up, not one after another); a servo standing outside its limits gets them
widened to reach it (`_admit_position_locked`); `take_reseed()` hands the caller where they are.

No jump on (re)connect: torque goes on only after the servo's profile is written and its goal
set to where it is; a servo that comes back (reconnect, silent servo answering again, reboot,
torque found off after a power loss) is treated as new that way, and until the caller takes the
re-seed every goal is refused, so nothing planned from before reaches a servo.

The servos' own motion profile (Profile Velocity / Acceleration on Dynamixel X, Goal Speed /
Acceleration on Feetech STS, Moving Speed on Dynamixel 1.0) is set from the joint limits
(`profile_limits`), so a step that slipped through anyway is executed at about the joint's
limits by the servo itself.
"""

from __future__ import annotations

import logging

import numpy as np

from gesture_robot.robot.sdk_packets import Reply
from gesture_robot.robot.sdk_wire import SdkWire

log = logging.getLogger(__name__)

#: The servo's own profile runs at this multiple of the joint's velocity and acceleration limits:
#: above them, so it never slows a command the limiter allowed, close enough that a step that
#: slipped through moves at about the joint's limits.
PROFILE_HEADROOM = 1.1
#: A servo found outside its limits gets its position limits widened this far past where it
#: stands (ticks): the goal's rounding to a tick and encoder noise while it is set up.
ADMIT_MARGIN_TICKS = 2
#: Two reads of a servo's present position at set-up must agree within this (rad), or the servo
#: is not set up this time (it stays off; presence tries it again). A status packet names its
#: servo but not its register, so a reply that came late to the read before it (the profile's
#: read-back) was taken for the position: Profile Acceleration 118 of an XL330 hand read as
#: position 118 while it stood at 2244, its goal set there, its limits widened to reach it, torque
#: on: a jump of half a turn (a busy machine with line noise, tests/test_stale_reply.py). Two reads
#: a few ms apart of a servo with torque off, sagging at a few rad/s, differ by far less.
PRESENT_AGREE_RAD = 0.05


class ServoSetup(SdkWire):
    """Torque on where each servo stands, after its profile; re-seeds for the caller."""

    #: Whether the bus sets up many servos in one sync write / read per step (False where the
    #: protocol has no Sync Read: each read would be a round trip per servo anyway).
    group_set_up = True

    def _torque_on_at_present_locked(self, servo_id: int, reseed: bool = True, lost_power: bool = False) -> bool:
        """Profile from the joint limits (written and read back), goal = present position, then
        torque on; with `reseed`
        (the caller did not ask for it: a servo came back) the present position becomes a
        pending re-seed. False (torque left as it is) when a step failed."""
        index = self.servo_ids.index(servo_id)
        for name, value in self._profile_registers(index):
            reg = self.table[name]
            if self._transaction(lambda: self._wire_write(servo_id, reg.address, reg.size, value)) is None:
                return False
            # Read back: torque goes on only once the servo's own profile is known to bound its motion.
            if not self._reads_back_locked(servo_id, reg.address, reg.size, value):
                return False
        agreed = self._present_agreed_locked([servo_id])
        if servo_id not in agreed:
            return False
        present = agreed[servo_id]
        torque_address, torque_size = self._torque_register()
        torque = self._transaction(lambda: self._wire_read(servo_id, torque_address, torque_size))
        if torque is not None and torque.data[0] == 1 and not lost_power:
            # Still holding (it was silent, or the cable was pulled): it got no goals meanwhile
            # and stands at its last one; the caller re-plans from where it is.
            if reseed:
                self._note_reseed(index, present)
            return True
        if not self._admit_position_locked(servo_id, index, present):
            return False
        goal = self.table["goal_position"]
        if (
            self._transaction(
                lambda: self._wire_write(servo_id, goal.address, goal.size, self._encode_position(present))
            )
            is None
        ):
            return False
        error = self._transaction(lambda: self._wire_write(servo_id, torque_address, torque_size, 1))
        if error is None:
            return False
        if error and self._alert(error):
            self._note_alert(servo_id, error)
        if reseed:
            self._note_reseed(index, present)
        elif self._last_goal_ticks is not None:
            self._last_goal_ticks[index] = present
        return True

    def _present_agreed_locked(self, ids: list[int]) -> dict[int, int]:
        """Present position (ticks) of those `ids` whose two reads in a row agree within
        `PRESENT_AGREE_RAD`: a late reply to another read, taken for the first, is not the second."""
        first = self._present_ticks_locked(ids)
        second = self._present_ticks_locked([sid for sid in ids if sid in first])
        agreed: dict[int, int] = {}
        for sid, ticks in second.items():
            index = self.servo_ids.index(sid)
            if abs(self._angle_of(index, ticks) - self._angle_of(index, first[sid])) <= PRESENT_AGREE_RAD:
                agreed[sid] = ticks
            else:
                log.warning(
                    "%s (id %d): two reads of its position disagree (%d, then %d ticks); not set up this time",
                    self._joint_of[sid],
                    sid,
                    first[sid],
                    ticks,
                )
        return agreed

    def _present_ticks_locked(self, ids: list[int]) -> dict[int, int]:
        """One read of `ids`' present position: a sync read where the bus sets up groups."""
        if self.group_set_up and len(ids) > 1:
            replies = self._sync_read_locked("present_position", ids)
            return {sid: self._decode_position(reply.data) for sid, reply in replies.items()}
        address, length = self._position_register()
        present: dict[int, int] = {}
        for sid in ids:
            reply = self._transaction(lambda: self._wire_read(sid, address, length))
            if reply is not None:
                present[sid] = self._decode_position(reply.data)
        return present

    def _angle_of(self, index: int, ticks: int) -> float:
        """Joint `index`'s angle (rad) at `ticks`."""
        every = np.full(len(self.servo_ids), np.nan)
        every[index] = ticks
        return float(self.tick_map.ticks_to_angles(every)[index])

    def _reads_back_locked(self, servo_id: int, address: int, size: int, value: int) -> bool:
        """The register holds `value` (a read that got no reply is tried again, `read_retries`)."""
        for _ in range(1 + self.read_retries):
            back = self._transaction(lambda: self._wire_read(servo_id, address, size))
            if back is not None:
                return self._from_bytes(back.data) == value
        return False

    def _set_up_group_locked(self, servo_ids: list[int], lost_power: bool = False) -> list[int]:
        """`_torque_on_at_present_locked` for many servos at once, a step for all of them in one
        sync write or read: the profile written and read back, present position and torque read,
        the goal set to the present position and read back, torque on and read back. A servo
        leaves the group at the step it fails (its torque stays off). Returns the ids now
        holding, each re-seeded. Buses without Sync Read (Dynamixel 1.0) go servo by servo."""
        if not self.group_set_up or len(servo_ids) < 2:
            return [sid for sid in servo_ids if self._torque_on_at_present_locked(sid, lost_power=lost_power)]
        index = {sid: self.servo_ids.index(sid) for sid in servo_ids}
        ids = list(servo_ids)
        for name, _ in self._profile_registers(index[ids[0]]):
            values = {sid: dict(self._profile_registers(index[sid]))[name] for sid in ids}
            ids = self._write_and_read_back_locked(name, values)
        present = self._present_agreed_locked(ids)
        torque = {sid: reply.data[0] for sid, reply in self._sync_read_locked("torque_enable", ids).items()}
        ids = [sid for sid in ids if sid in present and sid in torque]
        holding = [sid for sid in ids if torque[sid] == 1 and not lost_power]
        fresh = [
            sid for sid in ids if sid not in holding and self._admit_position_locked(sid, index[sid], present[sid])
        ]
        fresh = self._write_and_read_back_locked(
            "goal_position", {sid: self._encode_position(present[sid]) for sid in fresh}
        )
        fresh = self._write_and_read_back_locked("torque_enable", dict.fromkeys(fresh, 1))
        for sid in holding + fresh:
            self._note_reseed(index[sid], present[sid])
        return holding + fresh

    def _write_and_read_back_locked(self, name: str, values: dict[int, int]) -> list[int]:
        """One sync write of register `name` (servo id -> value), then one sync read: the ids that
        hold the value now."""
        if not values:
            return []
        reg = self.table[name]
        writer = self.sdk.GroupSyncWrite(self._port, self._handler, reg.address, reg.size)
        parts = [(sid, self._to_bytes(value, reg.size)) for sid, value in values.items()]
        if not self._transaction(lambda: self._sync_write(writer, parts)):
            return []
        mask = (1 << (8 * reg.size)) - 1
        back = self._sync_read_locked(name, list(values))
        return [
            sid for sid, value in values.items() if sid in back and self._from_bytes(back[sid].data) == value & mask
        ]

    def _sync_read_locked(self, name: str, ids: list[int]) -> dict[int, Reply]:
        """The replies of `ids` to one sync read of register `name` (missing: no valid reply)."""
        if not ids:
            return {}
        reg = self.table[name]
        return self._transaction(lambda: self._wire_sync_read(reg.address, reg.size, ids)) or {}

    def _admit_position_locked(self, servo_id: int, index: int, present_ticks: int) -> bool:
        """Torque off, before torque on: a servo found outside its joint limits (it sagged there
        without power, or was started there) gets Min/Max Position Limit widened to reach where
        it is, and the bus admits goals out to there, so the caller's planned move brings it in
        (a servo refuses, or clamps to its limit, any goal past its limits: the first goal would
        be a jump to the limit). Inside its limits, the joint limits are written back. The host
        side narrows again with the goals (`_narrow_admitted`). False when a write got no reply."""
        joint_low, joint_high = (int(t[index]) for t in self.tick_map.joint_limits_ticks())
        margin = ADMIT_MARGIN_TICKS
        wanted = (joint_low, joint_high)
        if not joint_low - margin <= present_ticks <= joint_high + margin:  # a tick or two: rounding
            wanted = (
                max(int(self.tick_map.min_ticks[index]), min(joint_low, present_ticks - margin)),
                min(int(self.tick_map.max_ticks[index]), max(joint_high, present_ticks + margin)),
            )
        if wanted != self._servo_limits_ticks.get(servo_id):
            if not self._write_position_limits_locked(servo_id, *wanted):
                return False
            self._servo_limits_ticks[servo_id] = wanted
            if wanted != (joint_low, joint_high):
                log.warning(
                    "%s (id %d) stands outside its limits; its position limits are widened to reach it "
                    "until it is moved inside",
                    self._joint_of[servo_id],
                    servo_id,
                )
        angle = self._angle_of(index, present_ticks)
        self._admitted_low_rad[index] = min(float(self.robot.pos_min[index]), angle)
        self._admitted_high_rad[index] = max(float(self.robot.pos_max[index]), angle)
        return True

    def _write_position_limits_locked(self, servo_id: int, low_ticks: int, high_ticks: int) -> bool:
        """Min/Max Position Limit (EEPROM; torque is off); Feetech wraps it in its Lock register."""
        for name, value in (("min_position_limit", low_ticks), ("max_position_limit", high_ticks)):
            reg = self.table[name]
            if self._transaction(lambda: self._wire_write(servo_id, reg.address, reg.size, value)) is None:
                return False
        return True

    def _restore_position_limits(self) -> None:
        """At close, torque off: servos whose limits were widened (`_admit_position_locked`) get the
        joint limits back, so the servo's own backstop is the robot file's again."""
        low, high = self.tick_map.joint_limits_ticks()
        for index, sid in enumerate(self.servo_ids):
            joint = (int(low[index]), int(high[index]))
            if self._servo_limits_ticks.get(sid) != joint:
                with self._lock:
                    if self._write_position_limits_locked(sid, *joint):
                        self._servo_limits_ticks[sid] = joint

    def _narrow_admitted(self, goal_rad: np.ndarray) -> None:
        """After goals went out: a joint's admitted range shrinks to its limits plus the way in
        from its newest goal, so nothing sent later is further outside than the goal before."""
        finite = np.isfinite(goal_rad)
        self._admitted_low_rad = np.where(finite, np.minimum(self.robot.pos_min, goal_rad), self._admitted_low_rad)
        self._admitted_high_rad = np.where(finite, np.maximum(self.robot.pos_max, goal_rad), self._admitted_high_rad)

    def _note_reseed(self, index: int, present_ticks: int) -> None:
        angle = self._angle_of(index, present_ticks)
        if self._pending_reseed is None:
            self._pending_reseed = np.full(len(self.servo_ids), np.nan)
        self._pending_reseed[index] = angle
        if self._last_goal_ticks is not None:
            self._last_goal_ticks[index] = present_ticks
        self.stats.reseeds += 1

    def take_reseed(self) -> np.ndarray | None:
        with self._lock:
            seed, self._pending_reseed = self._pending_reseed, None
        return seed

    def profile_limits(self, index: int) -> tuple[float, float]:
        """(velocity rad/s, acceleration rad/s^2) for joint `index`'s servo profile."""
        return (
            float(self.robot.vel_max[index]) * PROFILE_HEADROOM,
            float(self.robot.acc_max[index]) * PROFILE_HEADROOM,
        )

    def _profile_registers(self, index: int) -> list[tuple[str, int]]:
        """(register, value) pairs setting joint `index`'s servo profile (vendor units)."""
        return []
