"""Control tables of the servos we drive: register addresses, sizes, access and memory area.

One table per family, shared by the bus code (what to read and write) and the emulator (what
memory to present). Sources:
- ROBOTIS e-Manual, X-series control tables (XL330-M288, XC330, XL430-W250, XM430-W350):
  addresses, sizes, EEPROM area 0..63 writable only with torque off, units
  (velocity 0.229 rev/min, profile acceleration 214.577 rev/min^2, voltage 0.1 V,
  return delay 2 us), hardware error status bits.
- ROBOTIS e-Manual XL330-M288 control table (ROBOTIS-GIT/emanual docs/en/dxl/x/xl330-m288.md):
  the whole table with initial values, Indirect Address 1..20 at 168..206 -> Indirect Data at
  208..227 (the 430s: 168..222 -> 224..251 and 578..632 -> 634..661); AX-12A and MX-28
  (Protocol 1.0) pages for the 1.0 tables and Baud Rate(4) = 2,000,000 / (value + 1).
- Feetech STS3215 memory table (SMS/STS series manual) and SCS series table (SCSCL): EEPROM
  area 0..39, saved to flash only with Lock (55 on STS, 48 on SCS) at 0; sign-magnitude values
  with bit 15 as sign for position/speed, bit 11 for Offset and bit 10 for load; addresses
  18..39 and the factory area 80..86 as LeRobot's motors/feetech/tables.py transcribes the
  manual; baud codes as Feetech's SMS_STS.h names them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Register:
    """One register: byte address, size in bytes, writable or not, in EEPROM or RAM."""

    address: int
    size: int
    writable: bool = True
    eeprom: bool = False


def _ro(address: int, size: int, eeprom: bool = False) -> Register:
    return Register(address, size, writable=False, eeprom=eeprom)


def _ee(address: int, size: int) -> Register:
    return Register(address, size, writable=True, eeprom=True)


#: Dynamixel X-series, protocol 2.0 (the registers we use or the emulator must present).
DYNAMIXEL_X_TABLE: dict[str, Register] = {
    "model_number": _ro(0, 2, eeprom=True),
    "model_information": _ro(2, 4, eeprom=True),
    "firmware_version": _ro(6, 1, eeprom=True),
    "id": _ee(7, 1),
    "baud_rate": _ee(8, 1),
    "return_delay_time": _ee(9, 1),
    "drive_mode": _ee(10, 1),
    "operating_mode": _ee(11, 1),
    "secondary_id": _ee(12, 1),
    "protocol_type": _ee(13, 1),
    "homing_offset": _ee(20, 4),
    "moving_threshold": _ee(24, 4),
    "temperature_limit": _ee(31, 1),
    "max_voltage_limit": _ee(32, 2),
    "min_voltage_limit": _ee(34, 2),
    "pwm_limit": _ee(36, 2),
    "current_limit": _ee(38, 2),
    "velocity_limit": _ee(44, 4),
    "max_position_limit": _ee(48, 4),
    "min_position_limit": _ee(52, 4),
    "startup_configuration": _ee(60, 1),
    "pwm_slope": _ee(62, 1),
    "shutdown": _ee(63, 1),
    "torque_enable": Register(64, 1),
    "led": Register(65, 1),
    "status_return_level": Register(68, 1),
    "registered_instruction": _ro(69, 1),
    "hardware_error_status": _ro(70, 1),
    "velocity_i_gain": Register(76, 2),
    "velocity_p_gain": Register(78, 2),
    "position_d_gain": Register(80, 2),
    "position_i_gain": Register(82, 2),
    "position_p_gain": Register(84, 2),
    "feedforward_2nd_gain": Register(88, 2),
    "feedforward_1st_gain": Register(90, 2),
    "bus_watchdog": Register(98, 1),
    "goal_pwm": Register(100, 2),
    "goal_current": Register(102, 2),
    "goal_velocity": Register(104, 4),
    "profile_acceleration": Register(108, 4),
    "profile_velocity": Register(112, 4),
    "goal_position": Register(116, 4),
    "realtime_tick": _ro(120, 2),
    "moving": _ro(122, 1),
    "moving_status": _ro(123, 1),
    "present_pwm": _ro(124, 2),
    "present_current": _ro(126, 2),
    "present_velocity": _ro(128, 4),
    "present_position": _ro(132, 4),
    "velocity_trajectory": _ro(136, 4),
    "position_trajectory": _ro(140, 4),
    "present_input_voltage": _ro(144, 2),
    "present_temperature": _ro(146, 1),
    "backup_ready": _ro(147, 1),
}
DYNAMIXEL_X_TABLE_SIZE = 148
DYNAMIXEL_X_EEPROM_END = 64  # addresses below this are EEPROM
DYNAMIXEL_POSITION_MODE = 3  # Operating Mode(11): 3 = position control
#: Operating Mode(11) values (e-Manual "Operating Mode(11)"): 0 current, 1 velocity, 3 position,
#: 4 extended position (multi-turn), 5 current-based position, 16 PWM.
DYNAMIXEL_VELOCITY_MODE = 1
DYNAMIXEL_EXTENDED_POSITION_MODE = 4
DYNAMIXEL_CURRENT_BASED_POSITION_MODE = 5
#: Extended position mode's goal range, pulses (e-Manual Goal Position(116): -1,048,575 ~ 1,048,575).
DYNAMIXEL_EXTENDED_POSITION_RANGE = 1_048_575
#: Baud Rate(8) value -> bit/s (e-Manual X-series "Baud Rate(8)"; 7 = 4.5 Mbps only on the 430s).
DYNAMIXEL_X_BAUD_RATES: dict[int, int] = {
    0: 9_600,
    1: 57_600,
    2: 115_200,
    3: 1_000_000,
    4: 2_000_000,
    5: 3_000_000,
    6: 4_000_000,
    7: 4_500_000,
}


@dataclass(frozen=True)
class IndirectLayout:
    """Where a model's Indirect Address n / Indirect Data n sit: blocks of (first address register,
    first data byte, count). e-Manual: XL330/XC330 168..206 -> 208..227 (20 entries); XL430 / XM430
    168..222 -> 224..251 and 578..632 -> 634..661 (28 + 28 entries)."""

    blocks: tuple[tuple[int, int, int], ...]

    @property
    def table_size(self) -> int:
        return max(data + count for _, data, count in self.blocks)

    def registers(self) -> dict[str, Register]:
        table: dict[str, Register] = {}
        number = 0
        for address_start, data_start, count in self.blocks:
            for k in range(count):
                number += 1
                table[f"indirect_address_{number}"] = Register(address_start + 2 * k, 2)
                table[f"indirect_data_{number}"] = Register(data_start + k, 1)
        return table

    def target_address_register(self, data_address: int) -> int | None:
        """The Indirect Address register (its address) that points Indirect Data at `data_address`."""
        for address_start, data_start, count in self.blocks:
            if data_start <= data_address < data_start + count:
                return address_start + 2 * (data_address - data_start)
        return None


DYNAMIXEL_X330_INDIRECT = IndirectLayout(((168, 208, 20),))
DYNAMIXEL_X430_INDIRECT = IndirectLayout(((168, 224, 28), (578, 634, 28)))


def dynamixel_x_indirect_layout(model_name: str) -> IndirectLayout:
    return DYNAMIXEL_X330_INDIRECT if "330" in model_name else DYNAMIXEL_X430_INDIRECT


def dynamixel_x_table(model_name: str) -> tuple[dict[str, Register], int]:
    """The whole X-series table of `model_name` (the shared part plus its indirect block) and its size."""
    layout = dynamixel_x_indirect_layout(model_name)
    return _in_address_order(DYNAMIXEL_X_TABLE, layout.registers()), layout.table_size


#: Hardware Error Status(70) bits (ROBOTIS e-Manual, X-series).
DYNAMIXEL_HARDWARE_ERRORS: dict[int, str] = {
    0: "input voltage out of range",
    2: "overheating",
    3: "motor encoder error",
    4: "electrical shock",
    5: "overload",
}

#: Status packet error field (protocol 2.0): bit 7 = Alert, bits 0..6 = error number.
DYNAMIXEL_ALERT_BIT = 0x80
DYNAMIXEL_STATUS_ERRORS: dict[int, str] = {
    1: "result fail",
    2: "instruction error",
    3: "CRC error",
    4: "data range error",
    5: "data length error",
    6: "data limit error",
    7: "access error",
}

DYNAMIXEL_VELOCITY_UNIT_RPM = 0.229  # Profile Velocity(112), Present Velocity(128)
DYNAMIXEL_ACCELERATION_UNIT_RPM2 = 214.577  # Profile Acceleration(108)
DYNAMIXEL_RETURN_DELAY_UNIT_US = 2  # Return Delay Time(9)


@dataclass(frozen=True)
class DynamixelModelInfo:
    """Model facts the bus and emulator need beyond the description layer's `ServoModel`.

    `current_unit_ma`: Present Current(126) unit; `rated_current_ma`: the current treated as
    100 % load (stall current at nominal voltage). `fast_sync_read`: supports instruction 0x8A
    (ROBOTIS lists XL330, XC330 and XM/XH 430 from firmware v45 on; XL430 does not).
    """

    current_unit_ma: float
    rated_current_ma: float
    nominal_voltage_v: float
    fast_sync_read: bool


#: ROBOTIS e-Manual spec tables (stall current at the nominal voltage).
DYNAMIXEL_MODEL_INFO: dict[str, DynamixelModelInfo] = {
    "XL330-M288": DynamixelModelInfo(1.0, 1470.0, 5.0, True),
    "XL330-M077": DynamixelModelInfo(1.0, 1470.0, 5.0, True),
    "XC330-M288": DynamixelModelInfo(1.0, 1800.0, 5.0, True),
    "XC330-T288": DynamixelModelInfo(1.0, 800.0, 12.0, True),
    "XL430-W250": DynamixelModelInfo(1.0, 1400.0, 11.1, False),
    "XM430-W350": DynamixelModelInfo(2.69, 2300.0, 12.0, True),
}


def _in_address_order(*parts: dict[str, Register]) -> dict[str, Register]:
    """One table from several parts, sorted by address (the order a multi-register write reacts in)."""
    merged = {name: reg for part in parts for name, reg in part.items()}
    return dict(sorted(merged.items(), key=lambda item: item[1].address))


#: The registers STS and SCS servos share at the same addresses (SCS is the older, smaller table).
_FEETECH_SHARED: dict[str, Register] = {
    "firmware_major": _ro(0, 1, eeprom=True),
    "firmware_minor": _ro(1, 1, eeprom=True),
    "model_number": _ro(3, 2, eeprom=True),
    "id": _ee(5, 1),
    "baud_rate": _ee(6, 1),
    "return_delay_time": _ee(7, 1),
    "status_return_level": _ee(8, 1),
    "min_position_limit": _ee(9, 2),
    "max_position_limit": _ee(11, 2),
    "max_temperature_limit": _ee(13, 1),
    "max_voltage_limit": _ee(14, 1),
    "min_voltage_limit": _ee(15, 1),
    "max_torque_limit": _ee(16, 2),
    "torque_enable": Register(40, 1),
    "goal_position": Register(42, 2),
    "goal_time": Register(44, 2),
    "goal_speed": Register(46, 2),
    "present_position": _ro(56, 2),
    "present_speed": _ro(58, 2),
    "present_load": _ro(60, 2),
    "present_voltage": _ro(62, 1),
    "present_temperature": _ro(63, 1),
    "moving": _ro(66, 1),
}

#: Tuning EEPROM that STS and SCS share at the same addresses (18..27, both memory tables).
_FEETECH_TUNING: dict[str, Register] = {
    "phase": _ee(18, 1),
    "unloading_condition": _ee(19, 1),
    "led_alarm_condition": _ee(20, 1),
    "p_coefficient": _ee(21, 1),
    "d_coefficient": _ee(22, 1),
    "i_coefficient": _ee(23, 1),
    "minimum_startup_force": _ee(24, 2),
    "cw_dead_zone": _ee(26, 1),
    "ccw_dead_zone": _ee(27, 1),
}

#: Feetech STS series (STS3215), little-endian, up to its last documented address (Feetech
#: SMS/STS memory table, as LeRobot's `feetech/tables.py` transcribes it: 18..39 tuning EEPROM,
#: 71 a second goal position, 80..86 factory parameters).
FEETECH_STS_TABLE: dict[str, Register] = _in_address_order(
    _FEETECH_SHARED,
    {
        **_FEETECH_TUNING,
        "protection_current": _ee(28, 2),
        "angular_resolution": _ee(30, 1),
        "offset": _ee(31, 2),
        "operating_mode": _ee(33, 1),
        "protective_torque": _ee(34, 1),
        "protection_time": _ee(35, 1),
        "overload_torque": _ee(36, 1),
        "velocity_p_coefficient": _ee(37, 1),
        "over_current_protection_time": _ee(38, 1),
        "velocity_i_coefficient": _ee(39, 1),
        "acceleration": Register(41, 1),
        "torque_limit": Register(48, 2),
        "lock": Register(55, 1),
        "async_write_flag": _ro(64, 1),  # 1 while a Reg Write waits for Action
        "status": _ro(65, 1),
        "present_current": _ro(69, 2),
        "goal_position_2": _ro(71, 2),
        "moving_velocity_threshold": Register(80, 1),
        "dts_ms": Register(81, 1),
        "velocity_unit_factor": Register(82, 1),
        "hts_ns": Register(83, 1),
        "maximum_velocity_limit": Register(84, 1),
        "maximum_acceleration": Register(85, 1),
        "acceleration_multiplier": Register(86, 1),
    },
)
FEETECH_STS_TABLE_SIZE = 87
#: Operating_Mode(33): 0 position (servo), 1 wheel (constant speed), 2 PWM, 3 step.
FEETECH_POSITION_MODE = 0
FEETECH_WHEEL_MODE = 1
#: Torque_Enable(40) = 128: the present position becomes 2048 (the Offset register is set so).
FEETECH_RECENTRE_TORQUE_VALUE = 128
FEETECH_CENTRE_STEPS = 2048
FEETECH_OFFSET_SIGN_BIT = 11
#: Baud_Rate(6) value -> bit/s, as Feetech's own SMS_STS.h names them (SMS_STS_1M .. SMS_STS_38400:
#: 1M, 500k, 250k, 128k, 115200, 76800, 57600, 38400). Every readable byte of the table up to 86
#: is memory; the bytes between named registers (e.g. 67) read as 0.
FEETECH_BAUD_RATES: dict[int, int] = {
    0: 1_000_000,
    1: 500_000,
    2: 250_000,
    3: 128_000,
    4: 115_200,
    5: 76_800,
    6: 57_600,
    7: 38_400,
}

#: Feetech SCS series (SCS0009), big-endian, 1024 steps, no acceleration register; Lock sits
#: where STS has Torque Limit.
FEETECH_SCS_TABLE: dict[str, Register] = _in_address_order(
    _FEETECH_SHARED,
    {
        **_FEETECH_TUNING,
        "protective_torque": _ee(37, 1),
        "protection_time": _ee(38, 1),
        "lock": Register(48, 1),
        "async_write_flag": _ro(64, 1),
        "status": _ro(65, 1),
    },
)
FEETECH_SCS_TABLE_SIZE = 84  # factory area 78..83 (LeRobot's SCS table)
FEETECH_EEPROM_END = 40

#: Status packet error bits (Feetech SDK `protocol_packet_handler` ERRBIT_*).
FEETECH_STATUS_ERRORS: dict[int, str] = {
    0: "input voltage out of range",
    1: "angle limit error",
    2: "overheating",
    3: "overcurrent (electrical)",
    5: "overload",
}
FEETECH_STS_SPEED_UNIT_STEPS_S = 1.0  # Goal Speed(46): steps/s (STS manual; 50 steps/s = 0.732 rpm)
FEETECH_STS_ACCELERATION_UNIT_STEPS_S2 = 100.0  # Acceleration(41): 100 steps/s^2 per unit
FEETECH_RETURN_DELAY_UNIT_US = 2
FEETECH_POSITION_SIGN_BIT = 15
FEETECH_LOAD_SIGN_BIT = 10
FEETECH_LOAD_FULL_SCALE = 1000  # Present Load(60): 0.1 % of max torque per unit


def feetech_table(protocol_end: int) -> dict[str, Register]:
    """STS table for byte order 0 (little-endian), SCS table for 1 (big-endian)."""
    return FEETECH_STS_TABLE if protocol_end == 0 else FEETECH_SCS_TABLE


def feetech_goal_block(protocol_end: int) -> tuple[int, int]:
    """(first address, bytes) of each servo's part of the goal sync write. STS: Acceleration(41)
    through Goal Speed(46-47), 7 bytes, as Feetech's own SMS_STS::SyncWritePosEx sends them (ACC,
    position, time 0, speed), so every goal carries the servo's profile; SCS has no Acceleration
    register: Goal Position alone. The bus sends it (`FeetechBus`), the bench's wire model counts it."""
    table = feetech_table(protocol_end)
    if protocol_end != 0:
        goal = table["goal_position"]
        return goal.address, goal.size
    first, last = table["acceleration"], table["goal_speed"]
    return first.address, last.address + last.size - first.address


