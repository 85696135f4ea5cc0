"""The packets every SDK-driven servo bus exchanges: one servo's reads and writes, the per-cycle
goal sync write, the collection of a sync read's status packets, and the vendor calls that
differ (ping, sync read, reboot, position bytes).

Both vendor SDKs share one design (Feetech's SDK is a fork of ROBOTIS's): the same PortHandler,
packet handler and GroupSyncWrite calls, so the calls that only differ by the SDK, the status
packet layout and the byte order are written once here. Apart from `sdk_wire` (the bus state,
one transaction at a time, the port) because this layer only speaks: it never decides what a
missing reply or a lost port means.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Iterable
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Literal

from gesture_robot.robot import control_tables as ct
from gesture_robot.robot.bus import ServoBus
from gesture_robot.robot.serial_port import TimedPortMixin


@dataclass
class Reply:
    """One servo's answer to a read: the bytes and the status packet's error field."""

    data: bytes
    error: int


@dataclass(frozen=True)
class StatusLayout:
    """Where a status packet, as the SDK's rxPacket returns it (a list of ints), keeps its fields."""

    min_bytes: int  # a status packet without data
    id_index: int
    length_index: int  # the length field, little-endian, `length_bytes` long
    length_bytes: int
    length_overhead: int  # what the length field counts besides the data
    error_index: int  # the data follow the error byte

    def reply(self, packet: list[int], length: int) -> tuple[int, Reply] | None:
        """(servo id, reply) when the packet carries exactly `length` data bytes, else None: a late
        reply to an earlier read of another length must not pass for this read's data."""
        counted = sum(packet[self.length_index + i] << (8 * i) for i in range(self.length_bytes))
        start = self.error_index + 1
        data = bytes(packet[start : start + length])
        if counted - self.length_overhead != length or len(data) != length:
            return None
        return packet[self.id_index], Reply(data, packet[self.error_index])


#: Protocol 2.0: FF FF FD 00 | ID | LEN_L LEN_H | INST(0x55) | ERR | DATA... | CRC_L CRC_H.
PROTOCOL_2_STATUS = StatusLayout(
    min_bytes=11, id_index=4, length_index=5, length_bytes=2, length_overhead=4, error_index=8
)
#: Protocol 1.0, which Feetech kept: FF FF | ID | LEN | ERR | DATA... | CHECKSUM.
PROTOCOL_1_STATUS = StatusLayout(
    min_bytes=6, id_index=2, length_index=3, length_bytes=1, length_overhead=2, error_index=4
)


