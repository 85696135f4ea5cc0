"""Feetech STS / SCS servos: their memory table's rules, factory values, flash and Lock."""

from __future__ import annotations

from gesture_robot.description import ServoModel
from gesture_robot.robot import control_tables as ct
from gesture_robot.sim.servo_table import AccessError, StatusFaultServo, position_in_turn, shaft_in_this_turn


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

    default_baud_value = 0
    return_delay_unit_us = ct.FEETECH_RETURN_DELAY_UNIT_US

    @classmethod
    def memory_layout(cls, model: ServoModel) -> tuple[bool, dict[str, ct.Register], int, int]:
        end = int(model.protocol_version)
        size = ct.FEETECH_STS_TABLE_SIZE if end == 0 else ct.FEETECH_SCS_TABLE_SIZE
        return end == 0, ct.feetech_table(end), size, ct.FEETECH_EEPROM_END

    def take_model(self, model: ServoModel) -> None:
        self.sts = int(model.protocol_version) == 0
        #: Goal writes switch torque on until torque was explicitly written (see `on_goal_write`).
        self.torque_ever_written = False

    def keep_set_up(self) -> None:
        self.flash = bytes(self.memory[: self.eeprom_end])  # what survives a power cycle

    def factory_values(self) -> dict[str, int]:
        """STS3215 / SCS0009 factory values (Feetech memory tables; ID 1, 1 Mbps, answer all)."""
        values = {
            "firmware_major": 3,
            "firmware_minor": 10,
            "model_number": self.model.model_number,
            "id": 1,
            "baud_rate": 0,
            "return_delay_time": 0,
            "status_return_level": 1,
            "min_position_limit": self.model.min_ticks,
            "max_position_limit": self.model.max_ticks,
            "max_temperature_limit": 70,
            "max_voltage_limit": 80 if self.sts else 90,
            "min_voltage_limit": 40,
            "max_torque_limit": 1000,
            "p_coefficient": 32,
            "d_coefficient": 32,
            "i_coefficient": 0,
            "cw_dead_zone": 1,
            "ccw_dead_zone": 1,
        }
        if self.sts:
            values.update(
                {
                    "protection_current": 500,
                    "angular_resolution": 1,
                    "offset": 0,
                    "operating_mode": 0,
                    "protective_torque": 20,
                    "protection_time": 200,
                    "overload_torque": 80,
                    "velocity_p_coefficient": 10,
                    "over_current_protection_time": 200,
                    "velocity_i_coefficient": 200,
                    "moving_velocity_threshold": 1,
                    "dts_ms": 20,
                    "velocity_unit_factor": 1,
                    "maximum_velocity_limit": 254,
                    "maximum_acceleration": 254,
                    "acceleration_multiplier": 1,
                }
            )
        return values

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

    @classmethod
    def baud_register_rates(cls) -> dict[int, int]:
        return dict(ct.FEETECH_BAUD_RATES)

    def read(self, address: int, length: int) -> bytes:
        """Bytes past the documented table read as 0: a Feetech status has no error bit to refuse a
        read with, and an empty reply would break the SDKs' byte unpacking."""
        if length <= 0 or address < 0:
            raise AccessError(self.access_error)
        inside = max(0, min(length, len(self.memory) - address))
        data = super().read(address, inside) if inside else b""
        return data + bytes(length - inside)

    def eeprom_locked(self) -> bool:
        return False  # Lock only stops saving to flash (see the class docstring)

    def _store(self, address: int, data: bytes) -> None:
        super()._store(address, data)
        if address < self.eeprom_end and self.get("lock") == 0:
            self.flash = bytes(self.memory[: self.eeprom_end])

    def on_write(self, name: str) -> None:
        if name == "lock" and self.get("lock") == 0:
            self.flash = bytes(self.memory[: self.eeprom_end])  # unlocking saves nothing yet
        if name == "goal_speed" and self.motion_mode() == "velocity":
            self._torque_on_by_a_goal()
        super().on_write(name)

    def _torque_on_by_a_goal(self) -> None:
        """A goal (a position, or a speed in wheel mode) switches on the torque of a servo whose
        torque was never written: Feetech's own examples move a servo with `WritePosEx` (SCServo
        WritePos.ino) or, in wheel mode, `WriteSpe` (WriteSpe.ino) and no `EnableTorque`."""
        if not self.get("torque_enable") and not self.torque_ever_written:
            self.put("torque_enable", 1)
            self.backend.set_torque(self.servo_id, True)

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
        if self.motion_mode() == "position" and not self.get("torque_enable") and not self.torque_ever_written:
            self._torque_on_by_a_goal()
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
        """The encoder reads one turn: after turns in wheel mode, the position within the turn."""
        return position_in_turn(ticks - self._offset(), self.model.ticks_per_rev, self.model.max_ticks)

    def shaft_from_register(self, ticks: int) -> int:
        """A goal is that angle in the shaft's present turn (a single-turn servo never unwinds)."""
        offset = self._offset()
        return (
            shaft_in_this_turn(ticks, self.backend.present_ticks(self.servo_id) - offset, self.model.ticks_per_rev)
            + offset
        )

    def motion_mode(self) -> str:
        if not self.sts:
            return "position"
        mode = self.get("operating_mode")
        return {ct.FEETECH_POSITION_MODE: "position", ct.FEETECH_WHEEL_MODE: "velocity"}.get(mode, "other")

    def commanded_speed_ticks_s(self) -> float:
        """Wheel mode: Goal_Speed(46), sign-magnitude, steps/s."""
        return (
            ct.from_sign_magnitude(self.get("goal_speed"), ct.FEETECH_POSITION_SIGN_BIT)
            * ct.FEETECH_STS_SPEED_UNIT_STEPS_S
        )

    def apply_profile(self) -> None:
        speed = ct.from_sign_magnitude(self.get("goal_speed"), ct.FEETECH_POSITION_SIGN_BIT)
        acceleration = self.get("acceleration") if self.sts else 0
        self.backend.set_profile(
            self.servo_id,
            abs(speed) * ct.FEETECH_STS_SPEED_UNIT_STEPS_S or None,
            acceleration * ct.FEETECH_STS_ACCELERATION_UNIT_STEPS_S2 or None,
        )

    def refresh_present(self) -> None:
        velocity = self.backend.present_velocity_ticks(self.servo_id)
        self.put("present_position", self.encode_position(self.present_position()))
        self.put("present_speed", ct.to_sign_magnitude(velocity, ct.FEETECH_POSITION_SIGN_BIT))
        self.put("present_load", ct.FEETECH_LOAD_FULL_SCALE if self.overloaded else 0)
        self.put("present_voltage", 74 if self.sts else 60)  # 0.1 V: 7.4 V pack / 6 V
        self.put("present_temperature", self.present_temperature_c())
        self.put("moving", int(velocity != 0))
        self.put("status", self.hardware_error)