def bits_in_words(bits: int, names: dict[int, str]) -> tuple[str, ...]:
    """Error bits as words, e.g. 0b100100 -> ("overheating", "overload")."""
    words = [name for bit, name in sorted(names.items()) if bits & (1 << bit)]
    unknown = bits & ~sum(1 << bit for bit in names)
    if unknown:
        words.append(f"unknown error bits 0x{unknown:02x}")
    return tuple(words)


def to_sign_magnitude(value: int, sign_bit: int) -> int:
    """Signed int -> Feetech sign-magnitude register value (sign in `sign_bit`)."""
    return (-value) | (1 << sign_bit) if value < 0 else value


def from_sign_magnitude(raw: int, sign_bit: int) -> int:
    """Feetech sign-magnitude register value -> signed int."""
    magnitude = raw & ((1 << sign_bit) - 1)
    return -magnitude if raw & (1 << sign_bit) else magnitude


#: Dynamixel protocol 1.0 servos (AX-12A, MX-28 on 1.0): the registers AX and MX share
#: (ROBOTIS e-Manual, AX-12A / MX-28 (Protocol 1.0) control tables). Little-endian, unsigned
#: positions; EEPROM 0..23, locked when Lock(47) is 1; no Hardware Error register: the faults
#: are the bits of every status packet's error byte.
DYNAMIXEL_P1_TABLE: dict[str, Register] = {
    "model_number": _ro(0, 2, eeprom=True),
    "firmware_version": _ro(2, 1, eeprom=True),
    "id": _ee(3, 1),
    "baud_rate": _ee(4, 1),
    "return_delay_time": _ee(5, 1),
    "min_position_limit": _ee(6, 2),  # CW Angle Limit
    "max_position_limit": _ee(8, 2),  # CCW Angle Limit
    "temperature_limit": _ee(11, 1),
    "min_voltage_limit": _ee(12, 1),
    "max_voltage_limit": _ee(13, 1),
    "max_torque": _ee(14, 2),
    "status_return_level": _ee(16, 1),
    "alarm_led": _ee(17, 1),
    "shutdown": _ee(18, 1),
    "torque_enable": Register(24, 1),
    "led": Register(25, 1),
    "goal_position": Register(30, 2),
    "moving_speed": Register(32, 2),
    "torque_limit": Register(34, 2),
    "present_position": _ro(36, 2),
    "present_speed": _ro(38, 2),
    "present_load": _ro(40, 2),
    "present_voltage": _ro(42, 1),
    "present_temperature": _ro(43, 1),
    "moving": _ro(46, 1),
    "lock": Register(47, 1),
}
DYNAMIXEL_P1_TABLE_SIZE = 50
DYNAMIXEL_P1_EEPROM_END = 24

