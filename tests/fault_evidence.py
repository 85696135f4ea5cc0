"""The evidence of a run the servo-side judge failed, kept for whoever reads it afterwards.

A soak (tools/soak.sh) runs the fault matrix many times, and a breach in one run of sixty says
nothing once the run's folder is gone. `keep_evidence` writes, into a folder of its own:
`received.npz` (every goal and torque switch the emulator applied with its arrival stamp, the
bus's wire stamps, the fault phases' start times), the daemon's `--record` and its log, and
`judge.txt`: the judge's summary and, for each violation, the goals of that joint around it
(the emulator's stamp, the time the judge put it at, the goal) beside the record's rows of the
same moments (when each was planned, when it left, what the limiter bounded it for, late or
not, applied or not, carried or not), and the cycles that sent nothing in between. From that
one can tell a goal that reached the servo late from one the host sent too close to the
previous one.
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import numpy as np
from fault_helpers import DEFAULT_ARRIVAL_JITTER_S, JudgedSegment, LimitCheck, Violation, judged_segments

from gesture_robot.description import RobotDescription
from gesture_robot.runtime.recorder import limit_ratios
from gesture_robot.sim.emulator import ServoEmulator

#: Where a soak keeps the evidence of failing runs (tools/soak.sh sets it per round).
EVIDENCE_ENV = "GESTURE_ROBOT_EVIDENCE_DIR"
#: Set to 1 to keep every run's evidence, breached or not (the near misses).
EVIDENCE_ALWAYS_ENV = "GESTURE_ROBOT_EVIDENCE_ALWAYS"
#: How many goals before and after a violation the report shows.
GOALS_BEFORE, GOALS_AFTER = 6, 3
#: How many violations the report explains (the summary lists the rest).
EXPLAINED = 8


def evidence_if_breached(
    emulator: ServoEmulator,
    robot: RobotDescription,
    check: LimitCheck,
    record: dict[str, np.ndarray],
    folder: Path,
    name: str,
    phases: list[tuple[str, float]],
) -> Path | None:
    """Keep a run's evidence where the servo-side judge or the record's own check found a breach;
    returns its judge.txt, None if kept none. Every run's with GESTURE_ROBOT_EVIDENCE_ALWAYS=1 (to
    study near misses). Kept in the soak's folder for this round, as `name`, where
    GESTURE_ROBOT_EVIDENCE_DIR names one, else in `folder`/evidence beside the run's files
    (`folder`'s daemon.log and run.npz are kept with it)."""
    ratios = limit_ratios(record)
    breached = bool(check.violations) or max(ratios[k] for k in ("velocity", "acceleration", "jerk")) > 1 + 1e-3
    if not breached and os.environ.get(EVIDENCE_ALWAYS_ENV) != "1":
        return None
    where = Path(os.environ[EVIDENCE_ENV]) / name if os.environ.get(EVIDENCE_ENV) else folder / "evidence"
    files = {"daemon.log": folder / "daemon.log", "run.npz": folder / "run.npz"}
    return keep_evidence(where, emulator, robot, check, record, files, phases)


def keep_evidence(
    folder: Path,
    emulator: ServoEmulator,
    robot: RobotDescription,
    check: LimitCheck,
    record: dict[str, np.ndarray],
    files: dict[str, Path],
    phases: list[tuple[str, float]],
    arrival_jitter_s: float = DEFAULT_ARRIVAL_JITTER_S,
) -> Path:
    """Write the evidence of one judged run to `folder` (made if missing); returns judge.txt.
    `record`: the loaded --record; `files`: other files to keep (name -> path), e.g. its log."""
    folder.mkdir(parents=True, exist_ok=True)
    origin_s = float(record["origin_s"])
    sent_s = record["sent_t"][record["sent"]] + origin_s
    goals, torque = emulator.received_goals(), emulator.received_torque()
    np.savez(
        folder / "received.npz",
        goal_time_s=goals.time_s,
        goal_servo_id=goals.servo_id,
        goal_ticks=goals.goal_ticks,
        goal_order=goals.order,
        torque_time_s=torque.time_s,
        torque_servo_id=torque.servo_id,
        torque_enabled=torque.enabled,
        torque_order=torque.order,
        sent_s=sent_s,
        origin_s=np.float64(origin_s),
        phase_names=np.array([name for name, _ in phases]),
        phase_start_s=np.array([start for _, start in phases], dtype=np.float64),
    )
    for name, path in files.items():
        if path.exists():
            shutil.copyfile(path, folder / name)
    segments = judged_segments(emulator, robot, arrival_jitter_s, record=record)
    lines = [check.summary(), "", f"times in s since the record's origin ({origin_s:.4f} monotonic)", ""]
    lines += [f"phase {name} from {start - origin_s:.4f}" for name, start in phases]
    for violation in check.violations[:EXPLAINED]:
        lines += ["", *explain(violation, robot, segments, record)]
    report = folder / "judge.txt"
    report.write_text("\n".join(lines) + "\n")
    return report


def explain(
    violation: Violation, robot: RobotDescription, segments: list[JudgedSegment], record: dict[str, np.ndarray]
) -> list[str]:
    """The goals of the violation's joint around it, each beside the record row that sent it."""
    index = robot.joint_names.index(violation.joint)
    found = [s for s in segments if s.joint_index == index and np.any(s.time_s == violation.time_s)]
    if not found:
        return [f"{violation}: no judged goal at that time"]
    segment = found[0]
    at = int(np.flatnonzero(segment.time_s == violation.time_s)[0])
    lo, hi = max(0, at - GOALS_BEFORE), min(segment.time_s.size, at + GOALS_AFTER + 1)
    origin_s = float(record["origin_s"])
    lines = [
        f"== {violation}",
        "   stamped    judged     dt_ms   ticks  goal_rad |"
        "   row  planned    left       left_by    bounded_for late applied carried cmd_rad",
    ]
    for k in range(lo, hi):
        dt_ms = (segment.time_s[k] - segment.time_s[k - 1]) * 1e3 if k > 0 else math.nan
        goal = (
            f"{'>' if k == at else ' '}{segment.stamped_s[k] - origin_s:10.4f} {segment.time_s[k] - origin_s:10.4f} "
            f"{dt_ms:7.2f} {int(segment.goal_ticks[k]):6d} {segment.angles_rad[k]:+.4f}"
        )
        lines.append(f"{goal} | {_row_of(record, segment.time_s[k] - origin_s, index)}")
    start, end = segment.time_s[lo] - origin_s, segment.time_s[hi - 1] - origin_s
    unsent = np.flatnonzero(~record["sent"] & (record["t"] >= start) & (record["t"] <= end))
    lines.append("   cycles that sent nothing: " + (", ".join(f"{record['t'][r]:.4f}" for r in unsent) or "none"))
    return lines


def _row_of(record: dict[str, np.ndarray], judged_t: float, joint: int) -> str:
    """The record row whose send is nearest before `judged_t` (record time), in one line."""
    sent = np.flatnonzero(record["sent"])
    if sent.size == 0:
        return "no row sent"
    before = sent[record["sent_t"][sent] <= judged_t + 1e-9]
    row = int(before[-1]) if before.size else int(sent[0])
    left_by = record["sent_end_t"][row] if "sent_end_t" in record else math.nan
    return (
        f"{row:5d} {record['t'][row]:10.4f} {record['sent_t'][row]:10.4f} {left_by:10.4f} "
        f"{record['limited_t'][row]:10.4f} "
        f"{'late' if record['late'][row] else '    '} {bool(record['applied'][row, joint])!s:7} "
        f"{bool(record.get('carried', record['applied'])[row, joint])!s:7} "
        f"{record['commanded'][row, joint]:+.4f}"
    )
