"""The servo-side judge puts each goal on the write that carried it, matched by content.

An op3 soak run (load 15-20, the starved machine) failed the servo-side check with a 41.7x
acceleration and 2.6x velocity in the late-cycle phase while the record, at its send times, kept
every limit. Kept evidence of the same failure, made on purpose (a stall of the emulator's own
process), showed why: the emulator's thread, held up ~20 ms, read two goals together under one
stamp taken 0.1 ms after the host stamped a third write whose bytes had not yet come (the host
stamps just before its write). Matching goals to sends by stamps alone put the two on the last two
sends before the stamp, one send too late each, and every later goal stayed one send late; at the
next late cycle the shifted times made a smooth step look like a jump. Here the same reads are
made with their stamps on a virtual clock (`ServoEmulator.receive`), so the case happens every
run: the stamps-only judge reports the breach that is not there, the content-matched one does not,
and a real burst (the host sending goals together) is still caught.

A goal is matched to the writes that carried it to its servo (the record's `carried`), not to
those the record says it applied: the bus marks the goals since a servo's last answer as not
applied once it finds the servo silent, and a servo that only stopped answering applied them.
"""

from __future__ import annotations

import numpy as np
from fault_helpers import HeadYawWire, LimitCheck, RecordSends, arrivals_from_record, received_limit_check

from gesture_robot.description import load_robot
from gesture_robot.robot.ticks import TickMap
from gesture_robot.runtime.recorder import CommandRecorder
from gesture_robot.sim import dxl_wire
from gesture_robot.sim.emulator import ServoEmulator

PERIOD_S = 0.01
#: The stalled read: goals STALLED_AT and the next one read together, stamped just after the host
#: stamped the write after them (its bytes come in the next read).
STALLED_AT = 40
#: A late cycle later on: this write is never sent (the cycle before it ran 10 ms late).
SKIPPED = 60


def _motion(host_bunched: bool = False, stalled_start: bool = False) -> tuple[ServoEmulator, dict[str, np.ndarray]]:
    """HeadYaw moving smoothly, one Write per cycle handed to the emulator with its read stamps,
    and the record the host would have written of it (`sent_t`, `commanded`). `stalled_start`:
    the emulator read the torque-on and the first 20 goals together, 0.3 s late."""
    sends_s = 100.1 + PERIOD_S * np.delete(np.arange(100), SKIPPED)
    torque_on_s = sends_s[20] + 0.1 if stalled_start else 100.0
    wire = HeadYawWire(torque_on_s)
    angles = wire.start_rad + 0.3 * (1 - np.cos(np.pi * (sends_s - sends_s[0]))) ** 2  # v <= 1.9 rad/s, a <= 9 rad/s^2
    if host_bunched:  # the host itself sent the next four cycles' goals 20 us apart: a real jump
        sends_s[STALLED_AT + 1 : STALLED_AT + 5] = sends_s[STALLED_AT] + 2e-5 * np.arange(1, 5)
    stamps_s = sends_s + 2e-4
    stamps_s[STALLED_AT : STALLED_AT + 2] = sends_s[STALLED_AT + 2] + 1e-4
    if stalled_start:
        stamps_s[:20] = torque_on_s
    commanded = wire.receive_goals(angles, stamps_s)
    record = {"sent": np.ones(angles.size, dtype=bool), "sent_t": sends_s - 100.0, "origin_s": np.float64(100.0)}
    return wire.emulator, {**record, "commanded": commanded}


def _judged(host_bunched: bool = False, by_content: bool = True, stalled_start: bool = False) -> LimitCheck:
    emulator, record = _motion(host_bunched, stalled_start)
    robot = load_robot("nao_dynamixel")
    if by_content:
        return received_limit_check(emulator, robot, record=record)
    return received_limit_check(emulator, robot, sent_s=record["sent_t"] + 100.0)


def test_a_stalled_read_just_after_a_send_was_stamped_shifts_the_stamp_matched_goals() -> None:
    """The event is real: matched by stamps alone, the smooth motion breaks the limits."""
    shifted = _judged(by_content=False)
    assert not shifted.ok and shifted.worst["acceleration"] > 3, shifted.summary()


def test_goals_matched_by_content_are_judged_at_their_own_writes() -> None:
    judged = _judged()
    assert judged.goals_checked >= 99 and judged.ok, judged.summary()


def test_a_torque_on_read_late_with_the_first_goals_stands_before_them() -> None:
    """A starved emulator read the torque-on and the first goals 0.3 s late under one stamp; the
    goals go back to their writes, the servo's hold at torque-on before the first of them (a
    poppy_torso fault run's judge once kept the hold at its stamp: time went back, 6e5x)."""
    judged = _judged(stalled_start=True)
    assert judged.goals_checked >= 99 and judged.ok, judged.summary()


def test_goals_the_host_sent_together_still_break_the_limits_when_matched_by_content() -> None:
    burst = _judged(host_bunched=True)  # four steps in 80 us, then a step from rest
    assert not burst.ok and burst.worst["acceleration"] > 1, burst.summary()


