"""Dynamixel X-series servos on protocol 2.0: their control table's rules, factory values and positions."""

from __future__ import annotations

from gesture_robot.description import ServoModel
from gesture_robot.robot import control_tables as ct
from gesture_robot.sim.servo_table import AccessError, VirtualServo, rev_per_min_to_ticks_s, signed
from gesture_robot.sim.x_series_models import write_range_error, x_series_model

#: The largest Homing Offset(20) Position Control Mode uses (e-Manual: "valid range: -1,024 ~ 1,024").
HOMING_OFFSET_POSITION_MODE = 1024


class DynamixelServo(VirtualServo):
    """An X-series servo on protocol 2.0 (little-endian, two's complement)."""

    #: Status packet error numbers (e-Manual "Protocol 2.0", Status Packet).
    result_fail = 1
    data_range_error = 4
    data_length_error = 5
    access_error = 7
    goal_limit_error = 6  # Data Limit Error
    profile_registers = ("profile_velocity", "profile_acceleration")
    speed_registers = ("goal_velocity",)
    position_map_registers = ("homing_offset", "drive_mode")
    firmware_version = 46

    default_baud_value = 3
    return_delay_unit_us = ct.DYNAMIXEL_RETURN_DELAY_UNIT_US

    @classmethod
    def memory_layout(cls, model: ServoModel) -> tuple[bool, dict[str, ct.Register], int, int]:
        table, size = ct.dynamixel_x_table(model.name)
        return True, table, size, ct.DYNAMIXEL_X_EEPROM_END

    def take_model(self, model: ServoModel) -> None:
        self.info = ct.DYNAMIXEL_MODEL_INFO.get(model.name)
        self.nominal_voltage_v = self.info.nominal_voltage_v if self.info else 12.0
        self.indirect = ct.dynamixel_x_indirect_layout(model.name)
        self.x_model = x_series_model(model.name)
        self.turn_offset_ticks = 0  # what Clear (0x10) took off the multi-turn count

    def factory_values(self) -> dict[str, int]:
        """The model's e-Manual control table "Initial Value" column (`x_series_models`)."""
        facts = self.x_model
        return {
            "model_number": self.model.model_number,
            "firmware_version": self.firmware_version,
            "id": 1,
            "baud_rate": 1,
            "return_delay_time": 250,
            "drive_mode": 0,
            "operating_mode": ct.DYNAMIXEL_POSITION_MODE,
            "secondary_id": 255,
            "protocol_type": 2,
            "homing_offset": 0,
            "moving_threshold": 10,
            "temperature_limit": facts.temperature_limit,
            "max_voltage_limit": facts.max_voltage_limit,
            "min_voltage_limit": facts.min_voltage_limit,
            "pwm_limit": 885,
            "current_limit": facts.current_limit or 0,
            "velocity_limit": facts.velocity_limit,
            "max_position_limit": self.model.max_ticks,
            "min_position_limit": self.model.min_ticks,
            "startup_configuration": 0,
            "pwm_slope": facts.pwm_slope or 0,
            "shutdown": facts.shutdown,
            "velocity_i_gain": facts.velocity_i_gain,
            "velocity_p_gain": facts.velocity_p_gain,
            "position_d_gain": facts.position_d_gain,
            "position_i_gain": facts.position_i_gain,
            "position_p_gain": facts.position_p_gain,
        }

    def put_factory_values(self) -> None:
        super().put_factory_values()
        # Indirect Address n points at Indirect Data n by default (e-Manual: 208, 209, ... on XL330).
        for address_start, data_start, count in self.indirect.blocks:
            for k in range(count):
                self.memory[address_start + 2 * k : address_start + 2 * k + 2] = (data_start + k).to_bytes(2, "little")
        self.turn_offset_ticks = 0

    def put_power_on_ram(self) -> None:
        """Power-on RAM; the multi-turn count is gone (the encoder is absolute over one turn)."""
        self.fold_to_one_turn()
        for name in ("torque_enable", "led", "goal_velocity", "profile_acceleration", "profile_velocity"):
            self.put(name, 0)
        self.put("status_return_level", 2)

    def baud_bps(self) -> int:
        return ct.DYNAMIXEL_X_BAUD_RATES.get(self.get("baud_rate"), 57_600)

    @classmethod
    def baud_register_rates(cls) -> dict[int, int]:
        return dict(ct.DYNAMIXEL_X_BAUD_RATES)

    def eeprom_locked(self) -> bool:
        return self.get("torque_enable") != 0

    def status_error(self) -> int:
        return ct.DYNAMIXEL_ALERT_BIT if self.hardware_error else 0

    def check_torque_switch(self, enabled: bool) -> None:
        if enabled and self.hardware_error:
            self.put("torque_enable", 0)  # a servo in shutdown refuses torque until rebooted
            raise AccessError(self.access_error)

    def check_write(self, address: int, data: bytes) -> None:
        """Protocol 2.0 write checks (e-Manual "Protocol 2.0", Status Packet errors): outside the
        table or read-only -> Access Error (7); EEPROM while torque is on -> Access Error; fewer
        bytes than a multi-byte register holds -> Data Length Error (5); a value outside the range the
        model's control table gives -> Data Range Error (4); a goal past its limit register (Goal
        PWM / Current / Velocity) -> Data Limit Error (6) (`x_series_models`)."""
        end = address + len(data)
        if not data or address < 0 or end > len(self.memory):
            raise AccessError(self.access_error)
        first_owner, last_owner = self._owner[address], self._owner[end - 1]
        if first_owner >= 0 and first_owner != address:
            raise AccessError(self.data_length_error)  # starts inside a register
        if last_owner >= 0 and last_owner + self._by_address[last_owner][1].size > end:
            raise AccessError(self.data_length_error)  # ends inside a register
        for name, reg in self.registers_in(address, len(data)):
            if not reg.writable:
                raise AccessError(self.access_error)
            if reg.eeprom and self.eeprom_locked():
                raise AccessError(self.access_error)
            value = int.from_bytes(data[reg.address - address : reg.address - address + reg.size], "little")
            if name == "baud_rate":
                if value not in ct.DYNAMIXEL_X_BAUD_RATES or (value == 7 and "430" not in self.model.name):
                    raise AccessError(self.data_range_error)
                continue
            error = write_range_error(self.x_model, name, reg.size, value, self._limits())
            if error:
                raise AccessError(error)

    def _limits(self) -> dict[str, int]:
        return {name: self.get(name) for name in ("pwm_limit", "current_limit", "velocity_limit")}

    # --- multi-turn folding ------------------------------------------------------------------
    def fold_to_one_turn(self) -> None:
        """Present Position back to the absolute position within one turn (0 .. 4,095), the Homing
        Offset still added: e-Manual X series, Present Position(132) note - on a change to Position
        Control Mode, torque on in Position Control Mode, power on and Reboot."""
        turn = int(self.model.ticks_per_rev)
        actual = self.present_position() - self._homing_offset()
        self.turn_offset_ticks -= (actual // turn) * turn

    def on_write(self, name: str) -> None:
        if name == "operating_mode" and self.get("operating_mode") == ct.DYNAMIXEL_POSITION_MODE:
            self.fold_to_one_turn()
            self.put("goal_position", self.encode_position(self.present_position()))
        super().on_write(name)

    def on_torque_write(self) -> None:
        position_mode = self.get("operating_mode") == ct.DYNAMIXEL_POSITION_MODE
        if self.get("torque_enable") and position_mode and not self.hardware_error:
            self.fold_to_one_turn()
        super().on_torque_write()

    # --- indirection -------------------------------------------------------------------------
    def _indirect_target(self, address: int) -> int | None:
        pointer = self.indirect.target_address_register(address)
        if pointer is None:
            return None
        return int.from_bytes(self.memory[pointer : pointer + 2], "little")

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
        return signed(raw, 32)

    def _reverse(self) -> bool:
        return bool(self.get("drive_mode") & 1)

    def _homing_offset(self) -> int:
        """Homing Offset(20) in effect: in Position Control Mode only -1,024 .. 1,024 counts, a
        larger one is ignored (e-Manual X series, Homing Offset(20) note)."""
        offset = signed(self.get("homing_offset"), 32)
        if self.get("operating_mode") == ct.DYNAMIXEL_POSITION_MODE and abs(offset) > HOMING_OFFSET_POSITION_MODE:
            return 0
        return offset

    def register_from_shaft(self, ticks: int) -> int:
        turned = int(self.model.ticks_per_rev) - ticks if self._reverse() else ticks
        return turned + self._homing_offset() + self.turn_offset_ticks

    def shaft_from_register(self, ticks: int) -> int:
        turned = ticks - self._homing_offset() - self.turn_offset_ticks
        return int(self.model.ticks_per_rev) - turned if self._reverse() else turned

    def motion_mode(self) -> str:
        mode = self.get("operating_mode")
        if mode in (
            ct.DYNAMIXEL_POSITION_MODE,
            ct.DYNAMIXEL_EXTENDED_POSITION_MODE,
            ct.DYNAMIXEL_CURRENT_BASED_POSITION_MODE,
        ):
            return "position"
        return "velocity" if mode == ct.DYNAMIXEL_VELOCITY_MODE else "other"

    def goal_range(self) -> tuple[int, int]:
        """Position mode: the position limits; extended / current-based position: +-1,048,575
        (e-Manual Goal Position(116): the limits are not used in the multi-turn modes)."""
        if self.get("operating_mode") == ct.DYNAMIXEL_POSITION_MODE:
            return self.position_limits()
        return -ct.DYNAMIXEL_EXTENDED_POSITION_RANGE, ct.DYNAMIXEL_EXTENDED_POSITION_RANGE

    def position_limits(self) -> tuple[int, int]:
        return signed(self.get("min_position_limit"), 32), signed(self.get("max_position_limit"), 32)

    def commanded_speed_ticks_s(self) -> float:
        """Goal Velocity(104) in shaft ticks/s (reverse flips it); a goal past Velocity Limit(44) was
        refused when written, a limit lowered since caps it."""
        limit = self.get("velocity_limit")
        velocity = max(-limit, min(limit, signed(self.get("goal_velocity"), 32)))
        speed = rev_per_min_to_ticks_s(velocity * ct.DYNAMIXEL_VELOCITY_UNIT_RPM, self.model.ticks_per_rev)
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
        self.backend.set_profile(
            self.servo_id,
            rev_per_min_to_ticks_s(velocity, ticks) or None,
            rev_per_min_to_ticks_s(acceleration, ticks) or None,
        )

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
