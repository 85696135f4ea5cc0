"""What the emulator's protocol responders share: the servos that heard a packet, replies, collisions.

A responder turns one instruction packet into the status packets the servos on the bus send back,
in wire order, and makes the servos do what it asks. It sees only the servos that *heard* the
packet (plugged in, listening at the client's baud rate) and asks its host (the emulator) for the
faults in force and for what a reboot clears. Anything it cannot answer raises
`UnanswerablePacket`; the emulator logs that once per kind and drops the packet.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from gesture_robot.sim.faults import FaultPlan
from gesture_robot.sim.packet_stream import Packet
from gesture_robot.sim.servo_table import AccessError, VirtualServo


class UnanswerablePacket(Exception):
    """A valid packet no servo can answer (e.g. a reply longer than the length field can say)."""


@dataclass(frozen=True)
class Reply:
    """Bytes some servos put on the wire. `servo_ids`: the robot-file ids of the servos whose
    answer it carries (a Fast Sync/Bulk Read chain carries several); `chained`: one packet built
    by several servos, which handles its own corruption fault."""

    servo_ids: tuple[int, ...]
    data: bytes
    chained: bool = False


class ResponderHost(Protocol):
    faults: FaultPlan

    def reboot(self, servo: VirtualServo) -> None:
        """The servo restarts: RAM to power-on values, errors and the overload fault cleared."""


class Responder:
    """Shared by the protocol responders: the servos answering to an id, silence, collisions."""

    def __init__(self, host: ResponderHost):
        self.host = host

    def answer(self, packet: Packet, hearing: list[VirtualServo]) -> list[Reply]:
        raise NotImplementedError

    def silent(self, servo: VirtualServo) -> bool:
        return servo.servo_id in self.host.faults.silent_ids

    @staticmethod
    def with_id(hearing: list[VirtualServo], bus_id: int) -> list[VirtualServo]:
        return [servo for servo in hearing if servo.bus_id == bus_id]

    def everyone(self, hearing: list[VirtualServo], answer: Callable[[VirtualServo], bytes | None]) -> list[Reply]:
        """Each servo's answer in id order (a broadcast Ping): servos sharing an id collide."""
        replies: list[Reply] = []
        for bus_id in sorted({servo.bus_id for servo in hearing}):
            replies += self.collide([(servo, answer(servo)) for servo in self.with_id(hearing, bus_id)])
        return replies

    @staticmethod
    def collide(answers: list[tuple[VirtualServo, bytes | None]]) -> list[Reply]:
        """Servos sharing an id all answer at once: on a half-duplex line whichever drives a bit low
        wins (a UART idles high), so the host reads the bytes AND-ed together - garbage it rejects."""
        spoken = [(servo, data) for servo, data in answers if data is not None]
        if not spoken:
            return []
        if len(spoken) == 1:
            return [Reply((spoken[0][0].servo_id,), spoken[0][1])]
        length = max(len(data) for _, data in spoken)
        merged = bytearray(b"\xff" * length)
        for _, data in spoken:
            for index, byte in enumerate(data):
                merged[index] &= byte
        return [Reply(tuple(servo.servo_id for servo, _ in spoken), bytes(merged))]


def attempt(action: Callable[[], object]) -> int:
    """Run a servo action; the status error code it earns (0 = done, else the refusal's code)."""
    try:
        action()
    except AccessError as error:
        return error.code
    return 0