#: AX-12A's own registers (e-Manual AX-12A control table): compliance margins and slopes, punch.
_AX12_ONLY: dict[str, Register] = {
    "cw_compliance_margin": Register(26, 1),
    "ccw_compliance_margin": Register(27, 1),
    "cw_compliance_slope": Register(28, 1),
    "ccw_compliance_slope": Register(29, 1),
    "registered": _ro(44, 1),
    "punch": Register(48, 2),
}
#: MX-28 on protocol 1.0 (e-Manual "MX-28 (Protocol 1.0)"): multi-turn offset and resolution
#: divider in EEPROM, PID gains where the AX has compliance, Goal Acceleration at 73.
_MX28_ONLY: dict[str, Register] = {
    "multi_turn_offset": _ee(20, 2),
    "resolution_divider": _ee(22, 1),
    "d_gain": Register(26, 1),
    "i_gain": Register(27, 1),
    "p_gain": Register(28, 1),
    "registered": _ro(44, 1),
    "punch": Register(48, 2),
    "goal_acceleration": Register(73, 1),
}

#: What a protocol 1.0 bus names: the shared registers and Goal Acceleration(73), which only an
#: MX-28's profile writes (`dynamixel_p1_profile`).
DYNAMIXEL_P1_BUS_TABLE: dict[str, Register] = {
    **DYNAMIXEL_P1_TABLE,
    "goal_acceleration": _MX28_ONLY["goal_acceleration"],
}


