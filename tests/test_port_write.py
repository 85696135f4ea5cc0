"""The port's own write (`TimedPortMixin.writePort`): the bytes go to the kernel in one write(2)
right after the deadline check, and what a full buffer does not take still goes out, in order,
through pyserial's write; a port gone under it is a lost port (SerialException), as before.

On a real pty (the emulator's transport), whose buffer a reader that does not read fills.
"""

from __future__ import annotations

import os
import threading
import time
import tty

import pytest
import serial

from gesture_robot.robot.dynamixel import DynamixelPort

#: A packet about the size of a 14-servo goal sync write.
PACKET = list(range(120))


@pytest.fixture
def pty_port():
    """(master fd, a DynamixelPort open on the slave at 1 Mbit/s)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    port = DynamixelPort(os.ttyname(slave))
    assert port.setBaudRate(1_000_000)
    try:
        yield master, port
    finally:
        port.closePort()
        os.close(slave)
        os.close(master)


def _read_all(master: int, n_bytes: int) -> bytes:
    got = b""
    while len(got) < n_bytes:
        got += os.read(master, n_bytes - len(got))
    return got


def test_a_goal_write_goes_out_whole_and_is_stamped_around_its_write(pty_port) -> None:
    master, port = pty_port
    port.send_deadline_s = time.monotonic() + 10.0
    assert port.writePort(PACKET) == len(PACKET)
    assert port.last_write_s <= port.last_write_end_s
    assert _read_all(master, len(PACKET)) == bytes(PACKET)


def test_a_write_past_its_deadline_sends_nothing(pty_port) -> None:
    master, port = pty_port
    port.send_deadline_s = time.monotonic() - 1e-3
    assert port.writePort(PACKET) == 0
    os.set_blocking(master, False)
    with pytest.raises(BlockingIOError):
        os.read(master, 1)


def test_what_a_full_buffer_does_not_take_goes_out_after_it_in_order(pty_port) -> None:
    """The pty's buffer filled by a reader that stopped reading: the write(2) takes part (or none)
    of the packet, pyserial's write sends the rest once the reader drains it."""
    master, port = pty_port
    filler = b""
    os.set_blocking(port.ser.fd, False)
    while True:  # fill the buffer to the last byte the kernel takes
        try:
            filler += b"\xaa" * os.write(port.ser.fd, b"\xaa" * 64)
        except BlockingIOError:
            break
    drained: list[bytes] = []
    reader = threading.Thread(target=lambda: (time.sleep(0.05), drained.append(_read_all(master, len(filler) + 120))))
    reader.start()
    assert port.writePort(PACKET) == len(PACKET)
    reader.join(timeout=10)
    assert drained and drained[0] == filler + bytes(PACKET)


def test_a_port_gone_under_a_write_is_a_lost_port(pty_port) -> None:
    master, port = pty_port
    port.ser.close()
    with pytest.raises(serial.SerialException):
        port.writePort(PACKET)
