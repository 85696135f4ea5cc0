"""One emulated servo: its whole control table, access rules, and the registers that act.

Memory is a bytearray laid out as the real control table (`gesture_robot.robot.control_tables`),
filled with the manual's factory values and then with what the robot file sets up (id, baud,
limits, return delay). Reads refresh the present-value registers from the motion backend first;
writes are checked as the family's manual says (read-only registers, EEPROM rules, partial
registers, ranges) and then act: torque, goals, profiles, operating mode, homing offset, drive
mode, indirect addresses. Protocol-specific facts (byte order, sign encoding, units, error codes,
factory values) come from the family's subclass: `servo_table_x` (X series, protocol 2.0),
`servo_table_p1` (AX / MX, protocol 1.0), `servo_table_feetech` (STS / SCS).

Positions: the motion backend moves the *shaft* in ticks (what the encoder reads with no offset,
normal direction). What a client reads and writes is the *register* position:
    X-series:  register = mirror(shaft) + Homing Offset(20) (+ the multi-turn Clear offset),
               mirror(t) = ticks_per_rev - t in reverse mode (Drive Mode(10) bit 0), else t
               (e-Manual: "Present Position = Actual Position + Homing Offset"; the mirror keeps
               the centre at the centre, our choice where the manual gives no formula);
    Feetech:   register = shaft - Offset(31) (LeRobot: "Present_Position = Actual - Homing_Offset").
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

from gesture_robot.description import ServoModel
from gesture_robot.robot import control_tables as ct
from gesture_robot.sim.servo_backend import ServoMotionBackend
from gesture_robot.sim.servo_memory import ServoMemory

#: Velocity modes are played to the backend as a goal this far away, at the commanded speed.
_FAR_TICKS = 1 << 26


class AccessError(Exception):
    """A read or write the real servo would refuse; `code` is the protocol's error value."""

    def __init__(self, code: int):
        super().__init__(code)
        self.code = code


@dataclass
class GoalLog:
    """Every goal a servo was sent in a valid packet, applied or not (for safety checks)."""

    count: int = 0
    min_ticks: int | None = None
    max_ticks: int | None = None
    last_ticks: int | None = None

    def record(self, ticks: int) -> None:
        self.count += 1
        self.last_ticks = ticks
        self.min_ticks = ticks if self.min_ticks is None else min(self.min_ticks, ticks)
        self.max_ticks = ticks if self.max_ticks is None else max(self.max_ticks, ticks)


class PositionEncoding:
    """How a family maps the shaft's ticks to its position registers and back. Identity here; every
    shipped family gives its own (protocol 1.0: the position within a turn unless multi-turn;
    X-series: signed, Homing Offset, Drive Mode's reverse; Feetech: a sign bit). Apart from
    VirtualServo because it is the one job that differs by register format, not by behaviour."""

    def register_from_shaft(self, ticks: int) -> int:
        """Shaft ticks -> the ticks the Present Position register shows (offset, direction applied)."""
        return ticks

    def shaft_from_register(self, ticks: int) -> int:
        """The inverse of `register_from_shaft`: where the shaft must go for a register goal."""
        return ticks

    def encode_position(self, ticks: int) -> int:
        """Ticks -> position register value: unsigned as on protocol 1.0 (others override)."""
        return ticks

    def decode_position(self, raw: int) -> int:
        """Position register value -> ticks (the inverse of `encode_position`)."""
        return raw


