"""The wire half of every SDK-driven servo bus: packets in and out through a vendor SDK, one
exchange at a time, with the failures an SDK shows turned into "no reply" or "port lost".

`SdkWire` holds the bus's state, the port and its transactions; the packets themselves (reads,
writes, the goal sync write, collecting status packets, and the `_wire_*` calls each vendor
supplies: ping, sync read, reboot) are `sdk_packets.SdkPackets`. Everything here is in ticks and
servo ids; radians are converted at the edge by `TickMap`.

`_transaction` runs one exchange: the caller holds the bus lock (the SDKs are not thread-safe);
garbage the SDK chokes on counts as no reply; a lost port (`SerialException` / `OSError`) is
handed to `_lost_connection` (`servo_presence`: hold and reconnect).
"""

from __future__ import annotations

import logging
import math
import os
import termios
import threading
import time
from abc import abstractmethod
from collections.abc import Callable
from typing import TypeVar

import numpy as np
import serial

from gesture_robot.description import RobotDescription
from gesture_robot.errors import BusError
from gesture_robot.robot import control_tables as ct
from gesture_robot.robot.bus import WRITE_BUDGET_SHARE, ServoHealth
from gesture_robot.robot.latency import warn_if_slow
from gesture_robot.robot.sdk_packets import SdkPackets
from gesture_robot.robot.serial_port import DEFAULT_MARGIN_MS
from gesture_robot.robot.ticks import TickMap

log = logging.getLogger(__name__)
T = TypeVar("T")

#: A servo's hardware error is read (and reported) at most this often while its replies carry the Alert bit.
ALERT_CHECK_EVERY_S = 1.0

#: Exceptions an SDK raises when the port itself is gone (cable pulled, adapter reset).
PORT_LOST = (serial.SerialException, OSError, termios.error)
#: Exceptions an SDK raises on garbage it did not expect (short or malformed packets).
#: (NameError: the SDKs' parsers leave a loop variable unbound on some short inputs.)
GARBLED = (IndexError, ValueError, TypeError, KeyError, NameError)


