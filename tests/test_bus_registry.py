"""The bus registry: every registered kind of bus opens against the emulator on a real pty, each
vendor's SDK loads only when that vendor is opened, and the CLI offers exactly its protocols."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bus_helpers import CONTROL_PERIOD_S, MARGIN_MS, open_on_emulator, write_ax12_robot_file

from gesture_robot.cli import build_parser
from gesture_robot.description import RobotDescription, load_robot
from gesture_robot.errors import ConfigError
from gesture_robot.paths import robots_dir
from gesture_robot.robot.registry import BUS_ENTRIES, PROTOCOLS, BusEntry, bus_class, bus_entry, load_part
from gesture_robot.robot.sdk_bus import OPEN_PING_PASSES, SdkServoBus
from gesture_robot.sim.emulator import ServoEmulator
from gesture_robot.sim.packet_stream import PacketStream
from gesture_robot.sim.responder import Responder
from gesture_robot.sim.servo_table import VirtualServo
from gesture_robot.vendors import ROBOT_FILE_PROTOCOLS, example_robot

#: The vendor SDK module each protocol's bus needs.
SDK_MODULES = {"dynamixel": "dynamixel_sdk", "feetech": "scservo_sdk"}


def _robot_for(entry: BusEntry, folder: Path) -> RobotDescription:
    """A robot file (shipped, or the AX-12A variant for protocol 1.0) whose bus is `entry`'s."""
    candidates = [load_robot(path) for path in sorted(robots_dir().glob("*.toml"))]
    candidates.append(load_robot(write_ax12_robot_file(folder)))
    for robot in candidates:
        if robot.bus.protocol != "mujoco" and bus_entry(robot) == entry:
            return robot
    raise AssertionError(f"no robot file for {entry.summary}: add one to robots/ so it can be tested")


@pytest.mark.parametrize("entry", BUS_ENTRIES, ids=[e.class_name for e in BUS_ENTRIES])
def test_every_registered_bus_opens_moves_and_reads_on_the_emulator(entry: BusEntry, tmp_path: Path) -> None:
    robot = _robot_for(entry, tmp_path)
    with ServoEmulator(robot) as emulator:
        bus = open_on_emulator(robot, emulator)
        try:
            assert type(bus).__name__ == entry.class_name and type(bus) is bus_class(robot)
            bus.enable_torque(True)
            goal = np.clip(robot.rest_pose + 0.05, robot.pos_min, robot.pos_max)
            assert bus.write_goals(goal)
            present = bus.read_positions()
            assert np.isfinite(present).all()
        finally:
            bus.close()


class LostFirstPings:
    """A bus's pings whose replies the host loses the first `lost` times for each id (read too late
    on a busy machine: the servo answered, the SDK's timeout had passed), then as the wire gives them."""

    def __init__(self, bus: SdkServoBus, lost: int):
        self.ping, self.lost = bus._wire_ping, lost
        self.asked: dict[int, int] = {}
        bus._wire_ping = self  # type: ignore[method-assign]

    def __call__(self, servo_id: int):
        self.asked[servo_id] = self.asked.get(servo_id, 0) + 1
        reply = self.ping(servo_id)
        return None if self.asked[servo_id] <= self.lost else reply


@pytest.mark.parametrize("entry", BUS_ENTRIES, ids=[e.class_name for e in BUS_ENTRIES])
def test_a_ping_pass_lost_at_open_finds_every_servo_and_one_that_never_answers_is_silent(
    entry: BusEntry, tmp_path: Path
) -> None:
    """Every reply of the first ping passes lost: the bus still opens with every servo (one pass
    would have refused to start: "no servo answered"), and a servo unplugged throughout is silent."""
    robot = _robot_for(entry, tmp_path)
    absent = robot.joints[-1].servo.id
    with ServoEmulator(robot) as emulator:
        emulator.plugged_ids.discard(absent)
        options = {"control_period_s": CONTROL_PERIOD_S, "timeout_margin_ms": MARGIN_MS}
        bus = bus_class(robot)(robot, emulator.device_path, **options)
        pings = LostFirstPings(bus, lost=OPEN_PING_PASSES - 1)
        bus.open()
        try:
            assert bus.stats.not_responding == {robot.joints[-1].name}, bus.stats.not_responding
            assert pings.asked[absent] == OPEN_PING_PASSES and pings.asked[robot.joints[0].servo.id] == OPEN_PING_PASSES
        finally:
            bus.close()


