"""What the emulator tests share: robots on the other servo models, and SDK ports on an emulator."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import dynamixel_sdk
import scservo_sdk

from gesture_robot.description import RobotDescription, load_robot
from gesture_robot.sim.emulator import ServoEmulator


def protocol1_robot(folder: Path, model: str = "AX-12A") -> RobotDescription:
    """nao_dynamixel's joints on protocol 1.0 servos (`model`: AX-12A, centred at 512, or MX-28)."""
    centre = 512 if model == "AX-12A" else 2048
    text = (Path(load_robot("nao_dynamixel").path).read_text()
            .replace('model = "XL330-M288"', f'model = "{model}"')
            .replace("zero_offset_ticks = 2048", f"zero_offset_ticks = {centre}")
            .replace("protocol_version = 2.0", "protocol_version = 1.0"))
    path = folder / f"nao_{model.lower().replace('-', '')}.toml"
    path.write_text(text)
    return load_robot(path)


@contextmanager
def dynamixel_port(emulator: ServoEmulator, baud: int = 1_000_000,
                   protocol: float = 2.0) -> Iterator[tuple[dynamixel_sdk.PortHandler, object]]:
    """The ROBOTIS SDK's own PortHandler and packet handler, opened on the emulator at `baud`."""
    port = dynamixel_sdk.PortHandler(emulator.device_path)
    assert port.openPort() and port.setBaudRate(baud)
    try:
        yield port, dynamixel_sdk.PacketHandler(protocol)
    finally:
        port.closePort()


@contextmanager
def feetech_port(emulator: ServoEmulator, baud: int = 1_000_000,
                 end: int = 0) -> Iterator[tuple[scservo_sdk.PortHandler, object]]:
    """Feetech's SDK PortHandler and PacketHandler (end 0 = STS byte order), opened at `baud`."""
    port = scservo_sdk.PortHandler(emulator.device_path)
    assert port.openPort() and port.setBaudRate(baud)
    try:
        yield port, scservo_sdk.PacketHandler(end)
    finally:
        port.closePort()