class SdkPackets(ServoBus):
    """Packets through a vendor SDK, in ticks and servo ids; `sdk_wire.SdkWire` builds on it."""

    protocol = ""  # "dynamixel" / "feetech"
    #: The control table the servos of this bus share (register addresses and sizes).
    table: dict[str, ct.Register]
    #: Hardware error bit -> words, for the bits `_hardware_error_of` returns.
    error_bits: dict[int, str]
    #: The vendor SDK module (its result codes and GroupSyncWrite) and our PortHandler for it.
    sdk: ModuleType
    port_class: type[TimedPortMixin]
    status_layout: StatusLayout
    #: Byte order of multi-byte registers.
    byte_order: Literal["little", "big"] = "little"
    port_name: str  # the serial device (set by `SdkWire`)
    #: The SDK's packet handler (set by the vendor bus) and the port, while it is open.
    _handler: Any
    _port: TimedPortMixin | None
    _goal_writer: Any  # the SDK's GroupSyncWrite of Goal Position, made with the port

    @property
    def _wire_port(self) -> TimedPortMixin:
        """The open port, for every wire call (ours and a vendor's): they run inside
        `SdkWire._transaction`, which returns before calling them when the port is closed."""
        if self._port is None:
            raise RuntimeError("a wire call outside _transaction: the port is closed")
        return self._port

    def _make_port(self) -> TimedPortMixin:
        """A PortHandler (ours) for `self.port_name`, and the goal writer on it."""
        port = self.port_class(self.port_name)
        address, size = self._goal_block()
        self._goal_writer = self.sdk.GroupSyncWrite(port, self._handler, address, size)
        return port

    def _goal_block(self) -> tuple[int, int]:
        """(first address, bytes) each servo's part of the per-cycle sync write covers."""
        goal = self.table["goal_position"]
        return goal.address, goal.size

    def _to_bytes(self, value: int, size: int) -> list[int]:
        """A register value as the bytes on the wire (negative values in two's complement)."""
        return list((value & ((1 << (8 * size)) - 1)).to_bytes(size, self.byte_order))

    def _from_bytes(self, data: bytes) -> int:
        """Unsigned register value of bytes from the wire."""
        return int.from_bytes(data, self.byte_order)

    def _rx_packet(self) -> tuple[list[int], int]:
        """One packet from the SDK's receiver: (packet, result)."""
        return self._handler.rxPacket(self._wire_port)

    def _wire_read(self, servo_id: int, address: int, length: int) -> Reply | None:
        """Read `length` bytes at `address`; None when there was no valid reply."""
        if self._handler.readTx(self._wire_port, servo_id, address, length) != self.sdk.COMM_SUCCESS:
            return None
        return self._receive(servo_id, length)

    def _receive(self, servo_id: int, length: int) -> Reply | None:
        """The status packet of `servo_id` carrying exactly `length` bytes; None at the timeout.

        The SDKs' own readTxRx take the first packet with the right id, whatever its length, so a
        late reply to an earlier, different read would be returned as this one's data."""
        while True:
            packet, result = self._rx_packet()
            if result != self.sdk.COMM_SUCCESS:
                break
            status = self.status_layout.reply(packet, length)
            if status is not None and status[0] == servo_id:
                return status[1]
            if self._wire_port.isPacketTimeout():
                break
        self._wire_port.replies_incomplete()
        return None

    def _collect_sync_read(self, length: int, ids: list[int]) -> dict[int, Reply]:
        """After a Sync Read request: status packets until all ids answered or the timeout passes."""
        port = self._wire_port
        wire_bytes = (self.status_layout.min_bytes + length) * len(ids)
        port.setPacketTimeout(wire_bytes)
        port.wait_for_wire(wire_bytes)
        replies: dict[int, Reply] = {}
        wanted = set(ids)
        while len(replies) < len(wanted):
            packet, result = self._rx_packet()
            if result == self.sdk.COMM_SUCCESS:
                status = self.status_layout.reply(packet, length)
                if status is not None and status[0] in wanted:
                    replies[status[0]] = status[1]
                continue
            if result == self.sdk.COMM_RX_TIMEOUT or port.isPacketTimeout():
                break
        if len(replies) < len(wanted):
            port.replies_incomplete()
        return replies

    def _wire_write(self, servo_id: int, address: int, size: int, value: int) -> int | None:
        """Write one register; the status error field, or None when there was no valid reply."""
        result, error = self._handler.writeTxRx(self._wire_port, servo_id, address, size, self._to_bytes(value, size))
        if result != self.sdk.COMM_SUCCESS:
            self._wire_port.replies_incomplete()
            return None
        return error

    # ---------------------------------------------------------------- vendor wire calls --
    @abstractmethod
    def _wire_ping(self, servo_id: int) -> int | None:
        """Model number, or None when the servo did not answer."""

    def _wire_sync_write_goals(self, goal_ticks: dict[int, int]) -> bool:
        """One sync write of Goal Position for the given ids (no reply on the wire); every vendor's
        goal loop, each servo's part from `_goal_bytes`."""
        return self._sync_write(
            self._goal_writer, ((sid, self._goal_bytes(sid, ticks)) for sid, ticks in goal_ticks.items())
        )

    def _sync_write(self, writer: Any, parts: Iterable[tuple[int, list[int]]]) -> bool:
        """One sync write through `writer` (the SDK's GroupSyncWrite for one register block) of
        each (servo id, its bytes); no reply comes on the wire. The one loop every sync write runs."""
        writer.clearParam()
        for servo_id, data in parts:
            writer.addParam(servo_id, data)
        return bool(writer.txPacket() == self.sdk.COMM_SUCCESS)

    def _goal_bytes(self, servo_id: int, ticks: int) -> list[int]:
        """One servo's part of the goal sync write: its Goal Position (a vendor whose block carries
        more, `_goal_block`, adds it)."""
        return self._to_bytes(int(ticks), self.table["goal_position"].size)

    @abstractmethod
    def _wire_sync_read(self, address: int, length: int, ids: list[int]) -> dict[int, Reply]:
        """Replies of the servos that answered with a valid packet; missing ids are absent."""

    @abstractmethod
    def _wire_reboot(self, servo_id: int) -> bool:
        """Reboot one servo (clears its hardware error); False when it did not acknowledge."""

    @abstractmethod
    def _decode_position(self, data: bytes) -> int:
        """Present Position bytes -> ticks."""