@pytest.mark.parametrize("entry", BUS_ENTRIES, ids=[e.class_name for e in BUS_ENTRIES])
def test_every_registered_vendor_names_a_bus_an_emulator_and_a_wire_cost_model(entry: BusEntry, tmp_path: Path) -> None:
    """A vendor entry is complete: its bus class, the emulator's servo, wire framing and responder,
    and the bench's wire-cost model all import and are of the right kind."""
    assert issubclass(load_part(f"{entry.module}:{entry.class_name}"), SdkServoBus)
    assert issubclass(load_part(entry.emulator.servo), VirtualServo)
    assert issubclass(load_part(entry.emulator.wire), PacketStream)
    assert issubclass(load_part(entry.emulator.responder), Responder)
    robot = _robot_for(entry, tmp_path)
    cycle_bytes, replies = load_part(entry.wire_cost)(robot, False)
    n_servos = len(robot.joints)
    assert isinstance(cycle_bytes, int) and cycle_bytes > n_servos * 2 and 1 <= replies <= n_servos


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_every_protocol_has_a_shipped_robot_for_command_lines_that_name_only_the_protocol(protocol: str) -> None:
    assert load_robot(example_robot(protocol)).bus.protocol == protocol


def test_a_robot_file_may_name_exactly_the_registered_protocols_and_the_simulator(tmp_path: Path) -> None:
    assert set(ROBOT_FILE_PROTOCOLS) == {*PROTOCOLS, "mujoco"}
    text = Path(load_robot("nao_dynamixel").path).read_text().replace('protocol = "dynamixel"', 'protocol = "herkulex"')
    path = tmp_path / "herkulex.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"bus\.protocol.*unknown protocol 'herkulex'.*dynamixel, feetech, mujoco"):
        load_robot(path)


@pytest.mark.parametrize("protocol", sorted(SDK_MODULES))
def test_opening_one_vendor_loads_only_that_vendors_sdk(protocol: str) -> None:
    other = next(module for name, module in SDK_MODULES.items() if name != protocol)
    script = (
        "import sys\n"
        "from gesture_robot.description import load_robot\n"
        "from gesture_robot.robot.registry import open_bus\n"
        "from gesture_robot.sim.emulator import ServoEmulator\n"
        f"robot = load_robot('nao_{protocol}')\n"
        "with ServoEmulator(robot) as emulator:\n"
        "    bus = open_bus(robot, emulator.device_path, control_period_s=0.01, timeout_margin_ms=25.0)\n"
        "    bus.close()\n"
        f"print({SDK_MODULES[protocol]!r} in sys.modules, {other!r} in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["True", "False"]


def test_a_robot_file_without_a_serial_bus_is_refused_with_the_key_and_the_choices() -> None:
    with pytest.raises(ConfigError, match=r"bus\.protocol.*dynamixel, feetech"):
        bus_entry(load_robot("nao_sim"))


def test_an_unregistered_protocol_version_names_the_key_and_the_versions(tmp_path: Path) -> None:
    text = (
        Path(load_robot("nao_dynamixel").path).read_text().replace("protocol_version = 2.0", "protocol_version = 3.0")
    )
    path = tmp_path / "v3.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"bus\.protocol_version.*one of 2, 1"):
        bus_entry(load_robot(path))


def test_the_cli_protocol_choices_are_the_registrys() -> None:
    subcommands = build_parser()._subparsers._group_actions[0].choices
    for name in ("run", "scan", "emulate"):
        protocol = next(a for a in subcommands[name]._actions if "--protocol" in a.option_strings)
        assert tuple(protocol.choices) == PROTOCOLS
