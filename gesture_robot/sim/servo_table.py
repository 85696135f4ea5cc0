"""One emulated servo: its whole control table, access rules, and the registers that act.

Memory is a bytearray laid out as the real control table (`gesture_robot.robot.control_tables`),
filled with the manual's factory values and then with what the robot file sets up (id, baud,
limits, return delay). Reads refresh the present-value registers from the motion backend first;
writes are checked as the family's manual says (read-only registers, EEPROM rules, partial
registers, ranges) and then act: torque, goals, profiles, operating mode, homing offset, drive
mode, indirect addresses. Protocol-specific facts (byte order, sign encoding, units, error codes,
factory values) come from the family's subclass.

Positions: the motion backend moves the *shaft* in ticks (what the encoder reads with no offset,
normal direction). What a client reads and writes is the *register* position:
    X-series:  register = mirror(shaft) + Homing Offset(20) (+ the multi-turn Clear offset),
               mirror(t) = ticks_per_rev - t in reverse mode (Drive Mode(10) bit 0), else t
               (e-Manual: "Present Position = Actual Position + Homing Offset"; the mirror keeps
               the centre at the centre, our choice where the manual gives no formula);
    Feetech:   register = shaft - Offset(31) (LeRobot: "Present_Position = Actual - Homing_Offset").
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

from gesture_robot.description import ServoModel
from gesture_robot.robot import control_tables as ct
from gesture_robot.sim.servo_backend import ServoMotionBackend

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


class VirtualServo(ABC):
    """Control table + rules of one servo. Not thread-safe: the emulator calls it under its lock.

    `servo_id` is the id the robot file gave this servo: the motion backend's key and the name
    tests use, whatever the ID register says later. `bus_id` is the ID register: what it answers to."""

    def __init__(self, servo_id: int, model: ServoModel, backend: ServoMotionBackend, little_endian: bool,
                 table: dict[str, ct.Register], table_size: int, eeprom_end: int):
        self.servo_id = servo_id
        self.model = model
        self.backend = backend
        self.little_endian = little_endian
        self.table = table
        self.memory = bytearray(table_size)
        self.eeprom_end = eeprom_end
        self.goals = GoalLog()
        self.hardware_error = 0
        self.pending_write: tuple[int, bytes] | None = None     # Reg Write waiting for Action
        self._by_address = {reg.address: (name, reg) for name, reg in table.items()}
        self._owner = [-1] * table_size         # byte address -> address of the register holding it
        for reg in table.values():
            for offset in range(reg.size):
                self._owner[reg.address + offset] = reg.address

    # --- raw register access -------------------------------------------------------------
    def has(self, name: str) -> bool:
        return name in self.table

    def get(self, name: str) -> int:
        reg = self.table[name]
        raw = bytes(self.memory[reg.address: reg.address + reg.size])
        return int.from_bytes(raw, "little" if self.little_endian else "big")

    def put(self, name: str, value: int) -> None:
        reg = self.table[name]
        value &= (1 << (8 * reg.size)) - 1
        self.memory[reg.address: reg.address + reg.size] = value.to_bytes(
            reg.size, "little" if self.little_endian else "big")

    def registers_in(self, address: int, length: int) -> list[tuple[str, ct.Register]]:
        """The registers that start inside [address, address + length), in address order."""
        return [self._by_address[a] for a in range(address, address + length) if a in self._by_address]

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

    def registers_touched(self, address: int, length: int) -> list[tuple[str, ct.Register]]:
        """Every register at least one byte of [address, address + length) belongs to."""
        owners = sorted({self._owner[a] for a in range(address, address + length) if self._owner[a] >= 0})
        return [self._by_address[owner] for owner in owners]

    def _store(self, address: int, data: bytes) -> None:
        touched = self.registers_touched(address, len(data))
        previous = bytes(self.memory)
        self.memory[address: address + len(data)] = data
        try:
            for name, _ in touched:
                self.on_write(name)
        except AccessError:
            self.memory[:] = previous
            raise

    def _gather(self, address: int, length: int) -> bytes:
        """The bytes a read returns (indirect data is read through its address; see X-series)."""
        return bytes(self.memory[address: address + length])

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
        if enabled:            # hold where it is: the goal register may hold an old goal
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
            self.backend.set_goal_ticks(self.servo_id, shaft + (_FAR_TICKS if speed > 0 else -_FAR_TICKS)
                                        if speed else shaft)
        else:                  # a mode the emulator does not model (current, PWM, step): holds still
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

    def register_from_shaft(self, ticks: int) -> int:
        return ticks

    def shaft_from_register(self, ticks: int) -> int:
        return ticks

    def encode_position(self, ticks: int) -> int:
        """Ticks -> position register value: unsigned as on protocol 1.0 (others override)."""
        return ticks

    def decode_position(self, raw: int) -> int:
        """Position register value -> ticks (the inverse of `encode_position`)."""
        return raw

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

    @abstractmethod
    def put_factory_values(self) -> None:
        """The manual's factory values of every register (memory starts zeroed)."""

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


