"""Virtual Dynamixel 2.0 / Feetech servos answering on a real pseudo-terminal.

`ServoEmulator(robot)` builds one virtual servo per joint of a robot file, opens a pty pair and
serves the master side from a thread: it parses real packets (CRC / checksum checked), answers
as the control tables say, moves each servo through a `ServoMotionBackend`, and can model the
wire's timing (10 bits per byte at the baud rate plus each servo's return delay) so a host sees
replies when a real bus would deliver them. Faults (`FaultPlan`) can be changed while it runs.

    with ServoEmulator(load_robot("nao_dynamixel")) as emulator:
        bus = DynamixelBus(robot, emulator.device_path)

The slave side behaves like /dev/ttyUSB0 to pyserial and to the vendors' SDKs. `link_path`
gives the device a stable name (a symlink) so that `close_port()` / `reopen_port()` can play a
USB cable being pulled and plugged back.
"""

from __future__ import annotations

import heapq
import logging
import math
import os
import random
import select
import threading
import time
import tty
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from gesture_robot.description import RobotDescription
from gesture_robot.errors import BusError
from gesture_robot.robot.ticks import TickMap
from gesture_robot.sim import dxl_wire, feetech_wire
from gesture_robot.sim.faults import FaultPlan
from gesture_robot.sim.packet_stream import Packet
from gesture_robot.sim.received import ReceivedGoals, ReceivedTorque, ReceiveLog, RecordingBackend
from gesture_robot.sim.servo_backend import KinematicServoBackend, ServoMotionBackend
from gesture_robot.sim.servo_table import (AccessError, DynamixelP1Servo, DynamixelServo, FeetechServo,
                                           VirtualServo)

log = logging.getLogger(__name__)

BITS_PER_BYTE = 10          # start bit, 8 data bits, stop bit
#: An incomplete packet older than this is abandoned (a real servo's inter-byte timeout).
PARTIAL_PACKET_TIMEOUT_S = 0.02
#: Between packets the servos are moved at least this often, so a packet never waits for a
#: long stretch of simulation to be caught up first.
IDLE_ADVANCE_S = 0.01

# Instructions (ROBOTIS e-Manual "Protocol 2.0"; Feetech keeps the 1.0 numbers).
PING, READ, WRITE, REBOOT = 0x01, 0x02, 0x03, 0x08
SYNC_READ, SYNC_WRITE, FAST_SYNC_READ = 0x82, 0x83, 0x8A


@dataclass
class EmulatorStats:
    packets: int = 0
    replies: int = 0
    noise_bytes: int = 0
    closes: int = 0
    instructions: Counter[int] = field(default_factory=Counter)   # instruction byte -> packets


