"""`DynamixelBus`: X-series servos on protocol 2.0 through dynamixel-sdk.

Goals go out in one GroupSyncWrite of Goal Position(116). Positions come back by Fast Sync Read
(one status packet for all servos, instruction 0x8A) when every servo supports it and all of them
answer, otherwise by a Sync Read whose status packets are collected one by one, so one silent
servo costs its own entry and not the others'. Packet timeouts are ours (`serial_port`), not
the SDK's 34 ms. At open the bus checks each servo's model, puts it in position mode and writes
the robot file's joint limits into Min/Max Position Limit, so the servo itself refuses any goal
past a joint limit.
"""

from __future__ import annotations

import logging

import dynamixel_sdk as sdk

from gesture_robot.description import RobotDescription
from gesture_robot.errors import BusError
from gesture_robot.robot import control_tables as ct
from gesture_robot.robot.bus import ServoHealth
from gesture_robot.robot.sdk_bus import SdkServoBus
from gesture_robot.robot.sdk_packets import PROTOCOL_2_STATUS, Reply
from gesture_robot.robot.serial_port import TimedPortMixin

log = logging.getLogger(__name__)


class DynamixelPort(TimedPortMixin, sdk.PortHandler):
    """dynamixel_sdk.PortHandler with our timing (protocol 1.0 and 2.0 share it)."""


