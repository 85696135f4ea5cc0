"""Safety checked where the servo is: what the emulator received, when, against the joint limits.

Use (any test that drives a bus against a `ServoEmulator`, in-process or a daemon subprocess):

    with ServoEmulator(robot) as emulator:
        ... run the daemon / a bus against emulator.device_path, inject faults ...
        check = received_limit_check(emulator, robot)
    assert check.ok, check.summary()          # or: assert_received_within_limits(emulator, robot)
    check.worst["velocity"]                   # measured / allowed, the figure to report

What is checked, per servo, on the goals the servo accepted and applied (torque on), each at
the `time.monotonic()` at which its packet reached the emulator (`ServoEmulator.received_goals`):

- position inside [pos_min, pos_max] of the robot file (a servo found outside, after a sag or
  at start, may only come back in: no goal further out than the one before);
- velocity, acceleration and jerk as divided differences over the real arrival times
  (v = dp/dt over one interval; a = 2 (v_i - v_{i-1}) / (t_i - t_{i-2}); j = 3 (a_i - a_{i-1}) /
  (t_i - t_{i-3})): exact for a polynomial of that degree, and by the mean value theorem a sampled
  trajectory whose derivatives stay inside the limits gives divided differences inside them. At
  a uniform period they are the limiter's own finite differences.
- Each torque-on starts a new segment: the servo holds where it is (the emulator logs a goal at
  the present position), at rest, so the first goals after (re)connecting or power loss are
  measured from where the shaft really was. A torque-off ends a segment (the shaft is free).
- Holds: a servo executes a goal at its own speed, not spread over the time since the previous
  one, so after a gap longer than `hold_gap_s` (3 control periods, `MotionLimiter`'s
  HOLD_GAP_PERIODS) the servo stood at its last goal, and the next step counts as a step from
  rest one control period long (`gesture_robot.control.limits.held_segments`, the limiter's model).
  A goal 5 s after the previous one (a cable pulled and plugged back) must still be a small step.
- A goal carried by a write the record marks `late` (held up between the port's deadline check
  and the wire: ARCHITECTURE.md's "what the host cannot bound" (1)) that reached the servo later
  than the write began (past the jitter; one that came at once is an ordinary goal) is checked
  for position and for velocity over the time it really had, not for the acceleration and jerk
  that end at it (its lateness reads as the stream slowing down for one step). One held up past
  the hold gap reaches a servo that stopped, and its step reads as one from rest: left out the
  same way where its write began within the hold gap after the goal before (a write that began
  later was planned from rest, and is judged as such). Every goal after it is judged in full
  (tests/test_late_write_judge.py).

Tolerances, and why (the allowed value is the limit plus what these two errors can explain):
- Tick resolution: a goal is the commanded angle rounded to a tick, so each position carries up
  to q/2 (q = 2 pi / ticks_per_rev: 1.5 mrad at 4096 ticks/rev). A first difference carries up
  to q, and the errors propagate through the divided differences. With dt the control period
  that alone allows 2 q / dt^2 of acceleration and 4 q / dt^3 of jerk (~31 rad/s^2 and ~6100
  rad/s^3 at config/default.toml's period): a 12-bit encoder sampled once a period cannot
  resolve the jerk limit (600 rad/s^3) from the received samples, so
  the jerk check catches gross violations (a full step squeezed in after a late write: 10^4 x)
  rather than small ones; velocity is resolved to q / dt (3 % of 5 rad/s) and acceleration to
  about one limit.
- Arrival timing: the emulator stamps a packet when its serving thread reads it, up to
  `arrival_jitter_s` after the host's write (a thread wake-up; the pty itself is instantaneous,
  and wire time at the baud rate is the same for every sync write of one size, so it cancels).
  Each interval may be off by 2 jitter: velocity allows vmax (dt + 2 jitter) + q per step, and
  the same relative slack (times the measured rate, capped at the limit) enters the higher
  differences. The default 1 ms covers a loaded 2-core machine with the daemon in its own
  process; an in-process daemon shares the GIL with the emulator and needs more. Given the
  daemon's record (`record=`), each goal is matched to the write that carried it by its content
  (`arrivals_from_record`) and judged between that write's two stamps (just before and just after
  the wire write: a write held up inside it shows) plus the jitter; a stamp later than that is the
  emulator's own stall, not the wire's. Given only the send stamps (`sent_s`), goals are matched
  by stamps (`arrivals_from_sends`), which a stall ending just after a send was stamped can shift
  by a send. Goals the host itself sent close together are judged as sent either way.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import NamedTuple, Self

import numpy as np

from gesture_robot.config import load_config
from gesture_robot.control.limiter import HOLD_GAP_PERIODS
from gesture_robot.control.limits import held_segments
from gesture_robot.description import RobotDescription, load_robot
from gesture_robot.robot.ticks import TickMap
from gesture_robot.sim import dxl_wire
from gesture_robot.sim.emulator import ServoEmulator

#: See the module docstring: how late the emulator may stamp a packet after the host wrote it.
DEFAULT_ARRIVAL_JITTER_S = 1e-3
#: The daemon's control period (config/default.toml's [control] rate): the hold samples' spacing.
DEFAULT_CONTROL_PERIOD_S = load_config().control.control_period_s
QUANTITIES = ("position", "velocity", "acceleration", "jerk")


@dataclass
class Violation:
    quantity: str
    joint: str
    time_s: float
    ratio: float  # measured / allowed (> 1 is a violation)

    def __str__(self) -> str:
        return f"{self.joint} {self.quantity} {self.ratio:.3g}x allowed at t={self.time_s:.4f}"


@dataclass
class LimitCheck:
    """Worst measured/allowed ratio per quantity over all servos (<= 1 everywhere: ok).

    `worst_raw` holds the same ratios against the bare limits (no tolerance), the figure to
    compare runs by; `violations` lists every sample over its allowed value (the first 50).
    """

    worst: dict[str, float] = field(default_factory=lambda: dict.fromkeys(QUANTITIES, 0.0))
    worst_raw: dict[str, float] = field(default_factory=lambda: dict.fromkeys(QUANTITIES, 0.0))
    violations: list[Violation] = field(default_factory=list)
    goals_checked: int = 0
    segments: int = 0
    #: Goals carried by a write the record marks late whose own step was not judged for
    #: acceleration and jerk (`_check_segment`): what the host cannot bound.
    late_own_steps: int = 0

    @property
    def ok(self) -> bool:
        return not self.violations and self.goals_checked > 0

    def summary(self) -> str:
        ratios = ", ".join(f"{q} {self.worst[q]:.3g} (raw {self.worst_raw[q]:.3g})" for q in QUANTITIES)
        lines = [f"{self.goals_checked} goals in {self.segments} torque-on segments; worst measured/allowed: {ratios}"]
        if self.late_own_steps:
            lines[0] += f"; {self.late_own_steps} goals of late writes judged for position and velocity only"
        lines += [str(v) for v in self.violations[:10]]
        return "\n".join(lines)

    def _note(self, quantity: str, joint: str, times: np.ndarray, ratio: np.ndarray, raw: np.ndarray) -> None:
        if ratio.size == 0:
            return
        self.worst[quantity] = max(self.worst[quantity], float(np.max(ratio)))
        self.worst_raw[quantity] = max(self.worst_raw[quantity], float(np.max(raw)))
        for index in np.flatnonzero(ratio > 1.0):
            if len(self.violations) < 50:
                self.violations.append(Violation(quantity, joint, float(times[index]), float(ratio[index])))


class Segment(NamedTuple):
    """One torque-on stretch of one servo's applied goals; `hold_first`: its first goal is the
    emulator's own hold at torque-on (the present position, logged with the torque switch), which
    no goal write of the host carried."""

    time_s: np.ndarray
    goal_ticks: np.ndarray
    hold_first: bool


def torque_on_segments(
    emulator: ServoEmulator, servo_id: int, since_s: float = -math.inf, together_as_last: bool = True
) -> list[Segment]:
    """The servo's applied goals split at torque switches: [Segment(time_s (k,), goal_ticks (k,), hold_first)].

    Goals before the first torque switch in the log form a segment of their own. Goals that
    arrived together (one read, one time stamp) count as the last of them: that is the one the
    servo acts on (`together_as_last=False` keeps them all, for `arrivals_from_sends`).
    """
    goals, torque = emulator.received_goals(), emulator.received_torque()
    mine = (goals.servo_id == servo_id) & (goals.time_s >= since_s)
    goal_t, goal_ticks, goal_order = goals.time_s[mine], goals.goal_ticks[mine], goals.order[mine]
    switch_order = torque.order[torque.servo_id == servo_id]
    switched_on = torque.enabled[torque.servo_id == servo_id]
    segment_of = np.searchsorted(switch_order, goal_order)  # switches logged before each goal
    segments = []
    for value in np.unique(segment_of):
        mask = segment_of == value
        t, ticks = goal_t[mask], goal_ticks[mask]
        hold_first = bool(value > 0 and switched_on[value - 1] and goal_order[mask][0] == switch_order[value - 1] + 1)
        last_of_time = np.append(t[1:] != t[:-1], True) if together_as_last else np.ones(t.size, dtype=bool)
        segments.append(Segment(t[last_of_time], ticks[last_of_time], hold_first))
    return segments


def arrivals_from_sends(
    arrivals_s: np.ndarray, sent_s: np.ndarray, lag_s: float, after_s: float = -math.inf
) -> tuple[np.ndarray, np.ndarray]:
    """Arrival times with the emulator's own stalls taken out, using the host's wire stamps: (times, keep).

    `sent_s` (time.monotonic of the same machine: a record's `sent_t + origin_s`) are when the
    bus put each sync write on the wire. A packet cannot arrive before it was sent, and a pty
    delivers each write at once; only the emulator's serving thread, stalled on a busy
    machine, reads several together under one stamp (a stall longer than the hold gap would
    otherwise read as the servo standing still and then taking the whole stall's motion in one
    period). n goals stamped alike are n consecutive sends, one each, in order: the last n sends
    before the stamp (the thread woke late), or, where those are taken by earlier goals, the n
    after the last one taken. The latter covers a stamp earlier than the sends themselves: the
    thread stamps when it wakes, before it takes its lock, so when it woke for another packet (a
    read request after the previous goal) and then waited on the lock, the goals written meanwhile
    carry that earlier stamp; they were read before the next stamp, so their sends must precede it.
    Each goal is put at its own send, plus up to `lag_s` when stamped later. Where the record has
    too few sends, the goals keep their stamp and the last of them counts (`keep`). Goals the host
    wrote close together keep their close sends and are judged on them. Sends at or before
    `after_s` carried no goal of these (a torque-on hold's stamp: the bus reads the torque back
    before it sends a goal). `sent_s` sorted, the stamps' clock."""
    arrivals = np.asarray(arrivals_s, dtype=np.float64)
    times, keep = arrivals.copy(), np.ones(arrivals.size, dtype=bool)
    latest_sends = np.searchsorted(sent_s, arrivals, side="right") - 1
    starts = np.flatnonzero(np.append(arrivals.size > 0, arrivals[1:] != arrivals[:-1]))  # each group's first goal
    ends = np.append(starts[1:], arrivals.size)
    claimed = int(np.searchsorted(sent_s, after_s, side="right")) - 1  # the newest send matched so far
    for begin, end in zip(starts, ends):
        count = int(end - begin)
        first = max(claimed + 1, int(latest_sends[begin]) - count + 1)
        last = first + count - 1
        read_by_s = arrivals[end] if end < arrivals.size else math.inf  # the next wake came after this read
        if last < sent_s.size and sent_s[last] <= read_by_s:
            sends = sent_s[first : last + 1]
            times[begin:end] = np.clip(arrivals[begin:end], sends, sends + lag_s)
            claimed = last
        else:
            keep[begin : end - 1] = False
    return times, keep


#: How long after its send the emulator may read a goal and still be matched to it (s): a stall
#: of the emulator's own process (its thread waiting for the GIL or its lock on a loaded machine).
MAX_READ_DELAY_S = 0.5
#: How long before its send a goal may be stamped (s): the emulator's thread stamps when it wakes,
#: then waits for its lock, which a test may hold (tests/test_stopped_daemon.py: 60 ms).
MAX_EARLY_STAMP_S = 0.1


class RecordSends(NamedTuple):
    """The goal writes a daemon's `--record` says left: when each left the host (`time_s`, the
    bus's stamp before the write, time.monotonic), when the write returned (`end_s`; the bytes
    went out in between), each servo's goal in ticks (`ticks` (sends, servos), the record's
    command through the bus's tick map) and whether the write carried it (`to_servo`: the record's
    `carried`, False where the servo was left out of the write). Not its `applied`, which the bus
    clears afterwards for the goals since a servo's last answer when it is found silent: a servo
    that only stopped answering (an emulator stalled past three reads, a broken return line)
    applied them all the same, and those goals, left unmatched, would be judged at the stall's
    stamp (a soak run's nao_feetech judge: six writes read together 52 ms late, 8.4x the
    acceleration limit; judged at their writes, 0.38x). Older records without `carried`: `applied`."""

    time_s: np.ndarray
    end_s: np.ndarray
    ticks: np.ndarray
    to_servo: np.ndarray
    late: np.ndarray  # (sends,): the record's `late` (returned past its slip), False where it has none

    @classmethod
    def of(cls, record: dict[str, np.ndarray], robot: RobotDescription) -> RecordSends:
        sent = record["sent"].astype(bool)
        origin_s = float(record["origin_s"])
        time_s = record["sent_t"][sent] + origin_s
        end_s = record["sent_end_t"][sent] + origin_s if "sent_end_t" in record else time_s
        tick_map = TickMap.from_robot(robot)
        wide = np.full(len(robot.joints), np.inf)  # the bus admits a joint found outside its limits
        ticks = np.array([tick_map.angles_to_ticks(row, -wide, wide) for row in record["commanded"][sent]])
        carried = record.get("carried", record.get("applied"))
        to_servo = carried[sent].astype(bool) if carried is not None else np.ones(ticks.shape, dtype=bool)
        end_s = np.where(np.isfinite(end_s), end_s, time_s)
        late = record["late"][sent].astype(bool) if "late" in record else np.zeros(time_s.size, dtype=bool)
        shape = (-1, len(robot.joints))
        return cls(time_s, end_s, ticks.reshape(shape), to_servo.reshape(shape), late)


def arrivals_from_record(
    stamps_s: np.ndarray, goal_ticks: np.ndarray, sends: RecordSends, joint_index: int, lag_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """`matched_sends` as (times, matched): matched False where no send carried the goal."""
    times, send_of = matched_sends(stamps_s, goal_ticks, sends, joint_index, lag_s)
    return times, send_of >= 0


def matched_sends(
    stamps_s: np.ndarray, goal_ticks: np.ndarray, sends: RecordSends, joint_index: int, lag_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Each goal one servo applied matched to the write that carried it, by its content.

    The servo applies its goals in the order they were sent, so the k-th goal it applied is the
    first send after the (k-1)-th's that carried the same ticks to it and left no later than the
    emulator read it (before its next read, whose stamp bounds it, and at most `MAX_EARLY_STAMP_S`
    after the stamp) and not more than `MAX_READ_DELAY_S` before. A matched goal is judged where
    it really reached the servo: a pty delivers a write at once, so between its send and the
    write's return, plus `lag_s` (the emulator stamps when its thread reads; a stamp later than
    that is its own stall, a stamp earlier is a read that woke before the bytes came). Unlike
    matching by stamps alone (`arrivals_from_sends`), nothing here depends on how close a send's
    stamp lies to a read: a stalled emulator that read two goals together just after a third was
    stamped, but before its bytes came, had each put on the send after its own, and every goal
    after them too (made on purpose: 60x the acceleration limit judged, 0.6x matched by content;
    the signature of a soak's op3 breach, 41.7x, that its record did not have). A goal no
    send carried (a set-up's goal at the present position) keeps its stamp. Returns (times, send
    index in `sends` of each goal's write, -1 where none carried it)."""
    stamps = np.asarray(stamps_s, dtype=np.float64)
    times, send_of = stamps.copy(), np.full(stamps.size, -1, dtype=np.int64)
    sent_ticks = np.where(sends.to_servo[:, joint_index], sends.ticks[:, joint_index], -1)  # -1: no tick value
    next_read_s = np.append(stamps[1:], np.inf)
    for later in range(stamps.size - 2, -1, -1):  # the next read with a stamp of its own
        if stamps[later + 1] == stamps[later]:
            next_read_s[later] = next_read_s[later + 1]
    pointer = 0
    for k in range(stamps.size):
        start = max(pointer, int(np.searchsorted(sends.time_s, stamps[k] - MAX_READ_DELAY_S)))
        stop = int(np.searchsorted(sends.time_s, min(next_read_s[k], stamps[k] + MAX_EARLY_STAMP_S), side="right"))
        same = np.flatnonzero(sent_ticks[start:stop] == goal_ticks[k])
        if same.size == 0:
            continue
        send = start + int(same[0])
        times[k] = np.clip(stamps[k], sends.time_s[send], sends.end_s[send] + lag_s)
        send_of[k], pointer = send, send + 1
    return np.maximum.accumulate(times) if times.size else times, send_of  # an unmatched goal after a moved one


class JudgedSegment(NamedTuple):
    """One torque-on segment of one joint as the judge sees it: the emulator's own stamps
    (`stamped_s`), the times it judges them at (`time_s`: corrected with the wire stamps where
    given) and the goals (ticks and rad), (k,) each."""

    joint_index: int
    stamped_s: np.ndarray
    time_s: np.ndarray
    goal_ticks: np.ndarray
    angles_rad: np.ndarray
    #: (k,): carried by a write the record marks late (`late_mask`); all False without a record.
    late: np.ndarray
    #: (k,): when the write that carried each goal began (its stamp after the port's deadline
    #: check, time.monotonic); NaN where no write of the record carried it, or without a record.
    began_s: np.ndarray


def judged_segments(
    emulator: ServoEmulator,
    robot: RobotDescription,
    arrival_jitter_s: float = DEFAULT_ARRIVAL_JITTER_S,
    since_s: float = -math.inf,
    sent_s: np.ndarray | None = None,
    record: dict[str, np.ndarray] | None = None,
    control_period_s: float = DEFAULT_CONTROL_PERIOD_S,
) -> list[JudgedSegment]:
    """Every applied goal (arrived at or after `since_s`), per joint and torque-on segment, at
    the time the judge puts it: matched to its write by content where a `record` is given
    (`arrivals_from_record`), by the wire stamps alone where only `sent_s` is
    (`arrivals_from_sends`), else at the emulator's stamps."""
    tick_map = TickMap.from_robot(robot)
    sends = RecordSends.of(record, robot) if record is not None else None
    corrected = sends is not None or sent_s is not None
    judged = []
    for index in range(len(robot.joints)):
        sid = tick_map.servo_ids[index]
        tick_rad = 1.0 / float(tick_map.ticks_per_rad[index])
        for times, ticks, hold_first in torque_on_segments(emulator, sid, since_s, together_as_last=not corrected):
            stamped = times
            if corrected:
                times, own = times.copy(), np.ones(times.size, dtype=bool)
                sent = hold_first  # the hold keeps its stamp: it has no send of its own
                late = np.zeros(times.size, dtype=bool)
                began = np.full(times.size, np.nan)
                if sends is not None:
                    times[sent:], send_of = matched_sends(times[sent:], ticks[sent:], sends, index, arrival_jitter_s)
                    # Its write marked late, and it did reach the servo later than that write began.
                    of = np.maximum(send_of, 0)
                    arrived_late = times[sent:] > sends.time_s[of] + arrival_jitter_s
                    late[sent:] = (send_of >= 0) & sends.late[of] & arrived_late
                    began[sent:] = np.where(send_of >= 0, sends.time_s[of], np.nan)
                    if hold_first and times.size > 1:
                        # The torque-on came before the first goal's write (the bus reads it back
                        # first); an emulator stalled past both stamped it late: the servo stood
                        # from at least one period before that goal (the limiter's own seed).
                        times[0] = min(times[0], times[1] - control_period_s)
                else:
                    assert sent_s is not None
                    after_s = times[0] if hold_first else -math.inf
                    times[sent:], own[sent:] = arrivals_from_sends(
                        times[sent:], np.sort(sent_s), arrival_jitter_s, after_s
                    )
                keep = np.flatnonzero(own)
                last = np.append(times[keep][1:] != times[keep][:-1], True)  # moved onto one time: the last counts
                keep = keep[last]
                stamped, times, ticks, late, began = stamped[keep], times[keep], ticks[keep], late[keep], began[keep]
            else:
                late, began = np.zeros(times.size, dtype=bool), np.full(times.size, np.nan)
            angles = (ticks - tick_map.zero_offset_ticks[index]) * tick_map.direction[index] * tick_rad
            judged.append(JudgedSegment(index, stamped, times, ticks, angles, late, began))
    return judged


def received_limit_check(
    emulator: ServoEmulator,
    robot: RobotDescription,
    arrival_jitter_s: float = DEFAULT_ARRIVAL_JITTER_S,
    since_s: float = -math.inf,
    control_period_s: float = DEFAULT_CONTROL_PERIOD_S,
    sent_s: np.ndarray | None = None,
    record: dict[str, np.ndarray] | None = None,
) -> LimitCheck:
    """Check every applied goal (arrived at or after `since_s`) against `robot`'s limits, for an
    emulator in a busy process judged where each goal really reached it: `record` (the daemon's
    `--record`, loaded: each goal matched to its write by content, `arrivals_from_record`), or
    `sent_s`, the bus's wire stamps alone (`arrivals_from_sends`)."""
    tick_map = TickMap.from_robot(robot)
    check = LimitCheck()
    for segment in judged_segments(emulator, robot, arrival_jitter_s, since_s, sent_s, record, control_period_s):
        index = segment.joint_index
        tick_rad = 1.0 / float(tick_map.ticks_per_rad[index])
        _check_joint(
            check,
            robot,
            index,
            segment.time_s,
            segment.angles_rad,
            tick_rad,
            arrival_jitter_s,
            control_period_s,
            late=segment.late,
            began_s=segment.began_s,
        )
    return check


def sample_limit_check(
    robot: RobotDescription,
    arrivals_s: np.ndarray,
    positions_rad: np.ndarray,
    tick_rad: float,
    arrival_jitter_s: float = DEFAULT_ARRIVAL_JITTER_S,
    control_period_s: float = DEFAULT_CONTROL_PERIOD_S,
) -> LimitCheck:
    """The same check on goals given directly: `positions_rad` (k, n) in robot joint order reaching
    the servos at `arrivals_s` (k,), one torque-on segment, each goal carrying up to half a
    `tick_rad` of rounding. For checks on a virtual clock, where the arrivals are modelled."""
    check = LimitCheck()
    times = np.asarray(arrivals_s, dtype=np.float64)
    for index in range(len(robot.joints)):
        _check_joint(
            check,
            robot,
            index,
            times,
            np.asarray(positions_rad)[:, index],
            tick_rad,
            arrival_jitter_s,
            control_period_s,
        )
    return check


def _check_joint(
    check: LimitCheck,
    robot: RobotDescription,
    index: int,
    times: np.ndarray,
    angles: np.ndarray,
    tick_rad: float,
    arrival_jitter_s: float,
    control_period_s: float,
    late: np.ndarray | None = None,
    began_s: np.ndarray | None = None,
) -> None:
    """One torque-on segment of one joint, cut at its holds (`held_segments`). `late` (k,): goals
    carried by a write the record marks late, whose own step `_check_segment` judges for position
    and velocity only. `began_s` (k,): when each goal's write began (NaN: unknown). A late goal
    that starts a stretch after a hold is left out of its acceleration and jerk only where its
    write began within the hold gap after the goal before: it passed its deadline check as a
    step of a going motion, and only its hold-up inside the write (ARCHITECTURE.md, "what the
    host cannot bound" (1)) made it reach a servo that had stopped. A write that began after the
    gap was planned from rest, and its goal is judged as one."""
    check.segments += 1
    check.goals_checked += int(times.size)
    limits = (
        robot.pos_min[index],
        robot.pos_max[index],
        robot.vel_max[index],
        robot.acc_max[index],
        robot.jerk_max[index],
    )
    late = np.zeros(times.size, dtype=bool) if late is None else np.asarray(late, dtype=bool)
    began = np.full(times.size, np.nan) if began_s is None else np.asarray(began_s, dtype=np.float64)
    hold_gap_s = HOLD_GAP_PERIODS * control_period_s
    for t, p, first in held_segments(times, angles, control_period_s, hold_gap_s):
        own_late = np.concatenate((np.zeros(3, dtype=bool), late[first : first + t.size - 3]))
        # A stretch's first goal is a step from rest; its lateness explains it only where that
        # lateness is what made the servo stop (its write began within the gap: see above).
        own_late[3] = bool(own_late[3] and first > 0 and began[first] - times[first - 1] <= hold_gap_s)
        _check_segment(check, robot.joints[index].name, t, p, tick_rad, arrival_jitter_s, limits, own_late)


def _check_segment(
    check: LimitCheck,
    joint: str,
    t: np.ndarray,
    p: np.ndarray,
    q: float,
    jitter: float,
    limits: tuple[float, float, float, float, float],
    own_late: np.ndarray | None = None,
) -> None:
    """One stretch of motion (three hold samples first): every sample against every limit.

    A goal in `own_late` (its write was held up inside the wire write, after the deadline check:
    it reached the servo anywhere between the write's two stamps, later than it was planned for)
    is judged for position and for velocity over the time it really had, but not for the
    acceleration and jerk that end at it: a goal arriving late is the stream slowing down for
    one step, which no host can bound (ARCHITECTURE.md, "what the host cannot bound" (1)); the
    servo's own profile bounds the shaft there. What follows it is judged in full: any goal
    within the hold gap after it carries the late step in its own differences."""
    pos_min, pos_max, vel_max, acc_max, jerk_max = limits
    outside = np.maximum(pos_min - p, p - pos_max)
    # Position: ratio = distance past the limit / half a tick (the rounding a goal may carry).
    # A servo that an outside force left past its limit (a sag without power, a start there: its
    # torque-on hold is logged where it stands) may stand there and come in; no goal may take it
    # further out than the one before.
    allowed = np.maximum(0.0, np.concatenate((outside[:1], outside[:-1])))
    past = np.maximum(0.0, outside - allowed) / (q / 2)
    check._note("position", joint, t, past, past)
    dt = np.diff(t)
    if dt.size == 0 or np.any(dt <= 0):
        dt = np.maximum(dt, 1e-9)
    step = np.diff(p)
    v = step / dt
    # Velocity: |step| <= vmax (dt + 2 jitter) + q, exactly.
    check._note(
        "velocity", joint, t[1:], np.maximum(0.0, np.abs(step) - q) / (vel_max * (dt + 2 * jitter)), np.abs(v) / vel_max
    )
    v_err = q / dt + np.minimum(np.abs(v), vel_max) * 2 * jitter / dt
    exempt = np.zeros(t.size, dtype=bool) if own_late is None else np.asarray(own_late, dtype=bool)
    check.late_own_steps += int(np.count_nonzero(exempt))
    a, a_err = _check_next_difference(check, "acceleration", joint, t, 2, v, v_err, acc_max, jitter, exempt[2:])
    _check_next_difference(check, "jerk", joint, t, 3, a, a_err, jerk_max, jitter, exempt[3:])


def _check_next_difference(
    check: LimitCheck,
    name: str,
    joint: str,
    t: np.ndarray,
    order: int,
    lower: np.ndarray,
    lower_err: np.ndarray,
    limit: float,
    jitter: float,
    exempt: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The `order`-th difference (acceleration from velocity, jerk from acceleration) against its
    limit, past the noise its lower one's error bound `lower_err` carries; returns it and its own
    error bound, for the next order. `exempt`: the samples, ending at a late write's goal, left
    out of the check (`_check_segment`); their values still enter the next order."""
    span = t[order:] - t[:-order]
    value = order * np.diff(lower) / span
    noise = order * (lower_err[1:] + lower_err[:-1]) / span
    judged = ~exempt
    check._note(
        name,
        joint,
        t[order:][judged],
        (np.maximum(0.0, np.abs(value) - noise) / (limit * (1 + 2 * jitter / span)))[judged],
        (np.abs(value) / limit)[judged],
    )
    return value, noise + np.minimum(np.abs(value), limit) * 2 * jitter / span


def assert_received_within_limits(emulator: ServoEmulator, robot: RobotDescription, **kwargs) -> LimitCheck:
    """`received_limit_check`, asserting it found goals and no violation; returns it for figures."""
    check = received_limit_check(emulator, robot, **kwargs)
    assert check.goals_checked > 0, "the servos received no goal"
    assert not check.violations, check.summary()
    return check


class HeadYawWire:
    """nao_dynamixel's HeadYaw (id 1) on an emulator fed Protocol 2.0 writes read at stamps the
    test chooses: the judge's own tests make a record's events (a stalled read, a held-up write)
    exactly, with no timing of this machine in them."""

    def __init__(self, torque_on_s: float):
        self.robot = load_robot("nao_dynamixel")
        self.tick_map = TickMap.from_robot(self.robot)
        self.emulator = ServoEmulator(self.robot, wire_timing=False)
        torque_on = dxl_wire.build_packet(1, 0x03, bytes([64, 0, 1]))
        self.emulator.receive(torque_on, torque_on_s, client_bps=self.robot.bus.baud)
        present = np.array([self.emulator.servo(1).get("present_position")] * len(self.robot.joints))
        #: Where HeadYaw stood when its torque came on (rad).
        self.start_rad = float(self.tick_map.ticks_to_angles(present)[0])

    def receive_goals(self, angles: np.ndarray, stamps_s: np.ndarray) -> np.ndarray:
        """Each of `angles` (rad) written as HeadYaw's Goal Position and read at its stamp; returns
        the record's `commanded` for them (every other joint at rest)."""
        tick_map = self.tick_map
        for angle, at_s in zip(angles, stamps_s):
            ticks = int(
                np.rint(tick_map.zero_offset_ticks[0] + tick_map.direction[0] * angle * tick_map.ticks_per_rad[0])
            )
            self.emulator.receive(dxl_wire.build_packet(1, 0x03, bytes([116, 0]) + ticks.to_bytes(4, "little")), at_s)
        commanded = np.tile(self.robot.rest_pose, (len(angles), 1))
        commanded[:, 0] = angles
        return commanded


def as_hardware(emulator: ServoEmulator) -> None:
    """Servos are hardware: nothing preempts them. Gives the emulator's serving thread a real-time
    priority above the control loop's where allowed (root or an rtprio limit), so a packet's
    arrival is stamped when it arrives even on a loaded machine; elsewhere it does nothing."""
    try:
        os.sched_setscheduler(emulator._thread.native_id, os.SCHED_FIFO, os.sched_param(30))
    except (AttributeError, PermissionError, OSError):
        pass


#: The starvation harness (issue 19.2): how many busy processes share the machine with the daemon,
#: how long each stop of the daemon lasts, and about how often one comes.
BUSY_PROCESSES = 2
STARVED_STOP_S = 0.05
STARVED_EVERY_S = 3.0


class Starvation:
    """A machine that does not leave the `daemon` alone: `busy` processes spinning at its own nice
    level, and the daemon frozen (SIGSTOP) for `stop_s` every `every_s` seconds, give or
    take a third (`seed`: a soak run's own schedule), from `__enter__` to `__exit__`. `busy=0,
    every_s=None`: a quiet machine, the same interface. `stopped(s)` freezes it once more for a
    test's own late cycles, never overlapping one of ours (a SIGCONT of one would end the other).

    The thread that stops and continues runs at a real-time priority where allowed, so a stop lasts
    what it says even with the busy processes running; elsewhere it can only last longer."""

    def __init__(
        self,
        daemon: subprocess.Popen,
        busy: int = BUSY_PROCESSES,
        stop_s: float = STARVED_STOP_S,
        every_s: float | None = STARVED_EVERY_S,
        seed: int = 0,
    ):
        self.daemon, self.busy, self.stop_s, self.every_s = daemon, busy, stop_s, every_s
        self._random = np.random.default_rng(seed)
        self._lock = threading.Lock()
        self._done = threading.Event()
        self._busy_processes: list[subprocess.Popen] = []
        self._thread: threading.Thread | None = None
        self.stops = 0  # the harness's own stops, for the report

    def __enter__(self) -> Self:
        nice = os.getpriority(os.PRIO_PROCESS, self.daemon.pid)
        for _ in range(self.busy):
            spinner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
            os.setpriority(os.PRIO_PROCESS, spinner.pid, nice)
            self._busy_processes.append(spinner)
        if self.every_s is not None:
            self._thread = threading.Thread(target=self._stop_now_and_then, name="starvation", daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join()
        for spinner in self._busy_processes:
            spinner.kill()
            spinner.wait()

    def stopped(self, seconds: float) -> None:
        """Freeze the daemon for `seconds` (a late cycle: the OS did not run it)."""
        with self._lock:
            if self.daemon.poll() is not None:  # gone (and its pid perhaps someone else's)
                return
            self.daemon.send_signal(signal.SIGSTOP)
            try:
                time.sleep(seconds)
            finally:
                self.daemon.send_signal(signal.SIGCONT)

    def _stop_now_and_then(self) -> None:
        with contextlib.suppress(AttributeError, PermissionError, OSError):
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(40))
        assert self.every_s is not None
        while not self._done.wait(self.every_s * self._random.uniform(2 / 3, 4 / 3)):
            self.stopped(self.stop_s)
            self.stops += 1