def test_a_goal_no_write_carried_keeps_its_stamp() -> None:
    """A set-up's goal at the present position (no record row) is judged where it was read, also
    where a later write carries the same ticks (the joint stands): a soak run's judge once put it
    on that write, 250 ms after the read, and the next goal then went back in time."""
    robot = load_robot("nao_dynamixel")
    record = {
        "sent": np.ones(2, dtype=bool),
        "sent_t": np.array([0.0, 0.26]),
        "origin_s": np.float64(5.0),
        "commanded": np.tile(robot.rest_pose, (2, 1)),
    }
    sends = RecordSends.of(record, robot)
    stamps = np.array([5.0002, 5.0050, 5.2602])
    goals = np.full(3, sends.ticks[0, 0])  # the joint stands: every goal has the same ticks
    times, matched = arrivals_from_record(stamps, goals, sends, 0, 1e-3)
    assert matched.tolist() == [True, False, True]
    assert np.allclose(times, [5.0002, 5.0050, 5.2602])


#: The found-silent case: the emulator's thread reads the last STALLED_TOGETHER goals together,
#: STALL_AFTER_LAST_S after the last of them left, and the host sends nothing after them.
STALLED_TOGETHER, STALL_AFTER_LAST_S = 6, 0.052


def _stalled_until_found_silent(carried_kept: bool) -> LimitCheck:
    """HeadYaw moving, one write per cycle, until the emulator's own thread stalls: it reads the
    last writes together 52 ms after the last left. The host's reads in that stall get no reply,
    three in a row, so it counts every servo as silent, sends nothing more and marks in the record
    every goal since their last answer as not applied (`applied`), though each write carried them
    (`carried`; `carried_kept` False: a record without it). The signature of a soak round's
    nao_feetech judge, 8.4x the acceleration limit at the stall's stamp."""
    robot = load_robot("nao_dynamixel")
    tick_map = TickMap.from_robot(robot)
    emulator = ServoEmulator(robot, wire_timing=False)
    emulator.receive(dxl_wire.build_packet(1, 0x03, bytes([64, 0, 1])), 100.0, client_bps=robot.bus.baud)
    start_rad = float(tick_map.ticks_to_angles(np.array([emulator.servo(1).get("present_position")] * 14))[0])
    sends_s = 100.1 + PERIOD_S * np.arange(80)
    angles = start_rad + 0.3 * (1 - np.cos(np.pi * (sends_s - sends_s[0]))) ** 2
    stamps_s = sends_s + 2e-4
    stamps_s[-STALLED_TOGETHER:] = sends_s[-1] + STALL_AFTER_LAST_S
    for angle, at_s in zip(angles, stamps_s):
        ticks = int(np.rint(tick_map.zero_offset_ticks[0] + tick_map.direction[0] * angle * tick_map.ticks_per_rad[0]))
        emulator.receive(dxl_wire.build_packet(1, 0x03, bytes([116, 0]) + ticks.to_bytes(4, "little")), at_s)
    commanded = np.tile(robot.rest_pose, (angles.size, 1))
    commanded[:, 0] = angles
    carried = np.ones(commanded.shape, dtype=bool)
    applied = carried.copy()
    applied[-STALLED_TOGETHER - 2 :] = False  # since the last read answered, two cycles before the stall
    record = {
        "sent": np.ones(angles.size, dtype=bool),
        "sent_t": sends_s - 100.0,
        "origin_s": np.float64(100.0),
        "commanded": commanded,
        "applied": applied,
    }
    return received_limit_check(emulator, robot, record={**record, "carried": carried} if carried_kept else record)


def test_goals_a_servo_applied_before_it_was_found_silent_are_judged_at_their_writes() -> None:
    judged = _stalled_until_found_silent(carried_kept=True)
    assert judged.goals_checked >= 80 and judged.ok, judged.summary()


def test_judged_on_what_it_applied_the_stall_reads_as_a_jump() -> None:
    """The event is real: matched only to writes the record says were applied, the stalled goals
    keep their stamp and the last of them reads as one step from rest."""
    stamped = _stalled_until_found_silent(carried_kept=False)
    assert not stamped.ok and stamped.worst["acceleration"] > 3, stamped.summary()


def test_the_record_keeps_what_each_write_carried_after_the_servo_is_found_silent() -> None:
    """The recorder's side: `mark_unapplied` clears `applied`, never `carried`."""
    robot = load_robot("nao_dynamixel")
    recorder = CommandRecorder(robot, PERIOD_S)
    recorder.origin_s = 0.0
    left_out = np.ones(len(robot.joints), dtype=bool)
    left_out[3] = False  # that servo was silent already: the write left it out
    for row in range(4):
        recorder.append(row * PERIOD_S, robot.rest_pose, None, False, sent_t_s=row * PERIOD_S, applied=left_out)
    recorder.mark_unapplied(0, PERIOD_S)  # joint 0's servo found silent, its last answer at row 1
    rows = recorder.rows()
    assert rows["applied"][:, 0].tolist() == [True, False, False, False]
    assert rows["carried"][:, 0].all() and not rows["carried"][:, 3].any()
