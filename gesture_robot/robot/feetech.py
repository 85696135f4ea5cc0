"""`FeetechBus`: STS (STS3215) and SCS (SCS0009) servos through feetech-servo-sdk (`scservo_sdk`).

The SDK keeps the byte order in a module global (`scservo_sdk.scservo_def.SCS_END`, set by
`PacketHandler(end)`): 0 for STS (little-endian), 1 for SCS (big-endian). Two buses with
different families in one process would silently corrupt each other's packets, so this module
keeps a process-wide claim and refuses the second family with a clear message. The SDK's
GroupSyncRead keeps old data after a failed read; here every sync-read reply is collected fresh
per transaction and a servo without a valid reply gets NaN, never a stale value.
"""

from __future__ import annotations

import logging
import threading

import scservo_sdk as sdk

from gesture_robot.description import RobotDescription
from gesture_robot.errors import BusError
from gesture_robot.robot import control_tables as ct
from gesture_robot.robot.protocol1_layout import Protocol1LayoutBus
from gesture_robot.robot.sdk_packets import Reply
from gesture_robot.robot.serial_port import TimedPortMixin

log = logging.getLogger(__name__)


class FeetechPort(TimedPortMixin, sdk.PortHandler):
    """scservo_sdk.PortHandler with our timing."""


_FAMILY = {0: "STS (little-endian)", 1: "SCS (big-endian)"}

_claim_lock = threading.Lock()
_claimed_end: int | None = None
_claims = 0


def _claim_byte_order(end: int) -> None:
    global _claimed_end, _claims
    with _claim_lock:
        if _claimed_end is not None and _claimed_end != end:
            raise BusError(
                f"a Feetech {_FAMILY[_claimed_end]} bus is already open in this process and the Feetech "
                f"SDK keeps one byte order per process, so a {_FAMILY[end]} bus cannot be opened too; "
                "run the other servos from a second gesture-robot process"
            )
        _claimed_end = end
        _claims += 1
        sdk.PacketHandler(end)  # sets the SDK's global byte order


def _release_byte_order() -> None:
    global _claimed_end, _claims
    with _claim_lock:
        _claims = max(0, _claims - 1)
        if _claims == 0:
            _claimed_end = None