class DynamixelBus(SdkServoBus):
    """Protocol 2.0 X-series bus (XL330, XC330, XL430, XM430). See `SdkServoBus` for the options."""

    protocol = "dynamixel"
    table = ct.DYNAMIXEL_X_TABLE
    error_bits = ct.DYNAMIXEL_HARDWARE_ERRORS
    sdk = sdk  # the module: result codes and GroupSyncWrite for the shared wire calls
    port_class = DynamixelPort
    status_layout = PROTOCOL_2_STATUS

    def __init__(self, robot: RobotDescription, port: str, *, fast_sync_read: bool = True, **options: object):
        if robot.bus.protocol == "dynamixel" and robot.bus.protocol_version != 2.0:
            raise BusError(
                f"{robot.path}: bus.protocol_version {robot.bus.protocol_version:g} is not protocol 2.0; "
                "open the bus with gesture_robot.robot.registry.open_bus, which picks the class "
                "for the robot file's protocol version"
            )
        super().__init__(robot, port, **options)
        servos = robot.servos()
        unknown = [s.spec.model for s in servos if s.spec.model not in ct.DYNAMIXEL_MODEL_INFO]
        if unknown:
            raise BusError(
                f"{robot.path}: DynamixelBus has no control table for {', '.join(sorted(set(unknown)))}; "
                f"use one of {', '.join(ct.DYNAMIXEL_MODEL_INFO)}"
            )
        self.info = {s.id: ct.DYNAMIXEL_MODEL_INFO[s.spec.model] for s in servos}
        self.use_fast_sync_read = fast_sync_read and all(i.fast_sync_read for i in self.info.values())
        self._handler = sdk.Protocol2PacketHandler()

    # ---------------------------------------------------------------------------- wire --
    def _rx_packet(self) -> tuple[list[int], int]:
        return self._handler.rxPacket(self._port, False)  # False: a plain (not Fast Sync Read) packet

    def _wire_ping(self, servo_id: int) -> int | None:
        packet = [0] * 10
        packet[4], packet[5], packet[6], packet[7] = servo_id, 3, 0, sdk.INST_PING
        if self._handler.txPacket(self._port, packet) != sdk.COMM_SUCCESS:
            return None
        self._wire_port.setPacketTimeout(14)
        reply = self._receive(servo_id, 3)  # model number (2) + firmware version (1)
        return reply.data[0] | (reply.data[1] << 8) if reply is not None else None

    def _wire_sync_read(self, address: int, length: int, ids: list[int]) -> dict[int, Reply]:
        if self.use_fast_sync_read and len(ids) > 1 and not self._silent:
            replies = self._fast_sync_read(address, length, ids)
            if len(replies) == len(ids):
                return replies
            self.stats.retries += 1  # one block bad: ask again the slow way to see who
        return self._sync_read(address, length, ids)

    def _sync_read(self, address: int, length: int, ids: list[int]) -> dict[int, Reply]:
        """Sync Read, then collect status packets until all ids answered or the timeout passes."""
        if self._handler.syncReadTx(self._port, address, length, ids, len(ids), False) != sdk.COMM_SUCCESS:
            return {}
        return self._collect_sync_read(length, ids)

    def _fast_sync_read(self, address: int, length: int, ids: list[int]) -> dict[int, Reply]:
        """Fast Sync Read: one packet, blocks ERR ID DATA CRC per servo (only the last CRC is checked)."""
        port, handler = self._port, self._handler
        if handler.syncReadTx(port, address, length, ids, len(ids), True) != sdk.COMM_SUCCESS:
            return {}
        block = length + 4
        raw, result, _ = handler.fastSyncReadRx(port, sdk.BROADCAST_ID, block * len(ids))
        if result != sdk.COMM_SUCCESS or len(raw) != block * len(ids):
            self._wire_port.replies_incomplete()
            return {}
        replies: dict[int, Reply] = {}
        for index, expected in enumerate(ids):
            start = index * block
            if raw[start + 1] != expected:
                return {}
            replies[expected] = Reply(bytes(raw[start + 2 : start + 2 + length]), raw[start])
        return replies

    def _wire_reboot(self, servo_id: int) -> bool:
        result, _ = self._handler.reboot(self._port, servo_id)
        if result != sdk.COMM_SUCCESS:
            self._wire_port.replies_incomplete()
            return False
        return True

    # ---------------------------------------------------------------------- table facts --
    def _decode_position(self, data: bytes) -> int:
        return int.from_bytes(data, "little", signed=True)

    def _alert(self, error: int) -> bool:
        return bool(error & ct.DYNAMIXEL_ALERT_BIT)

    def _hardware_error_of(self, servo_id: int, status_error: int) -> int | None:
        reg = self.table["hardware_error_status"]
        reply = self._wire_read(servo_id, reg.address, reg.size)
        return reply.data[0] if reply is not None else None

    def _configure(self) -> None:
        """Torque off, position mode, joint limits as position limits, the profile from the joint's
        velocity and acceleration limits (`SdkServoBus.profile_limits`)."""
        low, high = self.tick_map.joint_limits_ticks()
        for index, servo_id in enumerate(self.servo_ids):
            if servo_id in self._silent:
                continue
            for name, value in (
                ("torque_enable", 0),
                ("operating_mode", ct.DYNAMIXEL_POSITION_MODE),
                ("min_position_limit", int(low[index])),
                ("max_position_limit", int(high[index])),
                *self._profile_registers(index),
            ):
                self._ensure(servo_id, name, value)

    def _profile_registers(self, index: int) -> list[tuple[str, int]]:
        return list(ct.dynamixel_x_profile(*self.profile_limits(index)).items())

    def _ensure(self, servo_id: int, name: str, value: int) -> None:
        """Write a register only when it differs (EEPROM has a limited number of writes)."""
        reg = self.table[name]
        error: int | None = None
        for _ in range(1 + self.read_retries):
            with self._lock:
                current = self._transaction(lambda: self._wire_read(servo_id, reg.address, reg.size))
                if current is not None and int.from_bytes(current.data, "little", signed=True) == value:
                    return
                error = self._transaction(lambda: self._wire_write(servo_id, reg.address, reg.size, value))
            if error is not None and not error & 0x7F:
                return
        log.warning(
            "could not set %s of id %d to %d (%s)",
            name,
            servo_id,
            value,
            "no reply" if error is None else ct.DYNAMIXEL_STATUS_ERRORS.get(error & 0x7F, error),
        )

    def _read_health_of(self, servo_id: int) -> ServoHealth:
        name = self._joint_of[servo_id]
        current, voltage, temperature = (
            self.table["present_current"],
            self.table["present_input_voltage"],
            self.table["present_temperature"],
        )
        span = temperature.address + temperature.size - current.address
        reply = self._wire_read(servo_id, current.address, span)
        hardware = self._hardware_error_of(servo_id, 0)
        if reply is None:
            return ServoHealth(name, responding=False)
        data = reply.data
        info = self.info[servo_id]

        def field(reg: ct.Register) -> int:
            offset = reg.address - current.address
            return int.from_bytes(data[offset : offset + reg.size], "little", signed=reg is current)

        bits = hardware or 0
        return ServoHealth(
            joint_name=name,
            temperature_c=float(field(temperature)),
            voltage_v=field(voltage) / 10.0,
            load_fraction=max(-1.0, min(1.0, field(current) * info.current_unit_ma / info.rated_current_ma)),
            hardware_error=bits,
            errors=self._error_words(bits),
        )