def dynamixel_p1_table(model_name: str) -> tuple[dict[str, Register], int]:
    """The whole protocol 1.0 table of `model_name` and its size (MX-28 has its own, not the AX's)."""
    if model_name.startswith("MX"):
        return _in_address_order(DYNAMIXEL_P1_TABLE, _MX28_ONLY), 74
    return _in_address_order(DYNAMIXEL_P1_TABLE, _AX12_ONLY), DYNAMIXEL_P1_TABLE_SIZE


def dynamixel_p1_baud_bps(value: int) -> int:
    """Baud Rate(4) -> bit/s on protocol 1.0: 2,000,000 / (value + 1) (e-Manual AX-12A / MX-28;
    the MX's 250..252 are 2.25, 2.5 and 3 Mbps)."""
    return {250: 2_250_000, 251: 2_500_000, 252: 3_000_000}.get(value, 2_000_000 // (value + 1))


#: Status packet error bits, protocol 1.0 (e-Manual "Protocol 1.0", Status Packet).
DYNAMIXEL_P1_STATUS_ERRORS: dict[int, str] = {
    0: "input voltage out of range",
    1: "angle limit error",
    2: "overheating",
    3: "range error",
    4: "checksum error",
    5: "overload",
    6: "instruction error",
}
#: Bits that mean the servo itself is in trouble (the rest are about the packet).
DYNAMIXEL_P1_HARDWARE_BITS = 0b0010_0101
DYNAMIXEL_P1_SPEED_UNIT_RPM = 0.111  # Moving Speed(32), AX-12A; 0 = no limit
DYNAMIXEL_MX_P1_SPEED_UNIT_RPM = 0.114  # Moving Speed(32), MX-28 (Protocol 1.0)
DYNAMIXEL_MX_P1_ACCELERATION_UNIT_DEG_S2 = 8.583  # Goal Acceleration(73), MX-28 (Protocol 1.0); 0 = no limit
DYNAMIXEL_P1_LOAD_SIGN_BIT = 10
DYNAMIXEL_P1_LOAD_FULL_SCALE = 1023


def _register_value(rate: float, unit: float, largest: int) -> int:
    """A rate in a register's unit, rounded up (never slower than asked), 1..largest: 0 means
    "no limit" on every family, so it is never written for a profile."""
    return int(min(largest, max(1, math.ceil(rate / unit - 1e-9))))


def dynamixel_x_profile(velocity_rad_s: float, acceleration_rad_s2: float) -> dict[str, int]:
    """Profile Velocity(112) / Profile Acceleration(108) of an X-series servo (velocity-based
    profile) for output-shaft limits. ROBOTIS e-Manual, X-series control table: both 4 bytes,
    range 0..32767, units 0.229 rev/min and 214.577 rev/min^2; 0 is an infinite profile."""
    rev_per_min = velocity_rad_s * 60.0 / (2.0 * math.pi)
    rev_per_min2 = acceleration_rad_s2 * 3600.0 / (2.0 * math.pi)
    return {
        "profile_velocity": _register_value(rev_per_min, DYNAMIXEL_VELOCITY_UNIT_RPM, 32767),
        "profile_acceleration": _register_value(rev_per_min2, DYNAMIXEL_ACCELERATION_UNIT_RPM2, 32767),
    }


def feetech_profile(
    velocity_rad_s: float, acceleration_rad_s2: float, ticks_per_rev: float, has_acceleration: bool
) -> dict[str, int]:
    """Goal Speed(46) (2 bytes, steps/s, sign bit 15) and, on STS, Acceleration(41) (1 byte,
    100 steps/s^2 per unit, 0..254) for output-shaft limits; 0 means the servo's maximum
    (Feetech STS3215 memory table; the same addresses in LeRobot's and the SDK's tables)."""
    steps_per_rad = ticks_per_rev / (2.0 * math.pi)
    values = {
        "goal_speed": _register_value(
            velocity_rad_s * steps_per_rad, FEETECH_STS_SPEED_UNIT_STEPS_S, (1 << FEETECH_POSITION_SIGN_BIT) - 1
        )
    }
    if has_acceleration:
        values["acceleration"] = _register_value(
            acceleration_rad_s2 * steps_per_rad, FEETECH_STS_ACCELERATION_UNIT_STEPS_S2, 254
        )
    return values


def dynamixel_p1_profile(velocity_rad_s: float, acceleration_rad_s2: float, model_name: str) -> dict[str, int]:
    """Moving Speed(32) of an AX/MX servo in joint mode, 1..1023 (0 = the motor's maximum), and on
    an MX-28 Goal Acceleration(73), 1..254 (0 = the motor's maximum): the MX's own bound on every
    step, as an X-series profile's. The AX-12A has no acceleration register: its steps are bounded
    only by the goals the host sends (ARCHITECTURE.md). Units: ROBOTIS e-Manual, AX-12A control
    table (0.111 rev/min) and MX-28 (Protocol 1.0) control table (0.114 rev/min, 8.583 deg/s^2)."""
    rev_per_min = velocity_rad_s * 60.0 / (2.0 * math.pi)
    if not model_name.startswith("MX"):
        return {"moving_speed": _register_value(rev_per_min, DYNAMIXEL_P1_SPEED_UNIT_RPM, 1023)}
    return {
        "moving_speed": _register_value(rev_per_min, DYNAMIXEL_MX_P1_SPEED_UNIT_RPM, 1023),
        "goal_acceleration": _register_value(
            math.degrees(acceleration_rad_s2), DYNAMIXEL_MX_P1_ACCELERATION_UNIT_DEG_S2, 254
        ),
    }
