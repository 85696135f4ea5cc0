"""Dynamixel AX-12A / MX-28 on protocol 1.0: their control tables' rules, factory values and wheel mode."""

from __future__ import annotations

from gesture_robot.description import ServoModel
from gesture_robot.robot import control_tables as ct
from gesture_robot.sim.servo_table import (
    AccessError,
    StatusFaultServo,
    position_in_turn,
    rev_per_min_to_ticks_s,
    shaft_in_this_turn,
    signed,
)

#: Register -> (min, max) of a write (e-Manual AX-12A and MX-28 (Protocol 1.0) control tables):
#: a value outside earns the Range Error bit and changes nothing. Lock(47) cannot be cleared by a
#: write ("If Lock is set to 1, the power must be turned off and then turned on again").
_RANGES = {
    "id": (0, 253),
    "baud_rate": (0, 254),
    "return_delay_time": (0, 254),
    "status_return_level": (0, 2),
    "torque_enable": (0, 1),
    "led": (0, 1),
    "max_torque": (0, 1023),
    "torque_limit": (0, 1023),
    "moving_speed": (0, 2047),
    "alarm_led": (0, 127),
    "shutdown": (0, 127),
    "lock": (0, 1),
    "goal_acceleration": (0, 254),
}
#: MX-28 multi-turn mode (both angle limits 4095): goals and positions -28,672 .. 28,672
#: (e-Manual MX-28 "CW/CCW Angle Limit" and "Goal Position"), as 16-bit two's complement.
MX_MULTI_TURN_LIMIT_TICKS = 4095
MX_MULTI_TURN_RANGE = 28_672


