"""One emulated servo: its control table memory, access rules and the hooks into its motion.

Memory is a bytearray laid out as the real control table (`gesture_robot.robot.control_tables`).
Reads refresh the present-value registers from the motion backend first; writes check access
(read-only registers, EEPROM locked while torque is on / Lock is set) and the goal position
limits, then forward torque, goal and profile changes to the backend. Protocol-specific facts
(byte order, sign encoding, units, error codes) come from the family's subclass.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

from gesture_robot.description import ServoModel
from gesture_robot.robot import control_tables as ct
from gesture_robot.sim.servo_backend import ServoMotionBackend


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
    """Control table + rules of one servo. Not thread-safe: the emulator calls it under its lock."""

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
        self._by_address = {reg.address: (name, reg) for name, reg in table.items()}

    # --- raw register access -------------------------------------------------------------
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
        return [(name, reg) for addr, (name, reg) in self._by_address.items()
                if address <= addr and addr + reg.size <= address + length]

    # --- what the protocols call ---------------------------------------------------------
    def read(self, address: int, length: int) -> bytes:
        if length <= 0 or address < 0 or address + length > len(self.memory):
            raise AccessError(self.access_error)
        self.refresh_present()
        return bytes(self.memory[address: address + length])

    def write(self, address: int, data: bytes) -> None:
        if not data or address < 0 or address + len(data) > len(self.memory):
            raise AccessError(self.access_error)
        touched = self.registers_in(address, len(data))
        for name, reg in touched:
            if not reg.writable:
                raise AccessError(self.access_error)
            if reg.eeprom and self.eeprom_locked():
                raise AccessError(self.access_error)
        previous = bytes(self.memory)
        self.memory[address: address + len(data)] = data
        try:
            for name, _ in touched:
                self.on_write(name)
        except AccessError:
            self.memory[:] = previous
            raise

    # --- what every family does the same way ----------------------------------------------
    def reset_ram(self) -> None:
        """Power-on RAM values (reboot): the family's defaults, torque off, errors cleared, goal = present."""
        self.put_power_on_ram()
        self.hardware_error = 0
        self.backend.set_torque(self.servo_id, False)
        self.backend.set_profile(self.servo_id, None, None)
        self.refresh_present()
        self.put("goal_position", self.get("present_position"))

    def on_write(self, name: str) -> None:
        """React to a written register (torque, goal, profile). Raises AccessError to refuse."""
        if name == "torque_enable":
            enabled = self.get("torque_enable") != 0
            self.check_torque_switch(enabled)
            if enabled:        # hold where it is: the goal register may hold an old goal
                self.put("goal_position", self.encode_position(self.backend.present_ticks(self.servo_id)))
            self.backend.set_torque(self.servo_id, enabled)
            if enabled:
                self.backend.set_goal_ticks(self.servo_id, self.goal_ticks())
        elif name == "goal_position":
            goal = self.goal_ticks()
            self.goals.record(goal)
            low, high = self.position_limits()
            if not low <= goal <= high:
                raise AccessError(self.goal_limit_error)     # the goal is not applied
            if self.get("torque_enable"):
                self.backend.set_goal_ticks(self.servo_id, goal)
        elif name in self.profile_registers:
            self.apply_profile()

    def goal_ticks(self) -> int:
        return self.decode_position(self.get("goal_position"))

    def position_limits(self) -> tuple[int, int]:
        """(min, max) Position Limit in ticks: unsigned registers (X-series overrides: signed)."""
        return self.get("min_position_limit"), self.get("max_position_limit")

    def encode_position(self, ticks: int) -> int:
        """Ticks -> position register value: unsigned as on protocol 1.0 (others override)."""
        return ticks

    def decode_position(self, raw: int) -> int:
        """Position register value -> ticks (the inverse of `encode_position`)."""
        return raw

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
    #: Registers whose write changes the motion profile (`apply_profile`).
    profile_registers: tuple[str, ...]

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


def _rev_per_min_to_ticks_s(rpm: float, ticks_per_rev: int) -> float:
    return rpm / 60.0 * ticks_per_rev


