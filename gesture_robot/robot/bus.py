"""The one interface every servo bus implements: angles in radians outside, ticks only inside.

Callers (the safety layer's output, the runtime) only ever see radians in the robot file's joint
order. Implementations: `DynamixelBus`, `FeetechBus` (real wire protocols through the vendors'
SDKs) and `MujocoBus` (the simulated robot).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Self

import numpy as np

from gesture_robot.description import RobotDescription


@dataclass(frozen=True)
class ServoInfo:
    """What a scan finds at one id."""

    servo_id: int
    model_number: int
    model_name: str | None  # None when the model number is not one we know
    joint_name: str | None  # None when the robot file does not use this id
    position_rad: float | None  # None when it could not be read
    hardware_error: int = 0  # raw hardware-error bits (0 = none)
    errors: tuple[str, ...] = ()  # the same bits in words


@dataclass
class ServoHealth:
    """Slow-changing state of one servo, read by the monitor a few times per second at most."""

    joint_name: str
    temperature_c: float | None = None
    voltage_v: float | None = None
    load_fraction: float | None = None  # -1..1 of the rated torque
    hardware_error: int = 0
    errors: tuple[str, ...] = ()
    responding: bool = True


#: A goal write waits for a bus held by another transaction (the monitor's health read) at most
#: this share of the control period: a goal that would leave later than that is not sent at
#: all, and the caller's limiter plans the next one from what really left (a goal that leaves
#: late breaks its own acceleration and jerk at the servo). The control loop counts a write that
#: left this much after its planned time as late (`MotionLimiter.sent_at`).
WRITE_BUDGET_SHARE = 0.1


@dataclass
class BusStats:
    """Counters a bus keeps so the runtime and `bench` can report them."""

    writes: int = 0
    reads: int = 0
    failed_writes: int = 0
    failed_reads: int = 0
    retries: int = 0
    reconnects: int = 0
    refused_writes: int = 0  # goals refused because the servos must be re-seeded first
    stale_writes: int = 0  # goals not sent because they would have left after their deadline
    busy_writes: int = 0  # goals not sent because another transaction held the bus past the budget
    reads_cut_short: int = 0  # present-position reads given up at their deadline (the next goal was due)
    reseeds: int = 0  # (re)connects and torque-ons that found the servos elsewhere
    not_responding: set[str] = field(default_factory=set)


class ServoBus(ABC):
    """Open, scan, torque, write all goals in one sync write, read state, close.

    Implementations must be safe to call from one control thread and one monitor thread at the
    same time (one lock around every transaction), must never block `write_goals` for longer than
    one control cycle, and must survive a pulled cable (report, reconnect with backoff).
    """

    def __init__(self, robot: RobotDescription):
        self.robot = robot
        self.stats = BusStats()
        #: time.monotonic() just before the last goal write went onto the wire (None: no wire, e.g.
        #: simulation): when the command really left, whatever delays its caller afterwards.
        self.last_goal_sent_s: float | None = None
        #: time.monotonic() just after that write returned: the bytes left between the two stamps.
        self.last_goal_sent_end_s: float | None = None

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.robot.joint_names

    @abstractmethod
    def open(self) -> None:
        """Open the port (or world). Raises `BusError` with the fix when it cannot."""

    #: Set by `close()`: whether every servo confirmed torque off (False when the port was gone,
    #: so the caller does not claim a torque-off that never reached the servos).
    torque_off_confirmed: bool = False
    #: Set by `close()`: the joints whose servos did not confirm torque off.
    torque_off_unconfirmed: tuple[str, ...] = ()

    @abstractmethod
    def close(self) -> None:
        """Disable torque (with retries) and release the port. Safe to call twice."""

    @abstractmethod
    def scan(self, ids: Iterable[int] | None = None) -> list[ServoInfo]:
        """Ping ids (a range or any iterable; default: the robot file's) and report what answers."""

    @abstractmethod
    def enable_torque(self, enabled: bool) -> None:
        """Torque on or off for every joint of the robot file."""

    @abstractmethod
    def write_goals(self, goal_rad: np.ndarray, not_after_s: float | None = None) -> bool:
        """One sync write of goal angles (rad, robot joint order). False when the write failed, or
        when it would go on the wire after `not_after_s` (time.monotonic(); a goal planned for
        an earlier moment that leaves late breaks its own acceleration at the servo), in which
        case nothing is sent. Buses without a wire ignore `not_after_s`."""

    @abstractmethod
    def read_positions(self, not_after_s: float | None = None) -> np.ndarray:
        """Present angles (rad, robot joint order); NaN for every joint whose read failed. With
        `not_after_s` (time.monotonic()) the read waits for no reply after it (NaN for those
        servos, which do not count as silent for it): the control cycle's next goal is due.
        Buses without a wire ignore it."""

    #: Joints (robot order, bool (n,)) whose servos the last goal write went to; None: all of them.
    last_goal_applied: np.ndarray | None = None

    def take_unapplied(self) -> list[tuple[int, float]]:
        """[(joint index, since_s), ...] once each: that joint's servo applied no goal sent at or
        after `since_s` (time.monotonic), found since the last call (it lost power, was reset or
        went silent; the goals were sent, the servo never acted on them). For the record."""
        return []

    def take_reseed(self) -> np.ndarray | None:
        """Where the servos are after a (re)connect or torque-on (rad, robot order, NaN for the
        joints it does not concern), once; None when nothing happened. Until it is taken the bus
        refuses goals, so no goal planned from before the event reaches a servo: the caller
        re-seeds its limiter from it and plans the next goal from there. (Buses that cannot lose
        their servos never have one.)"""
        return None

    @abstractmethod
    def read_health(self) -> list[ServoHealth]:
        """Temperature, voltage, load and hardware errors per joint (slow; call from the monitor)."""

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
