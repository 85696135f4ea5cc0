"""Virtual Dynamixel 2.0 / Feetech servos answering on a real pseudo-terminal.

`ServoEmulator(robot)` builds one virtual servo per joint of a robot file, opens a pty pair and
serves the master side from a thread: it parses real packets (CRC / checksum checked), answers
as the control tables say, moves each servo through a `ServoMotionBackend`, and can model the
wire's timing (10 bits per byte at the baud rate plus each servo's return delay) so a host sees
replies when a real bus would deliver them. Faults (`FaultPlan`) can be changed while it runs.

    with ServoEmulator(load_robot("nao_dynamixel")) as emulator:
        bus = open_bus(robot, emulator.device_path, control_period_s=0.01)   # robot.registry

The pty (`pty_link.PtyLink`) behaves like /dev/ttyUSB0 to pyserial and to the vendors' SDKs;
`link_path` gives it a stable name so that `close_port()` / `reopen_port()` can play a USB cable
being pulled and plugged back. Bytes become packets in `packet_intake` (with an inter-byte
timeout); the robot file's vendor entry (`gesture_robot.vendors`) names the servo class, the
wire framing and the responder.

Ids and baud rates are the servos' own registers: a servo answers to its ID register and hears
only a client whose pty speed (the termios speed the client set, e.g. pyserial's `baudrate`)
is within 3 % of its Baud Rate register (a UART's tolerance); at any other speed it hears framing
garbage and stays silent, as on a real bus. The protocols' instructions live in
`dxl2_responder` (2.0) and `one_zero_responder` (1.0, Feetech); a packet they cannot answer,
or any error while answering, is logged once per kind and dropped: the serving thread never dies.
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
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from gesture_robot.description import RobotDescription
from gesture_robot.errors import BusError
from gesture_robot.robot.registry import PROTOCOLS, bus_entry, load_part
from gesture_robot.robot.ticks import TickMap
from gesture_robot.sim.emulator_controls import EmulatorControls
from gesture_robot.sim.faults import FaultPlan
from gesture_robot.sim.packet_intake import PARTIAL_PACKET_TIMEOUT_S, PacketIntake
from gesture_robot.sim.packet_stream import Packet
from gesture_robot.sim.pty_link import PtyLink, rates_match
from gesture_robot.sim.received import ReceiveLog, RecordingBackend
from gesture_robot.sim.responder import Responder
from gesture_robot.sim.servo_backend import KinematicServoBackend, ServoMotionBackend
from gesture_robot.sim.servo_table import VirtualServo

log = logging.getLogger(__name__)

BITS_PER_BYTE = 10  # start bit, 8 data bits, stop bit
#: Between packets the servos are moved at least this often, so a packet never waits for a
#: long stretch of simulation to be caught up first.
IDLE_ADVANCE_S = 0.01


@dataclass
class EmulatorStats:
    packets: int = 0
    replies: int = 0
    #: Bytes of the client's whole packets, and of the status packets written back (not noise),
    #: each counted before its reply goes out (`stats` is read without the serving thread's lock).
    packet_bytes: int = 0
    reply_bytes: int = 0
    noise_bytes: int = 0
    closes: int = 0
    instructions: Counter[int] = field(default_factory=Counter)  # instruction byte -> packets


#: A vendor's `VirtualServo` subclass (its registry entry's `emulator.servo`): the emulator builds one
#: per servo of the robot file and asks the class its Baud Rate register's values.
VendorServoClass = type[VirtualServo]


class ServoEmulator(EmulatorControls):
    """The servos of one robot file behind a pty. Start with `start()` or use as a context manager."""

    def __init__(
        self,
        robot: RobotDescription,
        *,
        backend: ServoMotionBackend | None = None,
        faults: FaultPlan | None = None,
        wire_timing: bool = True,
        baud: int | None = None,
        link_path: str | Path | None = None,
        seed: int = 0,
        factory_settings: bool = False,
        plugged_ids: set[int] | None = None,
    ):
        """`baud`: the rate the servos were set up at (default the robot file's). `factory_settings`:
        servos straight from the box instead (ID 1, the model's factory baud rate), as a set-up
        tool meets them. `plugged_ids`: the robot-file ids of the servos on the cable (default all;
        `plug_in` adds one), as when servos are connected one at a time to give each its id."""
        if robot.bus.protocol not in PROTOCOLS:
            raise BusError(
                f"{robot.path}: bus protocol '{robot.bus.protocol}' has no servos to emulate; "
                f"use a robot file whose bus is one of {', '.join(PROTOCOLS)} (e.g. nao_dynamixel)"
            )
        parts = bus_entry(robot).emulator
        self.robot = robot
        self.protocol = robot.bus.protocol
        self.faults = faults or FaultPlan()
        self.wire_timing = wire_timing
        self.baud = baud or robot.bus.baud
        self.pty = PtyLink(link_path)
        self.stats = EmulatorStats()
        self._random = random.Random(seed)
        self._lock = threading.Lock()
        tick_map = TickMap.from_robot(robot)
        joint_servos = robot.servos()
        initial = dict(zip(tick_map.servo_ids, (int(t) for t in tick_map.angles_to_ticks(robot.rest_pose))))
        self.backend = backend or KinematicServoBackend.at_ticks(
            initial,
            {s.id: s.model.no_load_speed_rad_s * s.ticks_per_rev / (2 * math.pi) for s in joint_servos},
        )
        #: What the servos received and when (goals applied, torque switches): `received_goals()`.
        self._packet_received_at = time.monotonic()
        self.received = ReceiveLog(lambda: self._packet_received_at)
        recording = RecordingBackend(self.backend, self.received)
        servo_class: VendorServoClass = load_part(parts.servo)
        self.servos: dict[int, VirtualServo] = {}
        for joint_servo in sorted(joint_servos, key=lambda s: s.id):
            servo = servo_class(
                joint_servo.id,
                joint_servo.model,
                recording,
                robot.bus.return_delay_us,
                baud_value=baud_register_value(servo_class, self.baud),
            )
            if factory_settings:
                servo.factory_reset(keep_id=False, keep_baud=False)
            self.servos[joint_servo.id] = servo
        self.plugged_ids = set(self.servos) if plugged_ids is None else set(plugged_ids)
        self._intake = PacketIntake(load_part(parts.wire)(), self._on_packet)
        self._responder: Responder = load_part(parts.responder)(self)
        self._client_bps: int | None = None
        self._unanswerable_logged: set[tuple[int, str]] = set()
        self._thread: threading.Thread | None = None
        self._running = False
        self._outgoing: list[tuple[float, int, bytes]] = []
        self._sequence = 0
        self._wire_free_at = 0.0
        self._last_advance = time.monotonic()
        self._started_at = 0.0
        self._last_noise = 0.0
        self._overloaded: set[int] = set()

    # --- life cycle ------------------------------------------------------------------------
    @property
    def device_path(self) -> str:
        """The path a bus opens: the stable link when one was asked for, else the pty slave."""
        return self.pty.device_path

    @property
    def link_path(self) -> Path | None:
        return self.pty.link_path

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

    def client_baud_bps(self) -> int | None:
        """The speed the client set on the pty (what the servos are listening against)."""
        return self.pty.client_bps()

    def wire_seconds(self, n_bytes: int) -> float:
        """Time `n_bytes` take on the wire at the client's speed (the set-up rate until it sets one)."""
        return n_bytes * BITS_PER_BYTE / (self._client_bps or self.baud)

    # --- pty ---------------------------------------------------------------------------------
    def _open_pty(self) -> None:
        self.pty.open()
        self._intake.clear()
        self._outgoing.clear()
        self._client_bps = None
        log.info("emulator: %d %s servos on %s", len(self.servos), self.protocol, self.device_path)

    def _close_pty(self) -> None:
        self.pty.close()

    # --- serving -----------------------------------------------------------------------------
    def _serve(self) -> None:
        while self._running:
            now = time.monotonic()
            if (
                self.faults.close_after_s is not None
                and self.pty.master is not None
                and now - self._started_at >= self.faults.close_after_s
            ):
                self.faults.close_after_s = None
                log.info("emulator: closing the port (fault close-after)")
                self.close_port()
            master = self.pty.master
            if master is None:
                time.sleep(0.005)
                continue
            try:
                readable, _, _ = select.select([master], [], [], self._wait_s(now))
            except (OSError, ValueError):
                continue
            # Stamped before the lock: a test thread holding it must not make packets look late.
            woke_s = time.monotonic()
            with self._lock:
                if self.pty.master != master:
                    continue
                try:
                    self._serve_once(master, bool(readable), woke_s)
                except Exception as error:  # noqa: BLE001 - the serving thread must not die
                    self._log_once(-1, error, "serving")
                    self._intake.clear()

    def _serve_once(self, master: int, readable: bool, woke_s: float) -> None:
        """One pass: read what arrived (at `woke_s`, when select returned), answer, move the servos."""
        now = woke_s
        if readable:
            try:
                data = os.read(master, 4096)
            except OSError:
                data = b""
            if data:
                self._client_bps = self.client_baud_bps()
            self.receive(data, now)
        else:
            self._intake.idle(now)
        self._emit_noise(now)
        self._flush_due(time.monotonic())
        if now - self._last_advance >= IDLE_ADVANCE_S:
            self._advance(now)  # motion (and physics) keep real time between packets

    def _log_once(self, instruction: int, error: Exception, what: str) -> None:
        """One warning per (instruction, kind of failure): a client repeating it does not flood the log."""
        key = (instruction, type(error).__name__)
        if key in self._unanswerable_logged:
            return
        self._unanswerable_logged.add(key)
        log.warning(
            "emulator: cannot answer %s (instruction 0x%02x): %s: %s; dropped, serving on (logged once per kind)",
            what,
            instruction & 0xFF,
            type(error).__name__,
            error,
        )

    def _wait_s(self, now: float) -> float:
        wait = IDLE_ADVANCE_S
        if self._outgoing:
            wait = min(wait, max(0.0, self._outgoing[0][0] - now))
        if self.faults.noise_bytes_per_s > 0:
            wait = min(wait, 0.005)
        if self._intake.pending_since is not None:
            wait = min(wait, PARTIAL_PACKET_TIMEOUT_S)
        return wait

    def receive(self, data: bytes, at_s: float, client_bps: int | None = None) -> None:
        """Bytes from the client, read at `at_s` (monotonic s) and sent at `client_bps` (default:
        the speed the client set on the pty): framed and answered. The serving thread's intake; a
        test may hand bytes with its own arrival times to an emulator it did not start."""
        if client_bps is not None:
            self._client_bps = client_bps
        self._intake.receive(data, at_s)

    def _on_packet(self, packet: Packet, received_at: float) -> None:
        self.stats.packets += 1
        self.stats.packet_bytes += packet.wire_bytes
        self.stats.instructions[packet.instruction] += 1
        self._packet_received_at = received_at
        self._advance(received_at)
        self._apply_overload_faults()
        try:
            replies = self._responder.answer(packet, self._hearing())
        except Exception as error:  # noqa: BLE001 - whatever a client sends, serving goes on
            self._log_once(packet.instruction, error, "a packet")
            return
        start = received_at
        if self.wire_timing:
            start = max(received_at, self._wire_free_at) + self.wire_seconds(packet.wire_bytes)
        t = start
        for reply in replies:
            data = reply.data
            if not reply.chained and self.faults.corrupt_ids.intersection(reply.servo_ids):
                data = data[:-1] + bytes([data[-1] ^ 0x5A])
            if self.wire_timing:
                t += self._return_delay_s(reply.servo_ids[0]) + self.wire_seconds(len(data))
            # A late servo in a Fast Sync / Bulk Read chain holds up the whole packet.
            extra = max((self.faults.late_ids.get(sid, 0.0) for sid in reply.servo_ids), default=0.0)
            self._queue(t + extra, data)
        self._wire_free_at = t

    def _hearing(self) -> list[VirtualServo]:
        """The servos that hear the client: on the cable, powered, listening at the client's speed."""
        client = self._client_bps if self._client_bps is not None else self.client_baud_bps()
        return [
            servo
            for sid, servo in self.servos.items()
            if sid in self.plugged_ids
            and sid not in self.faults.unpowered_ids
            and rates_match(servo.baud_bps(), client)
        ]

    def _return_delay_s(self, servo_id: int) -> float:
        servo = self.servos.get(servo_id)
        return servo.get("return_delay_time") * 2e-6 if servo else 0.0

    def _queue(self, due: float, data: bytes) -> None:
        self._sequence += 1
        heapq.heappush(self._outgoing, (due, self._sequence, data))

    def _flush_due(self, now: float) -> None:
        while self._outgoing and self._outgoing[0][0] <= now + 50e-6:
            _, _, data = heapq.heappop(self._outgoing)
            self.stats.reply_bytes += len(data)  # before the write: a client holding the reply finds it counted
            self._write(data)
            self.stats.replies += 1

    def _write(self, data: bytes) -> None:
        self.pty.write(data)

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


def baud_register_value(servo_class: VendorServoClass, baud_bps: int) -> int:
    """The Baud Rate register value that makes a servo of `servo_class` listen at `baud_bps`."""
    candidates = servo_class.baud_register_rates()
    value, rate = min(candidates.items(), key=lambda item: abs(item[1] - baud_bps))
    if not rates_match(rate, baud_bps):
        raise BusError(
            f"no {servo_class.__name__} baud rate register value gives {baud_bps} bit/s; "
            f"use one of {sorted(set(candidates.values()))[:12]}"
        )
    return value
