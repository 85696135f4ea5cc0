"""Our timeouts, waits and input flushing for the vendors' `PortHandler`s (`TimedPortMixin`).

Both SDKs time a reply out after `bytes * 10 / baud + 2 * LATENCY_TIMER + 2` ms with
LATENCY_TIMER fixed at 16 ms, so one missing servo costs ~34 ms, three control cycles. Here the
latency term is the adapter's real latency timer (1 ms when set up right), and reading waits on
the file descriptor (select) instead of spinning, which keeps a core free for the model.
`readPort` takes whatever the kernel holds in one read(2) and hands the SDK's small reads (a
header, then the rest, per status packet) from that: a sync read's 14 replies cost one or two
system calls, not four per packet. `clearPort` discards stale input, ours and the kernel's,
before every transaction (Feetech's SDK only flushes output); after an exchange that ended
before all its replies had their time (`replies_incomplete`), the next packet that expects
replies waits that time out and clears the input again (`_drain_stale`): a status packet names
its servo, not its register, so a late reply of the same length would be taken for the next
read's.
Each vendor module mixes this into its own SDK's PortHandler, so this module imports no SDK.
"""

from __future__ import annotations

import errno
import math
import os
import select
import time
from typing import TYPE_CHECKING

import serial

#: Slack on top of wire time and adapter latency, ms. Covers the servo's own processing
#: (tens of microseconds) and the host's scheduling jitter on a busy machine.
DEFAULT_MARGIN_MS = 3.0
DEFAULT_LATENCY_MS = 1.0
#: Most bytes one read(2) takes from the kernel (a status packet is at most a few hundred).
READ_CHUNK = 4096

if TYPE_CHECKING:

    class _SdkPortHandler:
        """Both SDKs' PortHandler as this mixin and the buses use it (the SDKs ship no types; at
        run time the vendor module's own PortHandler follows the mixin in the port class's bases)."""

        port_name: str
        baudrate: int
        is_open: bool
        is_using: bool
        ser: serial.Serial | None
        packet_start_time: float
        packet_timeout: float
        tx_time_per_byte: float

        def __init__(self, port_name: str) -> None: ...

        def setBaudRate(self, baudrate: int) -> bool: ...  # noqa: N802 (SDK names)

        def isPacketTimeout(self) -> bool: ...  # noqa: N802

        def writePort(self, packet: list[int]) -> int: ...  # noqa: N802

else:
    _SdkPortHandler = object