def _rev_per_min_to_ticks_s(rpm: float, ticks_per_rev: float) -> float:
    return rpm / 60.0 * ticks_per_rev


class DynamixelServo(VirtualServo):
    """An X-series servo on protocol 2.0 (little-endian, two's complement)."""

    #: Status packet error numbers (e-Manual "Protocol 2.0", Status Packet).
    result_fail = 1
    data_range_error = 4
    data_length_error = 5
    access_error = 7
    goal_limit_error = 6                               # Data Limit Error
    profile_registers = ("profile_velocity", "profile_acceleration")
    speed_registers = ("goal_velocity",)
    position_map_registers = ("homing_offset", "drive_mode")
    firmware_version = 46

    def __init__(self, servo_id: int, model: ServoModel, backend: ServoMotionBackend, return_delay_us: int,
                 baud_value: int | None = None):
        table, size = ct.dynamixel_x_table(model.name)
        super().__init__(servo_id, model, backend, True, table, size, ct.DYNAMIXEL_X_EEPROM_END)
        self.info = ct.DYNAMIXEL_MODEL_INFO.get(model.name)
        self.nominal_voltage_v = self.info.nominal_voltage_v if self.info else 12.0
        self.indirect = ct.dynamixel_x_indirect_layout(model.name)
        self.turn_offset_ticks = 0                     # what Clear (0x10) took off the multi-turn count
        self.put_factory_values()
        # The robot's set-up on top of the factory values.
        self.put("id", servo_id)
        self.put("baud_rate", 3 if baud_value is None else baud_value)
        self.put("return_delay_time", return_delay_us // ct.DYNAMIXEL_RETURN_DELAY_UNIT_US)
        self.put("max_position_limit", model.max_ticks)
        self.put("min_position_limit", model.min_ticks)
        self.reset_ram()

    def put_factory_values(self) -> None:
        """XL330-M288 / X-series e-Manual control table "Initial Value" column."""
        values = {
            "model_number": self.model.model_number, "firmware_version": self.firmware_version,
            "id": 1, "baud_rate": 1, "return_delay_time": 250, "drive_mode": 0,
            "operating_mode": ct.DYNAMIXEL_POSITION_MODE, "secondary_id": 255, "protocol_type": 2,
            "homing_offset": 0, "moving_threshold": 10, "temperature_limit": 70, "max_voltage_limit": 70,
            "min_voltage_limit": 35, "pwm_limit": 885, "current_limit": 1750, "velocity_limit": 445,
            "max_position_limit": self.model.max_ticks, "min_position_limit": self.model.min_ticks,
            "startup_configuration": 0, "pwm_slope": 140, "shutdown": 53,
            "velocity_i_gain": 1600, "velocity_p_gain": 180, "position_p_gain": 400,
        }
        for name, value in values.items():
            self.put(name, value)
        # Indirect Address n points at Indirect Data n by default (e-Manual: 208, 209, ... on XL330).
        for address_start, data_start, count in self.indirect.blocks:
            for k in range(count):
                self.memory[address_start + 2 * k: address_start + 2 * k + 2] = (data_start + k).to_bytes(2, "little")
        self.turn_offset_ticks = 0

    def put_power_on_ram(self) -> None:
        for name in ("torque_enable", "led", "goal_velocity", "profile_acceleration", "profile_velocity"):
            self.put(name, 0)
        self.put("status_return_level", 2)

    def baud_bps(self) -> int:
        return ct.DYNAMIXEL_X_BAUD_RATES.get(self.get("baud_rate"), 57_600)

    def eeprom_locked(self) -> bool:
        return self.get("torque_enable") != 0

    def status_error(self) -> int:
        return ct.DYNAMIXEL_ALERT_BIT if self.hardware_error else 0

    def check_torque_switch(self, enabled: bool) -> None:
        if enabled and self.hardware_error:
            self.put("torque_enable", 0)               # a servo in shutdown refuses torque until rebooted
            raise AccessError(self.access_error)

    def check_write(self, address: int, data: bytes) -> None:
        """Protocol 2.0 write checks (e-Manual "Protocol 2.0", Status Packet errors): outside the
        table or read-only -> Access Error (7); EEPROM while torque is on -> Access Error; fewer
        bytes than a multi-byte register holds -> Data Length Error (5); ID, Baud Rate or
        Operating Mode to a value the manual does not list -> Data Range Error (4)."""
        end = address + len(data)
        if not data or address < 0 or end > len(self.memory):
            raise AccessError(self.access_error)
        first_owner, last_owner = self._owner[address], self._owner[end - 1]
        if first_owner >= 0 and first_owner != address:
            raise AccessError(self.data_length_error)      # starts inside a register
        if last_owner >= 0 and last_owner + self._by_address[last_owner][1].size > end:
            raise AccessError(self.data_length_error)      # ends inside a register
        for name, reg in self.registers_in(address, len(data)):
            if not reg.writable:
                raise AccessError(self.access_error)
            if reg.eeprom and self.eeprom_locked():
                raise AccessError(self.access_error)
            value = int.from_bytes(data[reg.address - address: reg.address - address + reg.size], "little")
            if not self._in_range(name, value):
                raise AccessError(self.data_range_error)

    def _in_range(self, name: str, value: int) -> bool:
        if name == "id":
            return value <= 252
        if name == "baud_rate":
            return value in ct.DYNAMIXEL_X_BAUD_RATES and (value != 7 or "430" in self.model.name)
        if name == "operating_mode":
            return value in (0, 1, 3, 4, 5, 16)
        return True

    # --- indirection -------------------------------------------------------------------------
    def _indirect_target(self, address: int) -> int | None:
        pointer = self.indirect.target_address_register(address)
        if pointer is None:
            return None
        return int.from_bytes(self.memory[pointer: pointer + 2], "little")

    def _gather(self, address: int, length: int) -> bytes:
        out = bytearray()
        for a in range(address, address + length):
            target = self._indirect_target(a)
            out.append(self.memory[target] if target is not None and target < len(self.memory) else self.memory[a])
        return bytes(out)

    def _scatter(self, address: int, data: bytes) -> list[tuple[int, bytes]]:
        """Indirect data bytes are written to where their Indirect Address points; consecutive
        targets make one run, so a 4-byte goal through four indirect bytes is one goal write."""
        runs: list[tuple[int, bytearray]] = []
        for offset, byte in enumerate(data):
            a = address + offset
            target = self._indirect_target(a)
            target = a if target is None else target
            if runs and runs[-1][0] + len(runs[-1][1]) == target:
                runs[-1][1].append(byte)
            else:
                runs.append((target, bytearray([byte])))
        return [(start, bytes(chunk)) for start, chunk in runs]

    # --- positions ---------------------------------------------------------------------------
    def encode_position(self, ticks: int) -> int:
        return ticks & 0xFFFF_FFFF

    def decode_position(self, raw: int) -> int:
        return _signed(raw, 32)

    def _reverse(self) -> bool:
        return bool(self.get("drive_mode") & 1)

    def register_from_shaft(self, ticks: int) -> int:
        turned = int(self.model.ticks_per_rev) - ticks if self._reverse() else ticks
        return turned + _signed(self.get("homing_offset"), 32) + self.turn_offset_ticks

    def shaft_from_register(self, ticks: int) -> int:
        turned = ticks - _signed(self.get("homing_offset"), 32) - self.turn_offset_ticks
        return int(self.model.ticks_per_rev) - turned if self._reverse() else turned

    def motion_mode(self) -> str:
        mode = self.get("operating_mode")
        if mode in (ct.DYNAMIXEL_POSITION_MODE, ct.DYNAMIXEL_EXTENDED_POSITION_MODE,
                    ct.DYNAMIXEL_CURRENT_BASED_POSITION_MODE):
            return "position"
        return "velocity" if mode == ct.DYNAMIXEL_VELOCITY_MODE else "other"

    def goal_range(self) -> tuple[int, int]:
        """Position mode: the position limits; extended / current-based position: +-1,048,575
        (e-Manual Goal Position(116): the limits are not used in the multi-turn modes)."""
        if self.get("operating_mode") == ct.DYNAMIXEL_POSITION_MODE:
            return self.position_limits()
        return -ct.DYNAMIXEL_EXTENDED_POSITION_RANGE, ct.DYNAMIXEL_EXTENDED_POSITION_RANGE

    def position_limits(self) -> tuple[int, int]:
        return _signed(self.get("min_position_limit"), 32), _signed(self.get("max_position_limit"), 32)

    def commanded_speed_ticks_s(self) -> float:
        """Goal Velocity(104), capped by Velocity Limit(44), in shaft ticks/s (reverse flips it)."""
        limit = self.get("velocity_limit")
        velocity = max(-limit, min(limit, _signed(self.get("goal_velocity"), 32)))
        speed = _rev_per_min_to_ticks_s(velocity * ct.DYNAMIXEL_VELOCITY_UNIT_RPM, self.model.ticks_per_rev)
        return -speed if self._reverse() else speed

    def clear_multi_turn(self) -> None:
        """Clear (0x10): Present Position back inside one turn (0 .. ticks_per_rev - 1)."""
        present = self.present_position()
        self.turn_offset_ticks -= (present // int(self.model.ticks_per_rev)) * int(self.model.ticks_per_rev)
        self.put("goal_position", self.encode_position(self.present_position()))
        self.command_motion()

    def apply_profile(self) -> None:
        velocity = self.get("profile_velocity") * ct.DYNAMIXEL_VELOCITY_UNIT_RPM
        acceleration = self.get("profile_acceleration") * ct.DYNAMIXEL_ACCELERATION_UNIT_RPM2 / 60.0
        ticks = self.model.ticks_per_rev
        self.backend.set_profile(self.servo_id, _rev_per_min_to_ticks_s(velocity, ticks) or None,
                                 _rev_per_min_to_ticks_s(acceleration, ticks) or None)

    def refresh_present(self) -> None:
        velocity_ticks_s = self.backend.present_velocity_ticks(self.servo_id)
        self.put("present_position", self.encode_position(self.present_position()))
        rpm = velocity_ticks_s / self.model.ticks_per_rev * 60.0 * (-1 if self._reverse() else 1)
        self.put("present_velocity", int(round(rpm / ct.DYNAMIXEL_VELOCITY_UNIT_RPM)))
        self.put("moving", int(velocity_ticks_s != 0))
        self.put("present_input_voltage", int(round(self.nominal_voltage_v * 10)))
        self.put("present_temperature", self.present_temperature_c())
        info = self.info
        stall_current = int(info.rated_current_ma / info.current_unit_ma) if info else 0
        self.put("present_current", stall_current if self.overloaded else 0)
        self.put("hardware_error_status", self.hardware_error)


class StatusFaultServo(VirtualServo):
    """The families whose fault bits ride in every status packet's error byte (Feetech, Dynamixel
    1.0): a Lock register guards EEPROM, and turning torque off clears the protection state."""

    goal_limit_error = 1 << 1                          # angle limit error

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


class FeetechServo(StatusFaultServo):
    """An STS (little-endian) or SCS (big-endian) servo; sign-magnitude signed values.

    Feetech's status byte has no access or instruction bit (SDK ERRBIT_*: voltage, angle/sensor,
    overheat, overcurrent, overload): a refused write is answered with the fault bits only and
    changes nothing; a goal past the angle limits is clamped to them (the servo stops at its
    limit). Lock(55) = 1 does not refuse EEPROM writes: they take effect but are not saved to
    flash, so a power cycle brings the saved values back (memory table: "Lock flag: 0 = writes
    to EEPROM are saved, 1 = not saved")."""

    access_error = 0
    profile_registers = ("goal_speed", "acceleration")
    speed_registers = ("goal_speed",)
    position_map_registers = ("offset",)

    def __init__(self, servo_id: int, model: ServoModel, backend: ServoMotionBackend, return_delay_us: int,
                 baud_value: int | None = None):
        end = int(model.protocol_version)
        table = ct.feetech_table(end)
        size = ct.FEETECH_STS_TABLE_SIZE if end == 0 else ct.FEETECH_SCS_TABLE_SIZE
        super().__init__(servo_id, model, backend, end == 0, table, size, ct.FEETECH_EEPROM_END)
        self.sts = end == 0
        #: Goal writes switch torque on until torque was explicitly written (see `on_goal_write`).
        self.torque_ever_written = False
        self.put_factory_values()
        self.put("id", servo_id)
        self.put("baud_rate", 0 if baud_value is None else baud_value)
        self.put("return_delay_time", return_delay_us // ct.FEETECH_RETURN_DELAY_UNIT_US)
        self.put("min_position_limit", model.min_ticks)
        self.put("max_position_limit", model.max_ticks)
        self.flash = bytes(self.memory[: self.eeprom_end])     # what survives a power cycle
        self.reset_ram()

    def put_factory_values(self) -> None:
        """STS3215 / SCS0009 factory values (Feetech memory tables; ID 1, 1 Mbps, answer all)."""
        values = {"firmware_major": 3, "firmware_minor": 10, "model_number": self.model.model_number,
                  "id": 1, "baud_rate": 0, "return_delay_time": 0, "status_return_level": 1,
                  "min_position_limit": self.model.min_ticks, "max_position_limit": self.model.max_ticks,
                  "max_temperature_limit": 70, "max_voltage_limit": 80 if self.sts else 90,
                  "min_voltage_limit": 40, "max_torque_limit": 1000, "p_coefficient": 32,
                  "d_coefficient": 32, "i_coefficient": 0, "cw_dead_zone": 1, "ccw_dead_zone": 1}
        if self.sts:
            values.update({"protection_current": 500, "angular_resolution": 1, "offset": 0, "operating_mode": 0,
                           "protective_torque": 20, "protection_time": 200, "overload_torque": 80,
                           "velocity_p_coefficient": 10, "over_current_protection_time": 200,
                           "velocity_i_coefficient": 200, "moving_velocity_threshold": 1, "dts_ms": 20,
                           "velocity_unit_factor": 1, "maximum_velocity_limit": 254,
                           "maximum_acceleration": 254, "acceleration_multiplier": 1})
        for name, value in values.items():
            self.put(name, value)
        self.flash = bytes(self.memory[: self.eeprom_end])

    def put_power_on_ram(self) -> None:
        self.put("torque_enable", 0)
        self.put("goal_speed", 0)
        if self.sts:
            self.put("acceleration", 0)
            self.put("torque_limit", 1000)
        self.put("lock", 1)
        self.torque_ever_written = False

    def factory_reset(self, keep_id: bool, keep_baud: bool) -> None:
        super().factory_reset(keep_id, keep_baud)
        self.flash = bytes(self.memory[: self.eeprom_end])

    def power_cycle(self) -> None:
        """Power off and on: EEPROM back to what flash holds, RAM to its power-on values."""
        self.memory[: self.eeprom_end] = self.flash
        self.reset_ram()

    def baud_bps(self) -> int:
        return ct.FEETECH_BAUD_RATES.get(self.get("baud_rate"), 1_000_000)

    def read(self, address: int, length: int) -> bytes:
        """Bytes past the documented table read as 0: a Feetech status has no error bit to refuse a
        read with, and an empty reply would break the SDKs' byte unpacking."""
        if length <= 0 or address < 0:
            raise AccessError(self.access_error)
        inside = max(0, min(length, len(self.memory) - address))
        data = super().read(address, inside) if inside else b""
        return data + bytes(length - inside)

    def eeprom_locked(self) -> bool:
        return False                  # Lock only stops saving to flash (see the class docstring)

    def _store(self, address: int, data: bytes) -> None:
        super()._store(address, data)
        if address < self.eeprom_end and self.get("lock") == 0:
            self.flash = bytes(self.memory[: self.eeprom_end])

    def on_write(self, name: str) -> None:
        if name == "lock" and self.get("lock") == 0:
            self.flash = bytes(self.memory[: self.eeprom_end])   # unlocking saves nothing yet
        super().on_write(name)

    def on_torque_write(self) -> None:
        self.torque_ever_written = True
        if self.sts and self.get("torque_enable") == ct.FEETECH_RECENTRE_TORQUE_VALUE:
            self._recentre()
            return
        super().on_torque_write()

    def _recentre(self) -> None:
        """Torque_Enable = 128: Offset(31) set so the present position reads 2048; torque stays off;
        the offset is calibration, saved to flash."""
        shaft = self.backend.present_ticks(self.servo_id)
        self.put("offset", ct.to_sign_magnitude(shaft - ct.FEETECH_CENTRE_STEPS, ct.FEETECH_OFFSET_SIGN_BIT))
        self.put("torque_enable", 0)
        self.backend.set_torque(self.servo_id, False)
        self.flash = self.flash[:31] + bytes(self.memory[31:33]) + self.flash[33:]
        self.put("goal_position", self.encode_position(self.present_position()))

    def on_goal_write(self) -> None:
        """Feetech's own examples (SCServo WritePos.ino: `WritePosEx` without `EnableTorque`) expect a
        goal to move a servo whose torque was never switched: such a goal switches torque on."""
        if not self.get("torque_enable") and not self.torque_ever_written and self.motion_mode() == "position":
            self.put("torque_enable", 1)
            self.backend.set_torque(self.servo_id, True)
            self.apply_profile()
        super().on_goal_write()

    def refuse_goal(self, low: int, high: int) -> None:
        self.put("goal_position", self.encode_position(max(low, min(high, self.goal_ticks()))))

    def encode_position(self, ticks: int) -> int:
        return ct.to_sign_magnitude(ticks, ct.FEETECH_POSITION_SIGN_BIT)

    def decode_position(self, raw: int) -> int:
        return ct.from_sign_magnitude(raw, ct.FEETECH_POSITION_SIGN_BIT)

    def _offset(self) -> int:
        return ct.from_sign_magnitude(self.get("offset"), ct.FEETECH_OFFSET_SIGN_BIT) if self.sts else 0

    def register_from_shaft(self, ticks: int) -> int:
        return ticks - self._offset()

    def shaft_from_register(self, ticks: int) -> int:
        return ticks + self._offset()

    def motion_mode(self) -> str:
        if not self.sts:
            return "position"
        mode = self.get("operating_mode")
        return {ct.FEETECH_POSITION_MODE: "position", ct.FEETECH_WHEEL_MODE: "velocity"}.get(mode, "other")

    def commanded_speed_ticks_s(self) -> float:
        """Wheel mode: Goal_Speed(46), sign-magnitude, steps/s."""
        return ct.from_sign_magnitude(self.get("goal_speed"), ct.FEETECH_POSITION_SIGN_BIT) \
            * ct.FEETECH_STS_SPEED_UNIT_STEPS_S

    def apply_profile(self) -> None:
        speed = ct.from_sign_magnitude(self.get("goal_speed"), ct.FEETECH_POSITION_SIGN_BIT)
        acceleration = self.get("acceleration") if self.sts else 0
        self.backend.set_profile(self.servo_id,
                                 abs(speed) * ct.FEETECH_STS_SPEED_UNIT_STEPS_S or None,
                                 acceleration * ct.FEETECH_STS_ACCELERATION_UNIT_STEPS_S2 or None)

    def refresh_present(self) -> None:
        velocity = self.backend.present_velocity_ticks(self.servo_id)
        self.put("present_position", self.encode_position(self.present_position()))
        self.put("present_speed", ct.to_sign_magnitude(velocity, ct.FEETECH_POSITION_SIGN_BIT))
        self.put("present_load", ct.FEETECH_LOAD_FULL_SCALE if self.overloaded else 0)
        self.put("present_voltage", 74 if self.sts else 60)   # 0.1 V: 7.4 V pack / 6 V
        self.put("present_temperature", self.present_temperature_c())
        self.put("moving", int(velocity != 0))
        self.put("status", self.hardware_error)


class DynamixelP1Servo(StatusFaultServo):
    """An AX-12A or MX-28 on protocol 1.0 (little-endian, unsigned positions), each with its own table."""

    access_error = 1 << 3                              # range error
    instruction_error = 1 << 6
    profile_registers = ("moving_speed",)
    speed_registers = ("moving_speed",)

    def __init__(self, servo_id: int, model: ServoModel, backend: ServoMotionBackend, return_delay_us: int,
                 baud_value: int | None = None):
        table, size = ct.dynamixel_p1_table(model.name)
        super().__init__(servo_id, model, backend, True, table, size, ct.DYNAMIXEL_P1_EEPROM_END)
        self.mx = model.name.startswith("MX")
        self.put_factory_values()
        self.put("id", servo_id)
        self.put("baud_rate", 1 if baud_value is None else baud_value)
        self.put("return_delay_time", return_delay_us // ct.DYNAMIXEL_RETURN_DELAY_UNIT_US)
        self.put("min_position_limit", model.min_ticks)
        self.put("max_position_limit", model.max_ticks)
        self.reset_ram()

    def put_factory_values(self) -> None:
        """e-Manual AX-12A / MX-28 (Protocol 1.0) "Initial Value" columns."""
        values = {"model_number": self.model.model_number, "firmware_version": 24, "id": 1,
                  "return_delay_time": 250, "min_position_limit": self.model.min_ticks,
                  "max_position_limit": self.model.max_ticks, "min_voltage_limit": 60,
                  "max_torque": 1023, "status_return_level": 2, "alarm_led": 36, "shutdown": 36}
        if self.mx:
            values.update({"baud_rate": 34, "temperature_limit": 80, "max_voltage_limit": 160,
                           "resolution_divider": 1, "p_gain": 32})
        else:
            values.update({"baud_rate": 1, "temperature_limit": 70, "max_voltage_limit": 140,
                           "cw_compliance_margin": 1, "ccw_compliance_margin": 1, "cw_compliance_slope": 32,
                           "ccw_compliance_slope": 32, "punch": 32})
        for name, value in values.items():
            self.put(name, value)

    def put_power_on_ram(self) -> None:
        for name in ("torque_enable", "led", "moving_speed", "lock"):
            self.put(name, 0)
        self.put("torque_limit", self.get("max_torque"))

    def baud_bps(self) -> int:
        return ct.dynamixel_p1_baud_bps(self.get("baud_rate"))

    def motion_mode(self) -> str:
        """Wheel mode when both angle limits are 0 (e-Manual AX-12A / MX-28 "CW/CCW Angle Limit")."""
        wheel = self.get("min_position_limit") == 0 and self.get("max_position_limit") == 0
        return "velocity" if wheel else "position"

    def on_write(self, name: str) -> None:
        super().on_write(name)
        if name in ("min_position_limit", "max_position_limit"):
            self.command_motion()

    def _speed_unit_rpm(self) -> float:
        return 0.114 if self.mx else ct.DYNAMIXEL_P1_SPEED_UNIT_RPM    # Moving Speed(32) unit

    def commanded_speed_ticks_s(self) -> float:
        """Wheel mode: Moving Speed(32) 0..1023 one way, 1024..2047 (bit 10 set) the other."""
        speed = ct.from_sign_magnitude(self.get("moving_speed") & 0x7FF, ct.DYNAMIXEL_P1_LOAD_SIGN_BIT)
        return _rev_per_min_to_ticks_s(speed * self._speed_unit_rpm(), self.model.ticks_per_rev)

    def apply_profile(self) -> None:
        rpm = self.get("moving_speed") * self._speed_unit_rpm()
        self.backend.set_profile(self.servo_id, _rev_per_min_to_ticks_s(rpm, self.model.ticks_per_rev) or None,
                                 None)

    def refresh_present(self) -> None:
        velocity = self.backend.present_velocity_ticks(self.servo_id)
        self.put("present_position", self.present_position())
        rpm = velocity / self.model.ticks_per_rev * 60.0
        self.put("present_speed", ct.to_sign_magnitude(int(round(rpm / ct.DYNAMIXEL_P1_SPEED_UNIT_RPM)),
                                                       ct.DYNAMIXEL_P1_LOAD_SIGN_BIT))
        self.put("present_load", ct.DYNAMIXEL_P1_LOAD_FULL_SCALE if self.overloaded else 0)
        self.put("present_voltage", 120)               # 0.1 V: a 12 V supply
        self.put("present_temperature", self.present_temperature_c())
        self.put("moving", int(velocity != 0))


def _signed(value: int, bits: int) -> int:
    return value - (1 << bits) if value & (1 << (bits - 1)) else value