class FeetechBus(Protocol1LayoutBus):
    """STS or SCS bus (one family per robot file and per process). See `SdkServoBus` for options."""

    protocol = "feetech"
    error_bits = ct.FEETECH_STATUS_ERRORS
    sdk = sdk  # the module: result codes and GroupSyncWrite for the shared wire calls
    port_class = FeetechPort
    load_sign_bit = ct.FEETECH_LOAD_SIGN_BIT
    load_full_scale = ct.FEETECH_LOAD_FULL_SCALE

    def __init__(self, robot: RobotDescription, port: str, **options: object):
        super().__init__(robot, port, **options)
        ends = {int(s.model.protocol_version) for s in robot.servos()}
        if len(ends) != 1:
            raise BusError(
                f"{robot.path}: the robot file mixes STS and SCS servos on one bus; the Feetech SDK "
                "handles one byte order per process; put them on separate buses and processes"
            )
        self.end = ends.pop()
        self.table = ct.feetech_table(self.end)
        self.byte_order = "little" if self.end == 0 else "big"
        self._handler = sdk.protocol_packet_handler()
        self._claimed = False
        #: Each servo's Goal Speed / Acceleration values (`_profile_registers`), sent with every goal.
        self._sts_profiles = {
            servo_id: dict(self._profile_registers(index)) for index, servo_id in enumerate(self.servo_ids)
        }

    def open(self) -> None:
        if not self._claimed:
            _claim_byte_order(self.end)
            self._claimed = True
        try:
            super().open()
        except BaseException:
            self._unclaim()
            raise

    def close(self) -> None:
        try:
            super().close()
        finally:
            self._unclaim()

    def _unclaim(self) -> None:
        if self._claimed:
            _release_byte_order()
            self._claimed = False

    # ---------------------------------------------------------------------------- wire --
    def _goal_block(self) -> tuple[int, int]:
        """`ct.feetech_goal_block`: on STS every goal carries the servo's profile (ACC, position,
        time 0, speed, as SMS_STS::SyncWritePosEx), so a servo whose RAM went back to its power-on
        0 = unlimited in a dip too short to notice still moves to the goal at the joint's limits."""
        return ct.feetech_goal_block(self.end)

    def _goal_bytes(self, servo_id: int, ticks: int) -> list[int]:
        """One servo's part of the goal sync write (see `_goal_block`)."""
        position = self._to_bytes(
            ct.to_sign_magnitude(int(ticks), ct.FEETECH_POSITION_SIGN_BIT), self.table["goal_position"].size
        )
        if self.end != 0:
            return position
        profile = self._sts_profiles[servo_id]
        return (
            [profile["acceleration"]]
            + position
            + self._to_bytes(0, self.table["goal_time"].size)
            + self._to_bytes(profile["goal_speed"], self.table["goal_speed"].size)
        )

    def _wire_sync_read(self, address: int, length: int, ids: list[int]) -> dict[int, Reply]:
        if self._handler.syncReadTx(self._port, address, length, ids, len(ids)) != sdk.COMM_SUCCESS:
            return {}
        return self._collect_sync_read(length, ids)

    # ---------------------------------------------------------------------- table facts --
    def _decode_position(self, data: bytes) -> int:
        return ct.from_sign_magnitude(self._from_bytes(data), ct.FEETECH_POSITION_SIGN_BIT)

    def _alert(self, error: int) -> bool:
        return error != 0

    def _hardware_error_of(self, servo_id: int, status_error: int) -> int:
        return status_error  # Feetech reports the fault bits in every status packet

    def _configure(self) -> None:
        """Torque off; speed (and on STS acceleration) profile from the joint's limits
        (`SdkServoBus.profile_limits`); the robot file's joint limits as the servo's angle
        limits, so it refuses any goal past them."""
        low, high = self.tick_map.joint_limits_ticks()
        for index, servo_id in enumerate(self.servo_ids):
            if servo_id in self._silent:
                continue
            for name, value in [("torque_enable", 0), *self._profile_registers(index)]:
                self._set(servo_id, name, value)
            self._ensure_limits(servo_id, int(low[index]), int(high[index]))

    def _profile_registers(self, index: int) -> list[tuple[str, int]]:
        servo = self.robot.servos()[index]
        return list(ct.feetech_profile(*self.profile_limits(index), servo.ticks_per_rev, self.end == 0).items())

    def _encode_position(self, ticks: int) -> int:
        return ct.to_sign_magnitude(int(ticks), ct.FEETECH_POSITION_SIGN_BIT)

    def _write_position_limits_locked(self, servo_id: int, low_ticks: int, high_ticks: int) -> bool:
        """Min/Max Angle Limit between Lock 0 and Lock 1 (EEPROM)."""
        lock = self.table["lock"]
        if self._transaction(lambda: self._wire_write(servo_id, lock.address, lock.size, 0)) is None:
            return False
        written = super()._write_position_limits_locked(servo_id, low_ticks, high_ticks)
        relocked = self._transaction(lambda: self._wire_write(servo_id, lock.address, lock.size, 1)) is not None
        return written and relocked

    def _set(self, servo_id: int, name: str, value: int) -> bool:
        reg = self.table[name]
        for _ in range(1 + self.read_retries):
            with self._lock:
                error = self._transaction(lambda: self._wire_write(servo_id, reg.address, reg.size, value))
            if error is not None:
                return True
        log.warning("could not set %s of id %d to %d (no reply)", name, servo_id, value)
        return False

    def _ensure_limits(self, servo_id: int, low_ticks: int, high_ticks: int) -> None:
        """Min/Max Angle Limit (EEPROM): written only when different, between Lock 0 and Lock 1."""
        low_reg, high_reg = self.table["min_position_limit"], self.table["max_position_limit"]
        span = high_reg.address + high_reg.size - low_reg.address
        with self._lock:
            current = self._transaction(lambda: self._wire_read(servo_id, low_reg.address, span))
        present = None if current is None else (self._from_bytes(current.data[:2]), self._from_bytes(current.data[2:]))
        if present == (low_ticks, high_ticks):
            return
        if self._set(servo_id, "lock", 0):
            self._set(servo_id, "min_position_limit", low_ticks)
            self._set(servo_id, "max_position_limit", high_ticks)
        self._set(servo_id, "lock", 1)
