"""Retarget + safety + bus stage: one cycle per control period, on absolute deadlines.

Each cycle: take the poses the model stage finished, play them out at the model's rate
(`PosePlayout`), retarget each to robot angles as it falls due and hand it to the
`GestureController`; decide whether the robot should gesture or rest (speech activity,
watchdog stalls, a lost microphone, the API, shutdown), step the controller (whose
`MotionLimiter` is the only source of commands), write the goals in one sync write, account
latency/jitter, record. The cycle reuses its arrays; the only allocations are the controller's.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections import deque
from typing import Callable, Protocol

import numpy as np

from gesture_robot.control.controller import GestureController
from gesture_robot.description import RobotDescription
from gesture_robot.robot.bus import ServoBus
from gesture_robot.runtime.alignment import CycleAligner
from gesture_robot.runtime.clocks import Clock, MonotonicClock
from gesture_robot.runtime.goal_writes import SENT, SKIPPED, GoalWrites, WriteResult
from gesture_robot.runtime.latency import PoseStamps, RuntimeStats
from gesture_robot.runtime.pipeline import PoseFrame
from gesture_robot.runtime.playout import PosePlayout
from gesture_robot.runtime.recorder import CommandRecorder
from gesture_robot.runtime.scheduler import DeadlineScheduler, raise_thread_priority
from gesture_robot.runtime.telemetry import Telemetry
from gesture_robot.runtime.watchdog import Watchdog

log = logging.getLogger(__name__)

#: A shutdown blend ends when every joint is this close to rest (rad) ...
REST_TOLERANCE_RAD = 0.01
#: ... and slower than this (rad/s) ...
REST_SPEED_RAD_S = 0.01
#: ... or after this long, whichever is first (the limiter keeps every limit either way).
SHUTDOWN_BLEND_MAX_S = 4.0


class TargetFeeder(Protocol):
    """A source of targets that runs first in each cycle (speak mode): it offers the loop targets
    (`loop.offer_target`) and returns True while it owns them (live poses are then dropped)."""

    def feed(self, now_s: float, loop: "ControlLoop") -> bool: ...


class PoseRetargeter(Protocol):
    """What the loop asks of its retargeter (`Retargeter`, or say's `WordRetargeter` over one)."""

    def frame(self, positions: np.ndarray) -> np.ndarray: ...


class ControlLoop:
    """One control cycle per `run_cycle(now_s)`; `run(stop)` loops on a `DeadlineScheduler`.

    `rest_reasons()` (optional) returns why the robot must rest right now besides silence (e.g.
    "microphone lost"); present positions are read at most every `present_read_every_s`
    seconds (0: every cycle, for the simulated bus; longer for a serial bus, where a read costs
    wire time), counted in cycles of the controller's period so the interval holds at any rate.
    """

    def __init__(
        self,
        robot: RobotDescription,
        bus: ServoBus,
        controller: GestureController,
        retargeter: PoseRetargeter,
        poses: "queue.Queue[PoseFrame]",
        clock: Clock,
        fps: float,
        watchdog: Watchdog,
        stats: RuntimeStats,
        recorder: CommandRecorder | None,
        *,
        bus_stall_s: float,
        rest_reasons: Callable[[], list[str]] | None = None,
        present_read_every_s: float = 0.0,
        feeder: TargetFeeder | None = None,
        stop_bus_wait_s: float = 0.0,
        align_to_poses: bool = False,
    ):
        self.robot = robot
        self.bus = bus
        self.controller = controller
        self.retargeter = retargeter
        self.poses = poses
        self.playout = PosePlayout(fps)
        #: On the machine's clock only: moves the cycles to just after the poses' arrivals.
        self.aligner = (
            CycleAligner(controller.control_period_s) if align_to_poses and isinstance(clock, MonotonicClock) else None
        )
        self.clock = clock
        self.watchdog = watchdog
        self.stats = stats
        self.recorder = recorder
        self.rest_reasons = rest_reasons or (lambda: [])
        self.present_every = max(1, int(round(present_read_every_s / controller.control_period_s)))
        self.gestures_enabled = True
        self._idle_mode = getattr(controller, "idle", "rest")  # the configured silence behaviour
        self.feeder = feeder
        self.telemetry: Telemetry | None = None  # the console's rings (`runtime.telemetry`), when served
        self.played_pose: PoseFrame | None = None  # the newest live pose handed to the controller
        self.force_rest = False  # set at shutdown
        #: At a stop the rest blend waits this long more for a bus it cannot reach ([control]
        #: stop_bus_wait_seconds): the servos rest once it is back, before torque goes off.
        self.stop_bus_wait_s = stop_bus_wait_s
        self.realtime = False  # True when the loop got SCHED_FIFO
        self.next_due_s: float | None = None  # when the next cycle's goal is due (`run` sets it)
        self.t0_s: float | None = None
        self.newest_audio_s = float("nan")  # of the newest frame that has moved a command
        #: (time after which a frame moves commands, its stamps from audio capture on), oldest first.
        self._audio_in_effect: deque[tuple[float, PoseStamps]] = deque()
        self._starting: list[PoseStamps] = []
        self._taken_s: dict[int, float] = {}  # frame index -> the cycle that took it off the queue
        self._last_show_at_s: float | None = None
        self.speaking = False
        self._speaking_at: deque[tuple[float, bool]] = deque()
        self.last_commanded = robot.rest_pose.copy()
        #: Each cycle's goal write and its skips (`runtime.goal_writes`).
        self.writes = GoalWrites(robot, bus, controller, clock)
        self._seed_to_record: np.ndarray | None = None
        self._present = np.full(len(robot.joints), np.nan)
        self._cycle = 0
        self._resting_reason = ""
        self.watchdog.limits_s.setdefault("bus", bus_stall_s)

    # -- per-cycle parts --
    def offer_target(
        self,
        angles_rad: np.ndarray,
        speaking: bool,
        newest_audio_s: float,
        show_at_s: float,
        stamps: PoseStamps | None = None,
        superseded: tuple[PoseStamps, ...] = (),
    ) -> None:
        """A 20 fps frame (robot order, rad) for the controller to reach at `show_at_s`, with
        its speech activity and the capture time of the newest audio behind it (`stamps`: that
        and the times it passed each stage, where known). `superseded`: older poses the robot
        goes past for this one (they came late together); each counts as reaching the bus with
        it, so a stall shows in pose latency for every pose it held up."""
        self.controller.push_frame(angles_rad, show_at_s)
        self._speaking_at.append((show_at_s, speaking))
        if self._last_show_at_s is not None and show_at_s <= self._last_show_at_s:
            return  # the controller dropped it (not after the last frame): it moves no command
        # Latency counts this frame's audio only from the first command it moves: the controller
        # interpolates from the previous frame (reached at its own show time) towards this one,
        # so a command at exactly that time is still all the previous frame's (the playout hands
        # a pose over at that very cycle); a frame with no predecessor moves commands from its
        # own show time. (Its speech activity counts from when it is shown, so speak mode's
        # frames, handed over early, do not blend in early.)
        after_s = show_at_s - 1e-9 if self._last_show_at_s is None else self._last_show_at_s
        for old in superseded:
            self._audio_in_effect.append((after_s, old))
        self._audio_in_effect.append((after_s, stamps if stamps is not None else PoseStamps(newest_audio_s)))
        self._last_show_at_s = show_at_s

    def _update_newest_audio(self, now_s: float) -> None:
        """Poses whose commands start this cycle go to `_starting` (this cycle's write is the
        first each of them moves)."""
        self._starting.clear()
        while self._audio_in_effect and self._audio_in_effect[0][0] < now_s:
            stamps = self._audio_in_effect.popleft()[1]
            self.newest_audio_s = stamps.newest_audio_s
            self._starting.append(stamps)

    def _update_speaking(self, now_s: float) -> None:
        while self._speaking_at and self._speaking_at[0][0] <= now_s:
            self.speaking = self._speaking_at.popleft()[1]

    def _take_poses(self, now_s: float) -> None:
        # While speak mode owns the targets, live poses are drained unused (the microphone may
        # well be hearing the robot's own voice).
        owned_by_feeder = self.feeder.feed(now_s, self) if self.feeder is not None else False
        while True:
            try:
                pose = self.poses.get_nowait()
            except queue.Empty:
                break
            self.playout.arrive(pose, now_s)
            self._taken_s[pose.frame_index] = now_s
            if self.aligner is not None and pose.received_s == pose.received_s:
                self.aligner.arrived(pose.received_s, now_s)
        if owned_by_feeder:
            self.playout.clear()
            self._taken_s.clear()
            return
        # A pose handed over at its due time is the frame the controller reaches one frame
        # period later, so it always interpolates between two known frames. That period starts
        # one control period before the handover, where the previous frame was reached: so this
        # very cycle's command already moves towards the new pose (pose latency: pipeline + the
        # wait for this cycle, not one cycle more), and the motion is the same, one cycle sooner.
        # A late pose is placed at this cycle (`Due.at_s`), so the same holds for it.
        lead_s = self.playout.frame_s - self.controller.control_period_s
        due = self.playout.due(now_s)
        if due is None:
            return
        pose = self.played_pose = due.pose
        self.offer_target(
            self.retargeter.frame(pose.positions),
            pose.speaking,
            pose.newest_audio_s,
            due.at_s + lead_s,
            self._stamps(pose, now_s),
            superseded=tuple(self._stamps(old, now_s) for old in due.superseded),
        )

    def _stamps(self, pose: PoseFrame, handed_s: float) -> PoseStamps:
        return PoseStamps(
            pose.newest_audio_s,
            pose.computed_s,
            pose.received_s,
            self._taken_s.pop(pose.frame_index, float("nan")),
            handed_s,
        )

    def _resting_reason_now(self) -> str:
        if self.force_rest:
            return "shutting down"
        if not self.gestures_enabled:
            return "gestures stopped (API)"
        reasons = [f"{stage} stalled" for stage in self.watchdog.stalled()] + self.rest_reasons()
        if reasons:
            return ", ".join(reasons)
        return "" if self.speaking else "silence"

    def run_cycle(self, now_s: float) -> np.ndarray:
        """One cycle at time `now_s` (seconds, the clock's base); returns the command written."""
        if self.t0_s is None:
            self.t0_s = now_s
            self._seed_to_record = self.controller.limiter.position.copy()  # where it starts
            if self.recorder is not None:
                self.recorder.origin_s = now_s
        self._take_poses(now_s)
        self._update_speaking(now_s)
        self._update_newest_audio(now_s)
        reason = self._resting_reason_now()
        if reason != self._resting_reason and reason not in ("", "silence"):
            log.warning("resting: %s", reason)
        elif self._resting_reason not in ("", "silence") and reason in ("", "silence"):
            log.warning("gesturing again (%s cleared)", self._resting_reason)
        self._resting_reason = reason
        # A fault or shutdown rests on the rest pose itself, without the idle sway.
        idle = self._idle_mode if reason in ("", "silence") else "rest"
        if self.controller.idle != idle:
            self.controller.set_idle(idle)
        self.controller.set_speaking(reason == "")
        write = self.writes.send(now_s, self.last_commanded)
        commanded, ok = write.commanded, write.outcome == SENT
        if write.reseed_rad is not None:
            self._seed_to_record = write.reseed_rad
        if ok:
            self.watchdog.beat("bus")
        if write.outcome not in SKIPPED:
            self._account_write(ok, ok and reason == "", write.written_s)
        present = None
        if self._cycle % self.present_every == 0:
            present = self.bus.read_positions(not_after_s=self._read_deadline_s(now_s))
        recorder = self.recorder  # read once: the API may swap it between cycles
        if recorder is not None:
            self._record_row(recorder, now_s - self.t0_s, write, present, reason == "")
        _mark_unapplied(self.bus, recorder, self.clock, self.t0_s)
        if ok:
            self.last_commanded = commanded
        self.stats.speaking = self.speaking
        self.stats.superseded_poses = self.playout.superseded
        self.stats.resting_reason = reason if reason != "silence" else ""
        if self.telemetry is not None:
            self._write_telemetry(self.telemetry, now_s - self.t0_s, commanded, present, reason == "")
        self._cycle += 1
        return commanded

    def _read_deadline_s(self, now_s: float) -> float | None:
        """When this cycle's present read gives up (time.monotonic; None off the machine's clock):
        two write slips before the next goal is due (a read waiting out late replies took 14-31 ms
        at load 12, and each cycle that started late after one was a gap in the goal stream)."""
        if not isinstance(self.clock, MonotonicClock):
            return None
        due_s = self.next_due_s if self.next_due_s is not None else now_s + self.controller.control_period_s
        return due_s - 2 * self.writes.send_slip_s

    def _account_write(self, ok: bool, gesturing: bool, written_s: float) -> None:
        """The write in the stats: sent or not, how stale its audio was, and the latency of each
        pose whose first command it is (while gesturing)."""
        staleness = written_s - self.newest_audio_s if gesturing else None
        self.stats.record_write(ok, staleness if staleness is not None and np.isfinite(staleness) else None)
        if gesturing:
            for stamps in self._starting:
                if np.isfinite(stamps.newest_audio_s):
                    self.stats.record_pose_latency(stamps, written_s)

    def _record_row(
        self, recorder: CommandRecorder, t_s: float, write: WriteResult, present: np.ndarray | None, gesturing: bool
    ) -> None:
        """This cycle's row of the record: times from the loop's first cycle (`t0_s`)."""
        t0 = self.t0_s if self.t0_s is not None else 0.0
        ok = write.outcome == SENT
        limited_s = self.controller.limiter.last_sent_s
        recorder.append(
            t_s,
            write.commanded,
            present,
            gesturing,
            sent_t_s=write.written_s - t0 if ok else None,
            sent_end_t_s=write.left_by_s - t0 if ok and write.left_by_s is not None else None,
            limited_t_s=limited_s - t0 if ok and limited_s is not None else None,
            present_t_s=self.clock.now() - t0 if present is not None else None,
            reseed_rad=self._seed_to_record,
            late=write.late,
            applied=self.bus.last_goal_applied if ok else None,
        )
        self._seed_to_record = None

    def _write_telemetry(
        self, telemetry: Telemetry, t_s: float, commanded: np.ndarray, present: np.ndarray | None, gesturing: bool
    ) -> None:
        telemetry.write_cycle(t_s, commanded, present, self.speaking, gesturing)
        pose = self.played_pose
        if pose is not None:
            telemetry.write_pose(t_s, pose.frame_index, pose.positions, pose.audio_level_db, pose.speaking)

    def at_rest(self) -> bool:
        output = self.controller.last_output
        still = output is None or bool(np.all(np.abs(output.velocity) < REST_SPEED_RAD_S))
        return bool(np.all(np.abs(self.last_commanded - self.robot.rest_pose) <= REST_TOLERANCE_RAD)) and still

    def run(self, stop: threading.Event, scheduler: DeadlineScheduler) -> None:
        """Loop until `stop` is set, then blend to rest (bounded time) and return."""
        self.realtime = raise_thread_priority()
        self.watchdog.arm("bus")
        while True:
            tick = scheduler.wait_next()
            self.stats.record_cycle(tick.lateness_s, tick.skipped)
            if stop.is_set() and not self.force_rest:
                self.force_rest = True
                shutdown_started = tick.started_s
            self.next_due_s = tick.deadline_s + self.controller.control_period_s
            self.run_cycle(tick.started_s)
            blend_over = self.force_rest and _rest_blend_over(
                shutdown_started, tick.started_s, self.writes.last_refused_s, self.stop_bus_wait_s
            )
            if self.force_rest and (self.at_rest() or blend_over):
                log.info(
                    "%s (%.2f s after the stop request)",
                    "at rest" if self.at_rest() else "rest blend ended",
                    tick.started_s - shutdown_started,
                )
                break
            if self.aligner is not None:
                self.aligner.steer(scheduler)
        self.watchdog.disarm("bus")


def _rest_blend_over(stop_s: float, now_s: float, last_refused_s: float | None, stop_bus_wait_s: float) -> bool:
    """The rest blend lasts `SHUTDOWN_BLEND_MAX_S` from the stop request, or from the last command
    the bus could not send (port gone, servos back and re-seeding), so servos that come back get
    their whole blend; never longer than `stop_bus_wait_s` past the first."""
    since_s = max(stop_s, last_refused_s if last_refused_s is not None else stop_s)
    return now_s - since_s > SHUTDOWN_BLEND_MAX_S or now_s - stop_s > SHUTDOWN_BLEND_MAX_S + stop_bus_wait_s


def _mark_unapplied(bus: ServoBus, recorder: CommandRecorder | None, clock: Clock, t0_s: float | None) -> None:
    """Rows the servos never applied (found without power, reset or silent since) are marked so in
    the record; the bus stamps on the machine's clock, the loop's own when it is that."""
    unapplied = bus.take_unapplied()
    if recorder is None or not unapplied or not isinstance(clock, MonotonicClock) or t0_s is None:
        return
    for joint_index, since_s in unapplied:
        recorder.mark_unapplied(joint_index, since_s - t0_s)