class DynamixelP1Servo(StatusFaultServo):
    """An AX-12A or MX-28 on protocol 1.0 (little-endian, unsigned positions), each with its own table.

    The encoder reads one turn: what the shaft did over several turns (wheel mode) reads as the
    position within the turn, and a goal takes the shaft to that angle in its present turn; the
    MX-28's multi-turn mode counts turns instead."""

    access_error = 1 << 3  # range error
    instruction_error = 1 << 6
    profile_registers = ("moving_speed", "goal_acceleration")  # the second: MX-28 only
    speed_registers = ("moving_speed",)

    default_baud_value = 1
    return_delay_unit_us = ct.DYNAMIXEL_RETURN_DELAY_UNIT_US

    @classmethod
    def memory_layout(cls, model: ServoModel) -> tuple[bool, dict[str, ct.Register], int, int]:
        table, size = ct.dynamixel_p1_table(model.name)
        return True, table, size, ct.DYNAMIXEL_P1_EEPROM_END

    def take_model(self, model: ServoModel) -> None:
        self.mx = model.name.startswith("MX")

    def factory_values(self) -> dict[str, int]:
        """e-Manual AX-12A / MX-28 (Protocol 1.0) "Initial Value" columns."""
        values = {
            "model_number": self.model.model_number,
            "firmware_version": 24,
            "id": 1,
            "return_delay_time": 250,
            "min_position_limit": self.model.min_ticks,
            "max_position_limit": self.model.max_ticks,
            "min_voltage_limit": 60,
            "max_torque": 1023,
            "status_return_level": 2,
            "alarm_led": 36,
            "shutdown": 36,
        }
        if self.mx:
            values.update(
                {
                    "baud_rate": 34,
                    "temperature_limit": 80,
                    "max_voltage_limit": 160,
                    "resolution_divider": 1,
                    "p_gain": 32,
                }
            )
        else:
            values.update(
                {
                    "baud_rate": 1,
                    "temperature_limit": 70,
                    "max_voltage_limit": 140,
                    "cw_compliance_margin": 1,
                    "ccw_compliance_margin": 1,
                    "cw_compliance_slope": 32,
                    "ccw_compliance_slope": 32,
                    "punch": 32,
                }
            )
        return values

    def put_power_on_ram(self) -> None:
        for name in ("torque_enable", "led", "moving_speed", "lock"):
            self.put(name, 0)
        if self.mx:
            self.put("goal_acceleration", 0)
        self.put("torque_limit", self.get("max_torque"))

    def baud_bps(self) -> int:
        return ct.dynamixel_p1_baud_bps(self.get("baud_rate"))

    @classmethod
    def baud_register_rates(cls) -> dict[int, int]:
        return {value: ct.dynamixel_p1_baud_bps(value) for value in range(253)}

    def check_write(self, address: int, data: bytes) -> None:
        super().check_write(address, data)
        for name, reg in self.registers_in(address, len(data)):
            value = int.from_bytes(data[reg.address - address : reg.address - address + reg.size], "little")
            low, high = _RANGES.get(name, (0, (1 << (8 * reg.size)) - 1))
            if name in ("min_position_limit", "max_position_limit"):
                low, high = 0, self.model.max_ticks  # CW / CCW Angle Limit: a goal's range
            if not low <= value <= high or (name == "lock" and self.get("lock") and not value):
                raise AccessError(self.access_error)

    def multi_turn(self) -> bool:
        return self.mx and self.get("min_position_limit") == self.get("max_position_limit") == MX_MULTI_TURN_LIMIT_TICKS

    def goal_range(self) -> tuple[int, int]:
        if self.multi_turn():
            return -MX_MULTI_TURN_RANGE, MX_MULTI_TURN_RANGE
        return super().goal_range()

    def encode_position(self, ticks: int) -> int:
        return ticks & 0xFFFF if self.multi_turn() else ticks

    def decode_position(self, raw: int) -> int:
        return signed(raw, 16) if self.multi_turn() else raw

    def register_from_shaft(self, ticks: int) -> int:
        if self.multi_turn():
            return ticks
        return position_in_turn(ticks, self.model.ticks_per_rev, self.model.max_ticks)

    def shaft_from_register(self, ticks: int) -> int:
        if self.multi_turn():
            return ticks
        return shaft_in_this_turn(ticks, self.backend.present_ticks(self.servo_id), self.model.ticks_per_rev)

    def motion_mode(self) -> str:
        """Wheel mode when both angle limits are 0 (e-Manual AX-12A / MX-28 "CW/CCW Angle Limit")."""
        wheel = self.get("min_position_limit") == 0 and self.get("max_position_limit") == 0
        return "velocity" if wheel else "position"

    def on_write(self, name: str) -> None:
        super().on_write(name)
        if name in ("min_position_limit", "max_position_limit"):
            self.command_motion()

    def _speed_unit_rpm(self) -> float:
        return ct.DYNAMIXEL_MX_P1_SPEED_UNIT_RPM if self.mx else ct.DYNAMIXEL_P1_SPEED_UNIT_RPM

    def commanded_speed_ticks_s(self) -> float:
        """Wheel mode: Moving Speed(32) 0..1023 one way, 1024..2047 (bit 10 set) the other."""
        speed = ct.from_sign_magnitude(self.get("moving_speed") & 0x7FF, ct.DYNAMIXEL_P1_LOAD_SIGN_BIT)
        return rev_per_min_to_ticks_s(speed * self._speed_unit_rpm(), self.model.ticks_per_rev)

    def apply_profile(self) -> None:
        """Moving Speed bounds the speed; an MX-28's Goal Acceleration(73) its acceleration (0 or an
        AX-12A: the motor's own, no limit)."""
        rpm = self.get("moving_speed") * self._speed_unit_rpm()
        deg_s2 = self.get("goal_acceleration") * ct.DYNAMIXEL_MX_P1_ACCELERATION_UNIT_DEG_S2 if self.mx else 0.0
        self.backend.set_profile(
            self.servo_id,
            rev_per_min_to_ticks_s(rpm, self.model.ticks_per_rev) or None,
            deg_s2 / 360.0 * self.model.ticks_per_rev or None,
        )

    def refresh_present(self) -> None:
        velocity = self.backend.present_velocity_ticks(self.servo_id)
        self.put("present_position", self.encode_position(self.present_position()))
        rpm = velocity / self.model.ticks_per_rev * 60.0
        self.put(
            "present_speed",
            ct.to_sign_magnitude(int(round(rpm / ct.DYNAMIXEL_P1_SPEED_UNIT_RPM)), ct.DYNAMIXEL_P1_LOAD_SIGN_BIT),
        )
        self.put("present_load", ct.DYNAMIXEL_P1_LOAD_FULL_SCALE if self.overloaded else 0)
        self.put("present_voltage", 120)  # 0.1 V: a 12 V supply
        self.put("present_temperature", self.present_temperature_c())
        self.put("moving", int(velocity != 0))