class VirtualServo(PositionEncoding, ServoMemory, ABC):
    """Control table + rules of one servo. Not thread-safe: the emulator calls it under its lock.

    `servo_id` is the id the robot file gave this servo: the motion backend's key and the name
    tests use, whatever the ID register says later. `bus_id` is the ID register: what it answers to.
    Every family is built here alike: factory values, the robot file's set-up on top, power-on RAM."""

    #: Baud Rate register value where the emulator names none (the family's usual robot set-up).
    default_baud_value: ClassVar[int]
    #: Return Delay Time register unit, us (the manual's).
    return_delay_unit_us: ClassVar[int]

    def __init__(
        self,
        servo_id: int,
        model: ServoModel,
        backend: ServoMotionBackend,
        return_delay_us: int,
        baud_value: int | None = None,
    ):
        super().__init__(*self.memory_layout(model))
        self.servo_id = servo_id
        self.model = model
        self.backend = backend
        self.goals = GoalLog()
        self.hardware_error = 0
        self.pending_write: tuple[int, bytes] | None = None  # Reg Write waiting for Action
        self.take_model(model)
        self.put_factory_values()
        self.put("id", servo_id)
        self.put("baud_rate", self.default_baud_value if baud_value is None else baud_value)
        self.put("return_delay_time", return_delay_us // self.return_delay_unit_us)
        self.put("min_position_limit", model.min_ticks)
        self.put("max_position_limit", model.max_ticks)
        self.keep_set_up()
        self.reset_ram()

    @classmethod
    @abstractmethod
    def memory_layout(cls, model: ServoModel) -> tuple[bool, dict[str, ct.Register], int, int]:
        """(little endian, register table, table size in bytes, EEPROM end address) of `model`."""

    def take_model(self, model: ServoModel) -> None:
        """The family's own state from the model, before its factory values are written (none here)."""

    def keep_set_up(self) -> None:
        """What the family keeps of its set-up EEPROM beyond the memory itself (nothing here)."""

    @property
    def bus_id(self) -> int:
        return self.get("id")

    # --- what the protocols call ---------------------------------------------------------
    def read(self, address: int, length: int) -> bytes:
        if length <= 0 or address < 0 or address + length > len(self.memory):
            raise AccessError(self.access_error)
        self.refresh_present()
        return self._gather(address, length)

    def write(self, address: int, data: bytes) -> None:
        """Check, then store and act. Raises AccessError (nothing changed) where the servo refuses."""
        for target, chunk in self._scatter(address, bytes(data)):
            self.check_write(target, chunk)
        for target, chunk in self._scatter(address, bytes(data)):
            self._store(target, chunk)

    def reg_write(self, address: int, data: bytes) -> None:
        """Reg Write: checked now, stored for the next Action."""
        for target, chunk in self._scatter(address, bytes(data)):
            self.check_write(target, chunk)
        self.pending_write = (address, bytes(data))
        self._show_registered(True)

    def action(self) -> bool:
        """Action: do the registered write (False when none was waiting)."""
        if self.pending_write is None:
            return False
        address, data = self.pending_write
        self.pending_write = None
        self._show_registered(False)
        self.write(address, data)
        return True

    def _show_registered(self, waiting: bool) -> None:
        for name in ("registered_instruction", "registered", "async_write_flag"):
            if self.has(name):
                self.put(name, int(waiting))

    def check_write(self, address: int, data: bytes) -> None:
        """Raise AccessError where the family refuses this write (the default: protocol 1.0 rules)."""
        if not data or address < 0 or address + len(data) > len(self.memory):
            raise AccessError(self.access_error)
        for _, reg in self.registers_touched(address, len(data)):
            if not reg.writable:
                raise AccessError(self.access_error)
            if reg.eeprom and self.eeprom_locked():
                raise AccessError(self.access_error)

    def _store(self, address: int, data: bytes) -> None:
        touched = self.registers_touched(address, len(data))
        previous = bytes(self.memory)
        self.memory[address : address + len(data)] = data
        try:
            for name, _ in touched:
                self.on_write(name)
        except AccessError:
            self.memory[:] = previous
            raise

    def _gather(self, address: int, length: int) -> bytes:
        """The bytes a read returns (indirect data is read through its address; see X-series)."""
        return bytes(self.memory[address : address + length])

    def _scatter(self, address: int, data: bytes) -> list[tuple[int, bytes]]:
        """Where a write's bytes land, as (address, bytes) runs (indirect data redirects them)."""
        return [(address, data)]

    # --- what every family does the same way ----------------------------------------------
    def reset_ram(self) -> None:
        """Power-on RAM values (reboot): the family's defaults, torque off, errors cleared, goal = present."""
        self.put_power_on_ram()
        self.hardware_error = 0
        self.pending_write = None
        self._show_registered(False)
        self.backend.set_torque(self.servo_id, False)
        self.backend.set_profile(self.servo_id, None, None)
        self.refresh_present()
        self.put("goal_position", self.encode_position(self.present_position()))

    def factory_reset(self, keep_id: bool, keep_baud: bool) -> None:
        """Every register back to the manual's factory value, optionally keeping ID / Baud Rate."""
        bus_id, baud = self.get("id"), self.get("baud_rate")
        self.memory[:] = bytes(len(self.memory))
        self.put_factory_values()
        if keep_id:
            self.put("id", bus_id)
        if keep_baud:
            self.put("baud_rate", baud)
        self.reset_ram()

    def power_cycle(self) -> None:
        """Power off and on: EEPROM as it is, RAM to its power-on values (Feetech: see its flash)."""
        self.reset_ram()

    def on_write(self, name: str) -> None:
        """React to a written register. Raises AccessError to refuse (the write is then undone)."""
        if name == "torque_enable":
            self.on_torque_write()
        elif name == "goal_position":
            self.on_goal_write()
        elif name in self.speed_registers and self.motion_mode() == "velocity":
            self.command_motion()
        elif name in self.profile_registers and self.motion_mode() == "position":
            self.apply_profile()
        elif name in self.position_map_registers:
            self.put("goal_position", self.encode_position(self.present_position()))
        elif name == "operating_mode":
            self.command_motion()

    def on_torque_write(self) -> None:
        enabled = self.get("torque_enable") != 0
        self.check_torque_switch(enabled)
        if enabled:  # hold where it is: the goal register may hold an old goal
            self.put("goal_position", self.encode_position(self.present_position()))
        self.backend.set_torque(self.servo_id, enabled)
        if enabled:
            self.command_motion()

    def on_goal_write(self) -> None:
        goal = self.goal_ticks()
        self.goals.record(goal)
        low, high = self.goal_range()
        if not low <= goal <= high:
            self.refuse_goal(low, high)
        if self.get("torque_enable") and self.motion_mode() == "position":
            self.backend.set_goal_ticks(self.servo_id, self.shaft_from_register(self.goal_ticks()))

    def refuse_goal(self, low: int, high: int) -> None:
        """A goal past the limits: refused with the family's error (Feetech overrides: clamps)."""
        raise AccessError(self.goal_limit_error)

    def command_motion(self) -> None:
        """Tell the backend what the mode, goal and profile registers ask for (torque on only)."""
        if not self.get("torque_enable"):
            return
        mode = self.motion_mode()
        shaft = self.backend.present_ticks(self.servo_id)
        if mode == "position":
            self.apply_profile()
            self.backend.set_goal_ticks(self.servo_id, self.shaft_from_register(self.goal_ticks()))
        elif mode == "velocity":
            speed = self.commanded_speed_ticks_s()
            self.backend.set_profile(self.servo_id, abs(speed) or None, None)
            self.backend.set_goal_ticks(
                self.servo_id, shaft + (_FAR_TICKS if speed > 0 else -_FAR_TICKS) if speed else shaft
            )
        else:  # a mode the emulator does not model (current, PWM, step): holds still
            self.backend.set_goal_ticks(self.servo_id, shaft)

    def goal_ticks(self) -> int:
        return self.decode_position(self.get("goal_position"))

    def goal_range(self) -> tuple[int, int]:
        """(min, max) of an accepted goal, register ticks: the position limits (unsigned registers)."""
        return self.get("min_position_limit"), self.get("max_position_limit")

    def position_limits(self) -> tuple[int, int]:
        return self.goal_range()

    def present_position(self) -> int:
        return self.register_from_shaft(self.backend.present_ticks(self.servo_id))

    def motion_mode(self) -> str:
        """'position', 'velocity' or 'other' (a mode the emulator holds still in)."""
        return "position"

    def commanded_speed_ticks_s(self) -> float:
        return 0.0

    @property
    def overloaded(self) -> bool:
        return bool(self.hardware_error & self.overload_bit)

    def present_temperature_c(self) -> int:
        """An overloaded motor runs warm; the others sit at room temperature plus a little."""
        return 45 if self.overloaded else 31

    def inject_overload(self) -> None:
        """The arm is blocked: overload error, torque off (what the servo's shutdown does)."""
        self.hardware_error |= self.overload_bit
        self.put("torque_enable", 0)
        self.backend.set_torque(self.servo_id, False)

    # --- what each protocol family defines -----------------------------------------------
    #: Overload is bit 5 in X-series Hardware Error Status, protocol 1.0 and Feetech status bytes alike.
    overload_bit = 1 << 5
    #: Status error for a refused access (read-only register, locked EEPROM, out of the table).
    access_error: int
    #: Status error for a goal past the position limits.
    goal_limit_error: int
    #: Registers whose write changes the motion profile.
    profile_registers: tuple[str, ...]
    #: Registers that command a speed in a velocity mode.
    speed_registers: tuple[str, ...] = ()
    #: Registers that change how shaft ticks map to register ticks.
    position_map_registers: tuple[str, ...] = ()

    @abstractmethod
    def baud_bps(self) -> int:
        """The bit rate the Baud Rate register selects (what this servo listens at)."""

    @classmethod
    @abstractmethod
    def baud_register_rates(cls) -> dict[int, int]:
        """Baud Rate register value -> bit/s, every value the family's manual lists."""

    @abstractmethod
    def factory_values(self) -> dict[str, int]:
        """The manual's factory value of each register that has one (the others stay 0)."""

    def put_factory_values(self) -> None:
        """Every register at its factory value (memory starts zeroed)."""
        for name, value in self.factory_values().items():
            self.put(name, value)

    @abstractmethod
    def put_power_on_ram(self) -> None:
        """The family's power-on values of its RAM registers."""

    @abstractmethod
    def check_torque_switch(self, enabled: bool) -> None:
        """What a hardware error does as torque is switched: refuse torque on (AccessError), or
        clear the error on torque off where the family does."""

    @abstractmethod
    def apply_profile(self) -> None:
        """Send the profile registers' speed (and acceleration) limits to the backend."""

    @abstractmethod
    def eeprom_locked(self) -> bool:
        """True while EEPROM writes are refused (torque on / Lock set)."""

    @abstractmethod
    def refresh_present(self) -> None:
        """Copy the backend's present position/velocity into the table."""

    @abstractmethod
    def status_error(self) -> int:
        """The error byte every status packet carries now."""


def position_in_turn(ticks: int, ticks_per_rev: float, max_ticks: int) -> int:
    """What a single-turn encoder reads for a shaft `ticks` from zero over any number of turns:
    the position within its turn (0 .. max_ticks; a 300-degree servo's dead zone reads max_ticks)."""
    turns = math.floor(ticks / ticks_per_rev)
    return min(max_ticks, round(ticks - turns * ticks_per_rev))


def shaft_in_this_turn(position: int, shaft_ticks: int, ticks_per_rev: float) -> int:
    """The shaft ticks of encoder `position` in the turn the shaft is in now (where a single-turn
    servo goes for a goal: to that angle within its turn, never back over the turns made)."""
    turns = math.floor(shaft_ticks / ticks_per_rev)
    return round(turns * ticks_per_rev) + position


def rev_per_min_to_ticks_s(rpm: float, ticks_per_rev: float) -> float:
    return rpm / 60.0 * ticks_per_rev


class StatusFaultServo(VirtualServo):
    """The families whose fault bits ride in every status packet's error byte (Feetech, Dynamixel
    1.0): a Lock register guards EEPROM, and turning torque off clears the protection state."""

    goal_limit_error = 1 << 1  # angle limit error

    def eeprom_locked(self) -> bool:
        return self.get("lock") != 0

    def status_error(self) -> int:
        return self.hardware_error

    def check_torque_switch(self, enabled: bool) -> None:
        if not enabled:
            self.hardware_error = 0
        elif self.hardware_error:
            self.put("torque_enable", 0)
            raise AccessError(self.hardware_error)


def signed(value: int, bits: int) -> int:
    return value - (1 << bits) if value & (1 << (bits - 1)) else value