class ServoEmulator:
    """The servos of one robot file behind a pty. Start with `start()` or use as a context manager."""

    def __init__(self, robot: RobotDescription, *, backend: ServoMotionBackend | None = None,
                 faults: FaultPlan | None = None, wire_timing: bool = True, baud: int | None = None,
                 link_path: str | Path | None = None, seed: int = 0):
        if robot.bus.protocol not in ("dynamixel", "feetech"):
            raise BusError(f"{robot.path}: bus protocol '{robot.bus.protocol}' has no servos to emulate; "
                           "use nao_dynamixel or nao_feetech")
        self.robot = robot
        self.protocol = robot.bus.protocol
        self.faults = faults or FaultPlan()
        self.wire_timing = wire_timing
        self.baud = baud or robot.bus.baud
        self.link_path = Path(link_path) if link_path else None
        self.stats = EmulatorStats()
        self._random = random.Random(seed)
        self._lock = threading.Lock()
        tick_map = TickMap.from_robot(robot)
        initial = dict(zip(tick_map.servo_ids, (int(t) for t in tick_map.angles_to_ticks(robot.rest_pose))))
        self.backend = backend or KinematicServoBackend.at_ticks(initial, {
            j.servo.id: j.servo_model.no_load_speed_rad_s * j.ticks_per_rev / (2 * math.pi) for j in robot.joints})
        # Feetech kept the Dynamixel 1.0 packet layout, so both go through the same wire code.
        self.one_zero_layout = self.protocol == "feetech" or robot.bus.protocol_version == 1.0
        #: What the servos received and when (goals applied, torque switches): `received_goals()`.
        self._packet_received_at = time.monotonic()
        self.received = ReceiveLog(lambda: self._packet_received_at)
        recording = RecordingBackend(self.backend, self.received)
        servo_class = FeetechServo if self.protocol == "feetech" else (
            DynamixelP1Servo if self.one_zero_layout else DynamixelServo)
        self.servos: dict[int, VirtualServo] = {
            j.servo.id: servo_class(j.servo.id, j.servo_model, recording, robot.bus.return_delay_us)
            for j in sorted(robot.joints, key=lambda j: j.servo.id)
        }
        self._parser = feetech_wire.PacketParser() if self.one_zero_layout else dxl_wire.PacketParser()
        self._master: int | None = None
        self._slave: int | None = None
        self._slave_name = ""
        self._thread: threading.Thread | None = None
        self._running = False
        self._outgoing: list[tuple[float, int, bytes]] = []
        self._sequence = 0
        self._wire_free_at = 0.0
        self._last_advance = time.monotonic()
        self._pending_since: float | None = None
        self._started_at = 0.0
        self._last_noise = 0.0
        self._overloaded: set[int] = set()

    # --- life cycle ------------------------------------------------------------------------
    @property
    def device_path(self) -> str:
        """The path a bus opens: the stable link when one was asked for, else the pty slave."""
        return str(self.link_path) if self.link_path else self._slave_name

    def start(self) -> "ServoEmulator":
        self._open_pty()
        self._running = True
        self._started_at = self._last_advance = time.monotonic()
        self._thread = threading.Thread(target=self._serve, name="servo-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close_pty()

    def __enter__(self) -> "ServoEmulator":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def close_port(self) -> None:
        """The adapter disappears: the pty closes under the host (reads and writes fail)."""
        with self._lock:
            self._close_pty()
            self.stats.closes += 1

    def reopen_port(self) -> None:
        """The adapter comes back (a new pty behind the same link path)."""
        with self._lock:
            self._open_pty()

    # --- test helpers ------------------------------------------------------------------------
    def servo(self, servo_id: int) -> VirtualServo:
        return self.servos[servo_id]

    def present_ticks(self) -> dict[int, int]:
        with self._lock:
            self._advance(time.monotonic())
            return {sid: self.backend.present_ticks(sid) for sid in self.servos}

    def received_goals(self) -> ReceivedGoals:
        """Every goal a servo accepted and applied, with its packet's arrival time (monotonic s)."""
        return self.received.goals()

    def received_torque(self) -> ReceivedTorque:
        """Every torque switch (writes, overload shutdowns, reboots, power loss) with its time."""
        return self.received.torque_switches()

    def power_loss(self, slumped_ticks: dict[int, int]) -> None:
        """The servos' supply drops and comes back: RAM back to power-on values (torque off,
        profiles cleared), each shaft where gravity left it (`slumped_ticks`, servo id -> ticks;
        the kinematic backend only, a physics backend slumps by itself)."""
        with self._lock:
            self._packet_received_at = time.monotonic()
            for servo_id, ticks in slumped_ticks.items():
                self.backend.servos[servo_id].position_ticks = float(ticks)
                self.backend.servos[servo_id].goal_ticks = float(ticks)
            for servo in self.servos.values():
                servo.reset_ram()

    def wire_seconds(self, n_bytes: int) -> float:
        return n_bytes * BITS_PER_BYTE / self.baud

    # --- pty ---------------------------------------------------------------------------------
    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self._slave_name = os.ttyname(slave)
        self._parser.buffer.clear()
        self._outgoing.clear()
        if self.link_path:
            tmp = self.link_path.with_name(self.link_path.name + ".new")
            tmp.unlink(missing_ok=True)
            tmp.symlink_to(self._slave_name)
            tmp.replace(self.link_path)
        log.info("emulator: %d %s servos on %s", len(self.servos), self.protocol, self.device_path)

    def _close_pty(self) -> None:
        if self.link_path:
            self.link_path.unlink(missing_ok=True)
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None

    # --- serving -----------------------------------------------------------------------------
    def _serve(self) -> None:
        while self._running:
            now = time.monotonic()
            if self.faults.close_after_s is not None and self._master is not None \
                    and now - self._started_at >= self.faults.close_after_s:
                self.faults.close_after_s = None
                log.info("emulator: closing the port (fault close-after)")
                self.close_port()
            master = self._master
            if master is None:
                time.sleep(0.005)
                continue
            try:
                readable, _, _ = select.select([master], [], [], self._wait_s(now))
            except (OSError, ValueError):
                continue
            with self._lock:
                if self._master != master:
                    continue
                now = time.monotonic()
                if readable:
                    try:
                        data = os.read(master, 4096)
                    except OSError:
                        data = b""
                    self._parser.feed(data)
                self._handle_input(now)
                self._emit_noise(now)
                self._flush_due(time.monotonic())
                if now - self._last_advance >= IDLE_ADVANCE_S:
                    self._advance(now)      # motion (and physics) keep real time between packets

    def _wait_s(self, now: float) -> float:
        wait = IDLE_ADVANCE_S
        if self._outgoing:
            wait = min(wait, max(0.0, self._outgoing[0][0] - now))
        if self.faults.noise_bytes_per_s > 0:
            wait = min(wait, 0.005)
        if self._pending_since is not None:
            wait = min(wait, PARTIAL_PACKET_TIMEOUT_S)
        return wait

    def _handle_input(self, now: float) -> None:
        for packet in self._parser.packets():
            self._on_packet(packet, now)
        if not self._parser.buffer:
            self._pending_since = None
        elif self._pending_since is None:
            self._pending_since = now
        elif now - self._pending_since > PARTIAL_PACKET_TIMEOUT_S:
            self._parser.drop_partial()
            self._pending_since = now
            for packet in self._parser.packets():
                self._on_packet(packet, now)

    def _on_packet(self, packet: Packet, received_at: float) -> None:
        self.stats.packets += 1
        self.stats.instructions[packet.instruction] += 1
        self._packet_received_at = received_at
        self._advance(received_at)
        self._apply_overload_faults()
        replies = self._answer_one_zero(packet) if self.one_zero_layout else self._answer_dynamixel(packet)
        start = received_at
        if self.wire_timing:
            start = max(received_at, self._wire_free_at) + self.wire_seconds(packet.wire_bytes)
        t = start
        for servo_id, reply in replies:
            if reply is None:
                continue
            if servo_id in self.faults.corrupt_ids and packet.instruction != FAST_SYNC_READ:
                reply = reply[:-1] + bytes([reply[-1] ^ 0x5A])
            if self.wire_timing:
                t += self._return_delay_s(servo_id) + self.wire_seconds(len(reply))
            # A late servo in a Fast Sync Read chain holds up the whole packet.
            late_ids = packet.params[4:] if packet.instruction == FAST_SYNC_READ else [servo_id]
            extra = max((self.faults.late_ids.get(sid, 0.0) for sid in late_ids), default=0.0)
            self._queue(t + extra, reply)
        self._wire_free_at = t

    def _return_delay_s(self, servo_id: int) -> float:
        servo = self.servos.get(servo_id)
        return servo.get("return_delay_time") * 2e-6 if servo else 0.0

    def _queue(self, due: float, data: bytes) -> None:
        self._sequence += 1
        heapq.heappush(self._outgoing, (due, self._sequence, data))

    def _flush_due(self, now: float) -> None:
        while self._outgoing and self._outgoing[0][0] <= now + 50e-6:
            _, _, data = heapq.heappop(self._outgoing)
            self._write(data)
            self.stats.replies += 1

    def _write(self, data: bytes) -> None:
        if self._master is None:
            return
        try:
            os.write(self._master, data)
        except OSError:
            pass                        # host not reading (buffer full) or gone: the bytes are lost

    def _emit_noise(self, now: float) -> None:
        rate = self.faults.noise_bytes_per_s
        if rate <= 0:
            self._last_noise = now
            return
        count = min(int((now - self._last_noise) * rate), 512)
        if count > 0:
            self._last_noise = now
            self._write(bytes(self._random.getrandbits(8) for _ in range(count)))
            self.stats.noise_bytes += count

    def _advance(self, now: float) -> None:
        dt = now - self._last_advance
        self._last_advance = now
        self.backend.advance(dt)

    def _apply_overload_faults(self) -> None:
        for servo_id in self.faults.overload_ids - self._overloaded:
            if servo_id in self.servos:
                self.servos[servo_id].inject_overload()
                self._overloaded.add(servo_id)

    def _replying(self, servo_id: int) -> bool:
        return servo_id in self.servos and servo_id not in self.faults.silent_ids

    def _write_register(self, servo: VirtualServo, address: int, data: bytes) -> int:
        """Write into one servo; the status error code (0 = done)."""
        try:
            servo.write(address, data)
        except AccessError as error:
            return error.code
        return 0

    def _sync_write(self, address: int, length: int, blocks: bytes) -> None:
        """Sync Write's blocks (ID, then `length` data bytes): every servo listed takes its data."""
        for offset in range(0, len(blocks) - length, length + 1):
            sid = blocks[offset]
            if sid in self.servos:
                self._write_register(self.servos[sid], address, blocks[offset + 1: offset + 1 + length])

    def _write_all(self, address: int, data: bytes) -> None:
        """A broadcast Write: every servo takes it, none replies."""
        for servo in self.servos.values():
            self._write_register(servo, address, data)

    # --- Dynamixel 2.0 -------------------------------------------------------------------------
    def _answer_dynamixel(self, packet: Packet) -> list[tuple[int, bytes | None]]:
        sid, inst, params = packet.servo_id, packet.instruction, packet.params
        if sid == dxl_wire.BROADCAST_ID:
            return self._dxl_broadcast(inst, params)
        if not self._replying(sid):
            return []
        servo = self.servos[sid]
        level = servo.get("status_return_level")
        if inst == PING:
            return [(sid, dxl_wire.build_status(sid, servo.status_error(), bytes(
                [servo.get("model_number") & 0xFF, servo.get("model_number") >> 8, servo.get("firmware_version")])))]
        if inst == READ and len(params) == 4:
            address, length = _u16(params, 0), _u16(params, 2)
            try:
                data = servo.read(address, length)
            except AccessError as error:
                return [(sid, dxl_wire.build_status(sid, error.code | servo.status_error()))] if level >= 1 else []
            return [(sid, dxl_wire.build_status(sid, servo.status_error(), data))] if level >= 1 else []
        if inst == WRITE and len(params) > 2:
            code = self._write_register(servo, _u16(params, 0), params[2:])
            return [(sid, dxl_wire.build_status(sid, code | servo.status_error()))] if level >= 2 else []
        if inst == REBOOT:
            reply = dxl_wire.build_status(sid, servo.status_error())
            self._reboot(sid)
            return [(sid, reply)]
        return [(sid, dxl_wire.build_status(sid, 2 | servo.status_error()))]   # instruction error

    def _dxl_broadcast(self, inst: int, params: bytes) -> list[tuple[int, bytes | None]]:
        if inst == PING:
            return [(sid, self._answer_dynamixel(Packet(sid, PING, b"", 10))[0][1])
                    for sid in self.servos if self._replying(sid)]
        if inst == SYNC_WRITE and len(params) >= 4:
            self._sync_write(_u16(params, 0), _u16(params, 2), params[4:])
            return []
        if inst == WRITE and len(params) > 2:
            self._write_all(_u16(params, 0), params[2:])
            return []
        if inst in (SYNC_READ, FAST_SYNC_READ) and len(params) >= 5:
            address, length = _u16(params, 0), _u16(params, 2)
            ids = list(params[4:])
            if inst == FAST_SYNC_READ:
                return [(ids[0], self._dxl_fast_sync_read(address, length, ids))]
            replies = []
            for sid in ids:
                if self._replying(sid):
                    replies.append((sid, self._answer_dynamixel(Packet(sid, READ, params[:4], 14))[0][1]))
            return replies
        return []

    def _dxl_fast_sync_read(self, address: int, length: int, ids: list[int]) -> bytes | None:
        """One status packet carrying every servo's block: ERR ID DATA CRC ... (CRC = running CRC)."""
        n_length = 1 + len(ids) * (length + 4)
        packet = bytearray(dxl_wire.HEADER + bytes([dxl_wire.BROADCAST_ID, n_length & 0xFF, n_length >> 8,
                                                     dxl_wire.STATUS_INSTRUCTION]))
        flipped: list[int] = []
        for sid in ids:
            if not self._replying(sid):
                # The chain stops at a silent servo: the host gets a truncated packet.
                return bytes(packet) if len(packet) > 8 else None
            servo = self.servos[sid]
            try:
                data = servo.read(address, length)
                error = servo.status_error()
            except AccessError as exc:
                data, error = bytes(length), exc.code
            packet += bytes([error, sid]) + data
            if sid in self.faults.corrupt_ids:
                flipped.append(len(packet) - 1)
            crc = dxl_wire.crc16(packet)
            packet += bytes([crc & 0xFF, crc >> 8])
        for index in flipped:
            packet[index] ^= 0x5A           # bits flipped on the wire after the CRC was made
        return bytes(packet)

    def _reboot(self, servo_id: int) -> None:
        self.faults.overload_ids.discard(servo_id)     # the cause is gone once the arm is freed
        self._overloaded.discard(servo_id)
        self.servos[servo_id].reset_ram()

    # --- Feetech and Dynamixel 1.0 (one packet layout) ---------------------------------------
    def _answer_one_zero(self, packet: Packet) -> list[tuple[int, bytes | None]]:
        sid, inst, params = packet.servo_id, packet.instruction, packet.params
        if sid == feetech_wire.BROADCAST_ID:
            return self._one_zero_broadcast(inst, params)
        if not self._replying(sid):
            return []
        servo = self.servos[sid]
        # Status Return Level: Feetech 1 = reply to all; Dynamixel 1.0 2 = reply to all.
        replies_to_all = servo.get("status_return_level") >= (1 if self.protocol == "feetech" else 2)
        if inst == PING:
            return [(sid, feetech_wire.build_status(sid, servo.status_error()))]
        if inst == READ and len(params) == 2:
            try:
                data = servo.read(params[0], params[1])
            except AccessError as error:
                return [(sid, feetech_wire.build_status(sid, error.code | servo.status_error()))]
            return [(sid, feetech_wire.build_status(sid, servo.status_error(), data))]
        if inst == WRITE and len(params) > 1:
            code = self._write_register(servo, params[0], params[1:])
            return [(sid, feetech_wire.build_status(sid, code | servo.status_error()))] if replies_to_all else []
        return []

    def _one_zero_broadcast(self, inst: int, params: bytes) -> list[tuple[int, bytes | None]]:
        if inst == SYNC_WRITE and len(params) >= 2:
            self._sync_write(params[0], params[1], params[2:])
            return []
        if inst == WRITE and len(params) > 1:
            self._write_all(params[0], params[1:])
            return []
        if inst == SYNC_READ and len(params) >= 3:
            replies = []
            for sid in params[2:]:
                if self._replying(sid):
                    replies.append((sid, self._answer_one_zero(Packet(sid, READ, params[:2], 8))[0][1]))
            return replies
        return []


def _u16(data: bytes, offset: int) -> int:
    return data[offset] | (data[offset + 1] << 8)