class DynamixelServo(VirtualServo):
    """An X-series servo on protocol 2.0 (little-endian, two's complement)."""

    access_error = 7
    goal_limit_error = 6                               # Data Limit Error
    profile_registers = ("profile_velocity", "profile_acceleration")

    def __init__(self, servo_id: int, model: ServoModel, backend: ServoMotionBackend, return_delay_us: int):
        super().__init__(servo_id, model, backend, True, ct.DYNAMIXEL_X_TABLE, ct.DYNAMIXEL_X_TABLE_SIZE,
                         ct.DYNAMIXEL_X_EEPROM_END)
        self.info = ct.DYNAMIXEL_MODEL_INFO.get(model.name)
        self.nominal_voltage_v = self.info.nominal_voltage_v if self.info else 12.0
        self.put("model_number", model.model_number)
        self.put("firmware_version", 46)
        self.put("id", servo_id)
        self.put("baud_rate", 3)                       # 1 Mbps
        self.put("return_delay_time", return_delay_us // ct.DYNAMIXEL_RETURN_DELAY_UNIT_US)
        self.put("operating_mode", ct.DYNAMIXEL_POSITION_MODE)
        self.put("protocol_type", 2)
        self.put("temperature_limit", 70)
        self.put("max_voltage_limit", 70)
        self.put("min_voltage_limit", 35)
        self.put("velocity_limit", 445)
        self.put("max_position_limit", model.max_ticks)
        self.put("min_position_limit", model.min_ticks)
        self.put("shutdown", 0b110100)                 # overload, electrical shock, overheating
        self.reset_ram()

    def put_power_on_ram(self) -> None:
        for name in ("torque_enable", "led", "goal_velocity", "profile_acceleration", "profile_velocity"):
            self.put(name, 0)
        self.put("status_return_level", 2)

    def eeprom_locked(self) -> bool:
        return self.get("torque_enable") != 0

    def status_error(self) -> int:
        return ct.DYNAMIXEL_ALERT_BIT if self.hardware_error else 0

    def check_torque_switch(self, enabled: bool) -> None:
        if enabled and self.hardware_error:
            self.put("torque_enable", 0)               # a servo in shutdown refuses torque until rebooted
            raise AccessError(self.access_error)

    def encode_position(self, ticks: int) -> int:
        return ticks & 0xFFFF_FFFF

    def decode_position(self, raw: int) -> int:
        return _signed(raw, 32)

    def position_limits(self) -> tuple[int, int]:
        return _signed(self.get("min_position_limit"), 32), _signed(self.get("max_position_limit"), 32)

    def apply_profile(self) -> None:
        velocity = self.get("profile_velocity") * ct.DYNAMIXEL_VELOCITY_UNIT_RPM
        acceleration = self.get("profile_acceleration") * ct.DYNAMIXEL_ACCELERATION_UNIT_RPM2 / 60.0
        ticks = self.model.ticks_per_rev
        self.backend.set_profile(self.servo_id, _rev_per_min_to_ticks_s(velocity, ticks) or None,
                                 _rev_per_min_to_ticks_s(acceleration, ticks) or None)

    def refresh_present(self) -> None:
        ticks = self.backend.present_ticks(self.servo_id)
        velocity_ticks_s = self.backend.present_velocity_ticks(self.servo_id)
        self.put("present_position", ticks)
        rpm = velocity_ticks_s / self.model.ticks_per_rev * 60.0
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
    """An STS (little-endian) or SCS (big-endian) servo; sign-magnitude signed values."""

    access_error = 1 << 1        # Feetech has no access error; the nearest bit is the angle/command error
    profile_registers = ("goal_speed", "acceleration")

    def __init__(self, servo_id: int, model: ServoModel, backend: ServoMotionBackend, return_delay_us: int):
        end = int(model.protocol_version)
        table = ct.feetech_table(end)
        size = ct.FEETECH_STS_TABLE_SIZE if end == 0 else ct.FEETECH_SCS_TABLE_SIZE
        super().__init__(servo_id, model, backend, end == 0, table, size, ct.FEETECH_EEPROM_END)
        self.sts = end == 0
        self.put("firmware_major", 3)
        self.put("firmware_minor", 10)
        self.put("model_number", model.model_number)
        self.put("id", servo_id)
        self.put("return_delay_time", return_delay_us // ct.FEETECH_RETURN_DELAY_UNIT_US)
        self.put("status_return_level", 1)
        self.put("min_position_limit", model.min_ticks)
        self.put("max_position_limit", model.max_ticks)
        self.put("max_temperature_limit", 70)
        self.put("max_torque_limit", 1000)
        self.reset_ram()

    def put_power_on_ram(self) -> None:
        self.put("torque_enable", 0)
        self.put("goal_speed", 0)
        if self.sts:
            self.put("acceleration", 0)
        self.put("lock", 1)

    def encode_position(self, ticks: int) -> int:
        return ct.to_sign_magnitude(ticks, ct.FEETECH_POSITION_SIGN_BIT)

    def decode_position(self, raw: int) -> int:
        return ct.from_sign_magnitude(raw, ct.FEETECH_POSITION_SIGN_BIT)

    def apply_profile(self) -> None:
        speed = ct.from_sign_magnitude(self.get("goal_speed"), ct.FEETECH_POSITION_SIGN_BIT)
        acceleration = self.get("acceleration") if self.sts else 0
        self.backend.set_profile(self.servo_id,
                                 abs(speed) * ct.FEETECH_STS_SPEED_UNIT_STEPS_S or None,
                                 acceleration * ct.FEETECH_STS_ACCELERATION_UNIT_STEPS_S2 or None)

    def refresh_present(self) -> None:
        ticks = self.backend.present_ticks(self.servo_id)
        velocity = self.backend.present_velocity_ticks(self.servo_id)
        self.put("present_position", self.encode_position(ticks))
        self.put("present_speed", ct.to_sign_magnitude(velocity, ct.FEETECH_POSITION_SIGN_BIT))
        self.put("present_load", ct.FEETECH_LOAD_FULL_SCALE if self.overloaded else 0)
        self.put("present_voltage", 74 if self.sts else 60)   # 0.1 V: 7.4 V pack / 6 V
        self.put("present_temperature", self.present_temperature_c())
        self.put("moving", int(velocity != 0))
        if self.sts:
            self.put("status", self.hardware_error)


class DynamixelP1Servo(StatusFaultServo):
    """An AX/MX servo on protocol 1.0 (little-endian, unsigned positions)."""

    access_error = 1 << 3                              # range error
    profile_registers = ("moving_speed",)

    def __init__(self, servo_id: int, model: ServoModel, backend: ServoMotionBackend, return_delay_us: int):
        super().__init__(servo_id, model, backend, True, ct.DYNAMIXEL_P1_TABLE, ct.DYNAMIXEL_P1_TABLE_SIZE,
                         ct.DYNAMIXEL_P1_EEPROM_END)
        self.put("model_number", model.model_number)
        self.put("firmware_version", 24)
        self.put("id", servo_id)
        self.put("baud_rate", 1)                       # 1 Mbps
        self.put("return_delay_time", return_delay_us // ct.DYNAMIXEL_RETURN_DELAY_UNIT_US)
        self.put("min_position_limit", model.min_ticks)
        self.put("max_position_limit", model.max_ticks)
        self.put("temperature_limit", 70)
        self.put("min_voltage_limit", 60)
        self.put("max_voltage_limit", 140)
        self.put("max_torque", 1023)
        self.put("status_return_level", 2)
        self.put("shutdown", 0b0010_0100)              # overload, overheating
        self.reset_ram()

    def put_power_on_ram(self) -> None:
        for name in ("torque_enable", "led", "moving_speed", "lock"):
            self.put(name, 0)
        self.put("torque_limit", 1023)

    def apply_profile(self) -> None:
        rpm = self.get("moving_speed") * ct.DYNAMIXEL_P1_SPEED_UNIT_RPM
        self.backend.set_profile(self.servo_id, _rev_per_min_to_ticks_s(rpm, self.model.ticks_per_rev) or None,
                                 None)

    def refresh_present(self) -> None:
        ticks = self.backend.present_ticks(self.servo_id)
        velocity = self.backend.present_velocity_ticks(self.servo_id)
        self.put("present_position", ticks)
        rpm = velocity / self.model.ticks_per_rev * 60.0
        self.put("present_speed", ct.to_sign_magnitude(int(round(rpm / ct.DYNAMIXEL_P1_SPEED_UNIT_RPM)),
                                                       ct.DYNAMIXEL_P1_LOAD_SIGN_BIT))
        self.put("present_load", ct.DYNAMIXEL_P1_LOAD_FULL_SCALE if self.overloaded else 0)
        self.put("present_voltage", 120)               # 0.1 V: a 12 V supply
        self.put("present_temperature", self.present_temperature_c())
        self.put("moving", int(velocity != 0))


def _signed(value: int, bits: int) -> int:
    return value - (1 << bits) if value & (1 << (bits - 1)) else value