class SdkWire(SdkPackets):
    """The bus state, one transaction at a time, alerts and the port, on the SDK's packets
    (`sdk_packets.SdkPackets`); `servo_setup.ServoSetup` builds on it."""

    def __init__(
        self,
        robot: RobotDescription,
        port: str,
        *,
        baud: int | None = None,
        control_period_s: float,
        read_retries: int = 1,
        reboot_on_error: bool = False,
        timeout_margin_ms: float = DEFAULT_MARGIN_MS,
        reconnect: bool = True,
        torque_off_within_s: float = 0.0,
    ):
        super().__init__(robot)
        if robot.bus.protocol != self.protocol:
            raise BusError(
                f"{robot.path}: bus.protocol is '{robot.bus.protocol}', not {self.protocol}; "
                f"use a {self.protocol} robot file (e.g. robots/nao_{self.protocol}.toml)"
            )
        self.port_name = port
        self.baud = baud or robot.bus.baud
        self.tick_map = TickMap.from_robot(robot)
        self.servo_ids = self.tick_map.servo_ids
        self.control_period_s = control_period_s
        self.write_budget_s = WRITE_BUDGET_SHARE * control_period_s
        self.read_wait_s = control_period_s
        self.read_retries = read_retries
        self.reboot_on_error = reboot_on_error
        self.timeout_margin_ms = timeout_margin_ms
        self.reconnect = reconnect
        #: How long `close()` keeps trying to reach servos that did not confirm torque off (the
        #: port gone, a servo silent): reconnecting, then torque off again (the daemon's
        #: [control] stop_bus_wait_seconds; 0: one round of retries).
        self.torque_off_within_s = torque_off_within_s
        self.hardware_errors: dict[int, int] = {}
        self._lock = threading.Lock()
        self._pending_reseed: np.ndarray | None = None  # rad per joint, NaN: not concerned
        self._last_torque_check = 0.0
        self._torque_check_turn = 0
        self._latency_ms = 1.0
        self._probe_only = False
        self._port = None
        self._connected = False
        self._closed = True
        self._torque_wanted = False
        self._last_goal_ticks: np.ndarray | None = None
        self._misses = {sid: 0 for sid in self.servo_ids}
        #: Reads in a row that gave up at their deadline before this servo answered (`read_positions`).
        self._cut_misses = {sid: 0 for sid in self.servo_ids}
        self._silent: set[int] = set()
        self._last_probe = 0.0
        self._probe_turn = 0
        self._last_alert_check: dict[int, float] = {}
        self._pending_reboots: set[int] = set()
        self._reconnect_thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._joint_of = {sid: name for sid, name in zip(self.servo_ids, robot.joint_names)}
        self._handler = None  # the SDK's packet handler (set by the vendor bus)
        self._goal_writer = None  # the SDK's GroupSyncWrite of Goal Position (`_make_port`)
        #: Goals are clamped into these (rad): the joint limits, widened for a joint that stands
        #: outside them until its goals are back inside (`ServoPresence._admit_position_locked`).
        self._admitted_low_rad = robot.pos_min.astype(np.float64)
        self._admitted_high_rad = robot.pos_max.astype(np.float64)
        #: The Min/Max Position Limit each servo holds (ticks), as `_configure` wrote them.
        low, high = self.tick_map.joint_limits_ticks()
        self._servo_limits_ticks = {sid: (int(lo), int(hi)) for sid, lo, hi in zip(self.servo_ids, low, high)}
        #: For the record (`take_unapplied`): when each servo last answered, and last read holding.
        self._answered_s: dict[int, float] = {}
        self._holding_seen_s: dict[int, float] = {}
        self._unapplied: list[tuple[int, float]] = []

    # ------------------------------------------------------- vendor hooks of the layers above --
    @abstractmethod
    def _alert(self, error: int) -> bool:
        """True when a status error field says the servo has a hardware problem."""

    @abstractmethod
    def _hardware_error_of(self, servo_id: int, status_error: int) -> int | None:
        """The hardware error bits (reading them from the servo if the protocol keeps them there)."""

    @abstractmethod
    def _configure(self) -> None:
        """Put the servos into position mode with the robot file's limits (torque off)."""

    @abstractmethod
    def _read_health_of(self, servo_id: int) -> ServoHealth:
        """Temperature, voltage, load and errors of one servo (one or two reads)."""

    # -------------------------------------------------------------------------- table facts --
    def _error_words(self, bits: int) -> tuple[str, ...]:
        """Hardware error bits in words ("overload", "overheating", ...)."""
        return ct.bits_in_words(bits, self.error_bits)

    def _torque_register(self) -> tuple[int, int]:
        """(address, size) of Torque Enable."""
        reg = self.table["torque_enable"]
        return reg.address, reg.size

    def _position_register(self) -> tuple[int, int]:
        """(address, size) of Present Position."""
        reg = self.table["present_position"]
        return reg.address, reg.size

    def _encode_position(self, ticks: int) -> int:
        """Ticks -> the Goal Position register's value (two's complement; Feetech overrides)."""
        return ticks

    def _ping_locked(self, servo_id: int) -> int | None:
        return self._transaction(lambda: self._wire_ping(servo_id))

    # ------------------------------------------------------------------------------ alerts --
    def _note_alert(self, servo_id: int, status_error: int) -> None:
        now = time.monotonic()
        if now - self._last_alert_check.get(servo_id, -math.inf) < ALERT_CHECK_EVERY_S:
            return
        self._last_alert_check[servo_id] = now
        if self.reboot_on_error:
            self._pending_reboots.add(servo_id)
        bits = self._transaction(lambda: self._hardware_error_of(servo_id, status_error))
        if bits is None:
            return
        self.hardware_errors[servo_id] = bits
        log.warning(
            "%s (id %d) reports a hardware error: %s%s",
            self._joint_of[servo_id],
            servo_id,
            ", ".join(self._error_words(bits)) or f"status 0x{status_error:02x}",
            "; rebooting it"
            if self.reboot_on_error
            else "; its torque is off until it is power-cycled (switch the servo power off and on)",
        )

    # ------------------------------------------------------------------------ transactions --
    def _transaction(self, call: Callable[[], T]) -> T | None:
        """Run one SDK exchange (caller holds the lock). A lost port starts reconnecting; garbage
        the SDK chokes on counts as no reply."""
        if self._port is None:
            return None
        self._port.is_using = False
        try:
            return call()
        except GARBLED as exc:
            log.debug("garbled reply (%s)", exc)
            return None
        except PORT_LOST as exc:
            self._lost_connection(exc)
            return None

    @abstractmethod
    def _lost_connection(self, exc: BaseException) -> None:
        """The port is gone: hold every joint and reconnect (`ServoPresence`)."""

    # ------------------------------------------------------------------------------- port --
    def _find_port(self) -> None:
        """Fail early, with the fix, when the device is missing; take the adapter's latency timer
        (1 ms when unknown) for the packet timeouts."""
        if not os.path.exists(self.port_name):
            raise BusError(
                f"{self.port_name}: no such serial port; plug in the adapter, check `ls /dev/tty*` "
                "or pass --port with the right device"
            )
        self._latency_ms = float(warn_if_slow(self.port_name) or 1)

    def _open_port_locked(self) -> None:
        try:
            port = self._make_port()
            port.configure_timing(self._latency_ms, self.timeout_margin_ms)
            port.baudrate = self.baud
            if not port.setBaudRate(self.baud):
                raise BusError(
                    f"{self.port_name}: baud rate {self.baud} is not one the SDK supports; "
                    "use 57600, 115200, 1000000, 2000000, 3000000 or 4000000"
                )
        except serial.SerialException as exc:
            raise BusError(_port_error_text(self.port_name, exc)) from exc
        self._port = port

    def _close_port_locked(self) -> None:
        if self._port is not None:
            try:
                self._port.closePort()
            except PORT_LOST:
                pass
            self._port = None

    def _require_open(self) -> None:
        if self._closed:
            raise BusError(f"{self.port_name}: the bus is not open; call open() first")

    @property
    def connected(self) -> bool:
        return self._connected


def _port_error_text(port: str, exc: BaseException) -> str:
    text = str(exc)
    if "Permission denied" in text or "Errno 13" in text:
        return (
            f"{port}: permission denied; add yourself to the dialout group "
            "(sudo usermod -aG dialout $USER, then log in again)"
        )
    if "Too many open files" in text or "Errno 24" in text:
        return (
            f"{port}: this process has too many open files ({text}); it holds more than its limit "
            "(`ulimit -n`): raise it (LimitNOFILE= in a systemd unit) or find what leaks them"
        )
    if "Resource temporarily unavailable" in text or "lock" in text.lower() or "busy" in text.lower():
        return f"{port}: the port is in use by another program; close it (another gesture-robot, a serial monitor)"
    return f"{port}: cannot open the serial port ({text})"
