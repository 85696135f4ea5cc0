"""Feetech (SCS/STS) protocol on the wire: checksum, packet parsing and building.

Packet: FF FF | ID | LEN | INST (or ERROR in a status) | PARAMS... | CHECKSUM, where
LEN = number of params + 2 and CHECKSUM = ~(ID + LEN + INST + sum(PARAMS)) & 0xFF (the
Dynamixel 1.0 layout Feetech kept; Feetech "SCS communication protocol" manual). There is no
stuffing, so the parser resynchronises on a bad checksum by dropping one byte.
"""

from __future__ import annotations

from gesture_robot.sim.dxl_wire import Packet

HEADER = b"\xff\xff"
BROADCAST_ID = 0xFE
MAX_LENGTH = 250                 # the SDK's RXPACKET_MAX_LEN


def checksum(body: bytes) -> int:
    """~(sum of ID, LEN, INST/ERROR and params) & 0xFF."""
    return ~sum(body) & 0xFF


def build_packet(servo_id: int, instruction_or_error: int, params: bytes = b"") -> bytes:
    body = bytes([servo_id, len(params) + 2, instruction_or_error]) + bytes(params)
    return HEADER + body + bytes([checksum(body)])


def build_status(servo_id: int, error: int, params: bytes = b"") -> bytes:
    return build_packet(servo_id, error, params)


class PacketParser:
    """Byte stream -> packets, dropping noise; same interface as the Dynamixel parser."""

    def __init__(self) -> None:
        self.buffer = bytearray()
        self.crc_errors = 0
        self.discarded_bytes = 0

    def feed(self, data: bytes) -> None:
        self.buffer.extend(data)

    def drop_partial(self) -> None:
        if self.buffer:
            del self.buffer[0]
            self.discarded_bytes += 1

    def packets(self) -> list[Packet]:
        found: list[Packet] = []
        while True:
            start = self.buffer.find(HEADER)
            if start < 0:
                keep = 1 if self.buffer[-1:] == b"\xff" else 0
                self.discarded_bytes += len(self.buffer) - keep
                del self.buffer[: len(self.buffer) - keep]
                return found
            if start:
                self.discarded_bytes += start
                del self.buffer[:start]
            if len(self.buffer) < 4:
                return found
            servo_id, length = self.buffer[2], self.buffer[3]
            if servo_id == 0xFF or length < 2 or length > MAX_LENGTH:
                self._skip_one()
                continue
            total = 4 + length
            if len(self.buffer) < total:
                return found
            raw = bytes(self.buffer[:total])
            if checksum(raw[2:-1]) != raw[-1]:
                self.crc_errors += 1
                self._skip_one()
                continue
            del self.buffer[:total]
            found.append(Packet(servo_id, raw[4], raw[5:-1], total))

    def _skip_one(self) -> None:
        del self.buffer[0]
        self.discarded_bytes += 1