class TimedPortMixin(_SdkPortHandler):
    """Overrides shared by both SDKs' PortHandler (same attribute names in both)."""

    latency_ms: float = DEFAULT_LATENCY_MS
    margin_ms: float = DEFAULT_MARGIN_MS
    #: A write that cannot go out within this long means the adapter is stuck (pyserial raises
    #: SerialTimeoutException, which the bus treats as a lost port). Writes go to the kernel's
    #: buffer and never wait in normal use; this must not be near a control cycle, because
    #: pyserial checks the deadline after the bytes are already written, so a scheduling hiccup
    #: longer than the timeout would be taken for a stuck adapter.
    write_timeout_s: float = 1.0
    #: time.monotonic() after which `writePort` sends nothing (the bus sets it around a goal
    #: write: a goal leaving later than its deadline is not sent at all); None: no deadline.
    send_deadline_s: float | None = None
    #: time.monotonic() just before the last `writePort` handed its bytes to the kernel ...
    last_write_s: float = 0.0
    #: ... and just after the kernel took them: the bytes left in between (a thread preempted
    #: after the deadline check sends late, and only this stamp shows it).
    last_write_end_s: float = 0.0
    #: time.monotonic() by which a read gives up waiting for replies, whatever its own timeout
    #: (the bus sets it around a present-position read in the control cycle); None: no deadline.
    read_deadline_s: float | None = None
    #: Whether `read_deadline_s` shortened the last packet timeout (its replies had less than
    #: their own time: a servo missing from them has not been found silent).
    timeout_cut: bool = False
    #: getCurrentTime() (ms) by which the bytes written so far have crossed the wire: a reply
    #: cannot begin before the request ahead of it (and the sync write before that) is out.
    wire_free_ms: float = 0.0
    #: Bytes read from the kernel that the SDK has not asked for yet (`readPort`).
    _rx_buffer: bytearray
    #: time.monotonic() ms until which replies to an exchange that ended early (given up at its
    #: deadline, a garbled or missing packet) may still arrive: the exchange's own, uncut packet
    #: timeout. None: none can. Set by `replies_incomplete`, waited out by `_drain_stale`.
    stale_until_ms: float | None = None
    #: When the replies of the last exchange that expects them have had their whole time (ms).
    replies_until_ms: float = 0.0

    def __init__(self, port_name: str) -> None:
        super().__init__(port_name)
        self._rx_buffer = bytearray()

    def configure_timing(self, latency_ms: float, margin_ms: float, write_timeout_s: float = 1.0) -> None:
        self.latency_ms = latency_ms
        self.margin_ms = margin_ms
        self.write_timeout_s = write_timeout_s

    def setupPort(self, cflag_baud: int) -> bool:  # noqa: N802 (SDK name)
        if self.is_open:
            self.closePort()
        self.ser = serial.Serial(
            port=self.port_name,
            baudrate=self.baudrate,
            bytesize=serial.EIGHTBITS,
            timeout=0,
            write_timeout=self.write_timeout_s,
            exclusive=True,
        )
        self.is_open = True
        self.ser.reset_input_buffer()
        self._rx_buffer = bytearray()
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True

    def _open_serial(self) -> serial.Serial:
        """The serial port `setupPort` opened; before that the port counts as lost (the buses treat
        a `SerialException` so)."""
        if self.ser is None:
            raise serial.SerialException(f"{self.port_name}: the port is not open")
        return self.ser

    def clearPort(self) -> None:  # noqa: N802
        self._open_serial().reset_input_buffer()
        self._rx_buffer = bytearray()

    def getBytesAvailable(self) -> int:  # noqa: N802
        return len(self._rx_buffer) + int(self._open_serial().in_waiting)

    def closePort(self) -> None:  # noqa: N802
        try:
            if self.ser is not None:
                self.ser.close()
        finally:
            self.is_open = False

    def getCurrentTime(self) -> float:  # noqa: N802  (ms, monotonic: wall-clock jumps must not time out)
        return time.monotonic() * 1000.0

    def setPacketTimeout(self, packet_length: int) -> None:  # noqa: N802
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + 2.0 * self.latency_ms + self.margin_ms
        self.replies_until_ms = self.packet_start_time + self.packet_timeout
        left_ms = math.inf if self.read_deadline_s is None else self.read_deadline_s * 1000.0 - self.packet_start_time
        self.timeout_cut = left_ms < self.packet_timeout  # the replies are awaited no later than the deadline
        if self.timeout_cut:
            self.packet_timeout = max(0.0, left_ms)

    def replies_incomplete(self) -> None:
        """The exchange under way ended before all its replies came (the bus says so): what is
        still on its way may arrive until its own packet timeout, cut or not, has passed."""
        self.stale_until_ms = max(self.stale_until_ms or -math.inf, self.replies_until_ms)

    def _drain_stale(self) -> bool:
        """Before a packet that expects replies: wait until no late reply of an exchange that
        ended early can still come (`stale_until_ms`), then discard what came. False, and
        nothing waited for, when that is past the read's deadline (`read_deadline_s`): that
        read is not sent, and counts as cut short (`timeout_cut`)."""
        until_ms = self.stale_until_ms
        if until_ms is None:
            return True
        wait_ms = until_ms - self.getCurrentTime()
        if wait_ms > 0:
            if self.read_deadline_s is not None and until_ms > self.read_deadline_s * 1000.0:
                self.timeout_cut = True
                return False
            time.sleep(wait_ms / 1000.0)
        self.clearPort()
        self.stale_until_ms = None
        return True

    def wait_for_wire(self, n_bytes: int) -> None:
        """Sleep until `n_bytes` of replies could have crossed the wire after what was written
        before them (`wire_free_ms`: the request, and a goal sync write just before it, are still
        going out when the packet timer starts), and no later than the packet timeout.

        A sync read's replies arrive one status packet after another; waking for each costs a
        thread switch per servo. Nothing useful can be parsed before the last one could be here."""
        replies_from_ms = max(self.packet_start_time, self.wire_free_ms)
        due_ms = min(replies_from_ms + self.tx_time_per_byte * n_bytes, self.packet_start_time + self.packet_timeout)
        wait_ms = due_ms - self.getCurrentTime()
        if wait_ms > 0.05:
            time.sleep(wait_ms / 1000.0)

    def writePort(self, packet: list[int]) -> int:  # noqa: N802
        """The SDK's write, checked against `send_deadline_s` and stamped right where the bytes
        go out (a thread held up between building a packet and writing it is caught here).
        0 bytes written when too late: the SDK reports a failed transmission. The bytes and the
        descriptor are ready before the check, and the check is followed at once by the write(2)
        (`_write_now`), not by pyserial's write (its Python before the write(2), where the thread
        could be held up past its deadline, and its wait for the descriptor after it, which made
        a write whose bytes had left return late). Every other packet first waits out late
        replies of an exchange that ended early (`_drain_stale`; 0 bytes when it cannot)."""
        data = bytes(packet)
        fd = self._open_fd()
        if self.send_deadline_s is None and not self._drain_stale():  # a goal write expects no reply
            return 0
        now = time.monotonic()
        if self.send_deadline_s is not None and now > self.send_deadline_s:
            return 0
        self.last_write_s = now
        try:
            written = self._write_now(fd, data)
        finally:
            self.last_write_end_s = time.monotonic()
        self.wire_free_ms = max(self.wire_free_ms, now * 1000.0) + self.tx_time_per_byte * written
        return written

    def _open_fd(self) -> int:
        """The open port's file descriptor; a port closed under us counts as lost (SerialException)."""
        fd = getattr(self._open_serial(), "fd", None)
        if fd is None:
            raise serial.SerialException(f"{self.port_name}: the port is not open")
        return int(fd)

    def _write_now(self, fd: int, data: bytes) -> int:
        """`data` handed to the kernel: one write(2); what a full buffer did not take (a slow or
        stuck adapter) goes through pyserial's write, with its timeout. An error is a lost port."""
        try:
            written = os.write(fd, data)
        except BlockingIOError:
            written = 0
        except OSError as error:
            raise serial.SerialException(f"{self.port_name}: write failed: {error}") from error
        if written < len(data):
            self._open_serial().write(data[written:])
        return len(data)

    def readPort(self, length: int) -> bytes:  # noqa: N802
        """Up to `length` bytes: from what an earlier read took from the kernel, else from one
        read(2) of all it holds, waiting (select) for the first byte until the packet timeout."""
        if length <= 0:
            return b""
        if len(self._rx_buffer) < length:
            fd = self._open_fd()
            chunk = self._read_available(fd)
            if not chunk and not self._rx_buffer:
                remaining_ms = self.packet_timeout - (self.getCurrentTime() - self.packet_start_time)
                if remaining_ms > 0 and select.select([fd], [], [], remaining_ms / 1000.0)[0]:
                    chunk = self._read_available(fd)
                    if not chunk:  # ready but empty: as pyserial, a device that went away
                        raise serial.SerialException(f"{self.port_name}: ready to read but returned no data")
            self._rx_buffer += chunk
        data = bytes(self._rx_buffer[:length])
        del self._rx_buffer[:length]
        return data

    def _read_available(self, fd: int) -> bytes:
        """What the kernel holds (b"" when nothing); an error other than "nothing yet" is a lost port."""
        try:
            return os.read(fd, READ_CHUNK)
        except OSError as error:
            if error.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EINTR):
                return b""
            raise serial.SerialException(f"{self.port_name}: read failed: {error}") from error
