"""The features + model stage in a child process, so it never holds the control loop's GIL.

Why a process and not a thread: feature extraction (Praat through parselmouth, MFCC in numpy)
and the model hold Python's global interpreter lock for tens of milliseconds at a time; in the
same process the control loop then misses deadlines (measured here at the default rate: 7 %
misses, 80 ms worst case with the features in a thread). The child owns the speech source too (microphone
or file), so capture, features and model share nothing with the control loop but a pipe.

Priority: the child loads its model time-shared (that computes flat out) and, once it serves
live audio, runs at `scheduler.MODEL_PRIORITY` (SCHED_FIFO below every daemon thread, where
allowed), so other work on the machine cannot hold up a pose; speak requests are prepared
time-shared, and a child that uses more than `model_child.REALTIME_CPU_SHARE` of a core gives the priority
up for good.

Messages child -> parent (`runtime.stage_messages`, pickled by `multiprocessing`):
- `Ready` once the source is open (with the bandwidth the model needs and learned from, Hz);
- `Band` once the live input's bandwidth is measured (the console shows the verdict);
- `Poses`: each pose keeps its own audio capture time (a burst's first pose is not credited with
  its last's audio); `computed_s` is when the model stage finished them (the pipe's share of
  latency starts there);
- `Beat` when no other message went for `model_child.BEAT_EVERY_S`, or at once when the source
  was lost or came back (the watchdog's "model" heartbeat; every message counts as one). Praat
  holds the GIL, so no thread of the child could beat during a Praat call: the watchdog's limit
  is instead the recipe's work period plus the config's margin (`model_stall_limit_s`), so a
  healthy child that keeps up with real time never trips it, and a stuck one trips it that long
  after its last message;
- `Speech` or `SpeechError` for speak mode, prepared beside this loop, in the preparer process of
  `runtime.speech_prep` (in the loop it would stall the stage past the watchdog's limit);
  `SpeechFirst` first for a request with a first part (say): computed in this loop, bounded
  (`speech_prep.first_part`);
- `Finished` at the end of a file; `StageFailed` on failure.
Parent -> child: `Go` once the control loop is ready (the source starts then), `Speak`, `Stop`.
Times are `time.monotonic()` seconds: CLOCK_MONOTONIC, the same in both processes.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import queue
import threading
import time
from dataclasses import replace
from multiprocessing.connection import Connection
from multiprocessing.context import SpawnProcess
from pathlib import Path
from typing import Callable

import numpy as np

from gesture_robot.errors import AudioError, CheckpointError, GestureRobotError
from gesture_robot.runtime.model_child import ModelSpec, SourceSpec, child_main
from gesture_robot.runtime.pipeline import PoseFrame
from gesture_robot.runtime.scheduler import raise_thread_priority
from gesture_robot.runtime.speech_prep import ANSWER_MARGIN_S
from gesture_robot.runtime.stage_messages import (
    Band,
    Beat,
    ChildMessage,
    DaemonMessage,
    Finished,
    Go,
    Poses,
    Ready,
    Speak,
    Speech,
    SpeechError,
    SpeechFirst,
    StageFailed,
    Stop,
)
from gesture_robot.runtime.watchdog import Watchdog

log = logging.getLogger(__name__)

READY_TIMEOUT_S = 120.0
#: Wait before restarting a failed stage, doubled after each failed restart up to the second value:
#: a stage that fails at once (a deleted model file) does not spin the CPU the control loop needs.
RESTART_BACKOFF_S = (0.5, 30.0)
_ERRORS: dict[str, type[GestureRobotError]] = {"AudioError": AudioError, "CheckpointError": CheckpointError}
#: (positions (T, J, 3), speaking (T,), samples (n,), sample_rate): a prepared utterance.
Prepared = tuple[np.ndarray, np.ndarray, np.ndarray, int]


def model_stall_limit_s(margin_s: float, work_period_s: float) -> float:
    """How long the model child may send nothing before the watchdog rests the robot.

    A child that keeps up with real time computes each burst of work (one Praat segment, one
    frame: `FeatureRecipe.work_period_seconds`) within that much audio time, so it is silent at
    most `work_period_s`; `margin_s` ([watchdog] model_stall_seconds) covers scheduling and the
    pipe. iva19_trinity: 0.5 s segments + 0.2 s = 0.7 s; the demo model (MFCC): 0.05 + 0.2 s."""
    return margin_s + work_period_s


class ModelProcess:
    """Parent side: starts the child, turns its messages into `PoseFrame`s on `poses`, and starts
    a new child when one fails (`supervise`): no request or bad input takes the stage down for good.
    """

    def __init__(
        self,
        model_spec: ModelSpec,
        source_spec: SourceSpec,
        poses: "queue.Queue[PoseFrame]",
        watchdog: Watchdog,
        stall_margin_s: float,
    ):
        """`stall_margin_s`: [watchdog] model_stall_seconds, added to the model's work period."""
        self._context = multiprocessing.get_context("spawn")
        self._model_spec = model_spec
        self._source_spec = source_spec
        self.poses = poses
        self.watchdog = watchdog
        self.stall_margin_s = stall_margin_s
        self.stall_limit_s = float("nan")  # once the model is known (`model_stall_limit_s`)
        self.lost = False
        self.finished = False
        self.error: str | None = None
        self.restarts = 0
        self.dropped_poses = 0
        self.source_name = ""
        self.sample_rate = 0
        self.fps = 0.0
        self.lookahead_s = 0.0
        self.joint_names: tuple[str, ...] = ()
        self.mean_pose: np.ndarray | None = None  # (J, 3) the model's training mean pose, once started
        self.model_name = ""
        self.band_hz: dict[str, float] = {}  # the band the model needs and learned from
        self.measured_band_hz: float | None = None
        self._speech: dict[int, Speech | SpeechError] = {}
        self._speech_first: dict[int, SpeechFirst] = {}  # say's first parts, by request
        self._pending_speech: set[int] = set()
        self._speech_ready = threading.Condition()
        self._next_request = 0
        self._send_lock = threading.Lock()
        #: The pipe to the child and the child, once started (`_spawn`; replaced on a restart).
        self._conn: Connection[DaemonMessage, ChildMessage] | None = None
        self._process: SpawnProcess | None = None
        self._went_s: float | None = None  # when the source started ("go"), monotonic s
        #: Set when the child failed, and by `stop()`: the supervisor sleeps on it, waking for nothing else.
        self._failed = threading.Event()
        self._stopping = threading.Event()

    def start(self) -> None:
        """Start the child and wait until its model is loaded and its source open."""
        self._spawn(self._source_spec)

    def _spawn(self, source_spec: SourceSpec) -> None:
        parent_conn: Connection[DaemonMessage, ChildMessage]
        parent_conn, child_conn = self._context.Pipe()
        process = self._context.Process(
            target=child_main,
            args=(child_conn, self._model_spec, source_spec, os.getpid()),
            name="gesture-robot-model",
            daemon=True,
        )
        process.start()
        child_conn.close()  # the parent keeps only its end, so the child's death reads as EOF
        if not parent_conn.poll(READY_TIMEOUT_S):
            _end(process)
            raise GestureRobotError(f"the features/model process did not start within {READY_TIMEOUT_S:.0f} s")
        try:
            message = parent_conn.recv()
        except EOFError:
            _end(process)
            raise GestureRobotError("the features/model process ended while starting (see the log above)") from None
        if not isinstance(message, Ready):
            _end(process)
            failure = message if isinstance(message, StageFailed) else StageFailed("", f"started with {message!r}")
            raise _ERRORS.get(failure.error_type, GestureRobotError)(failure.message)
        self.source_name = message.source
        self.sample_rate = message.sample_rate
        self.fps = message.fps
        self.lookahead_s = message.future_frames / message.fps
        self.joint_names = message.joint_names
        self.mean_pose, self.dataset_neutral = message.mean_pose, message.dataset_neutral
        self.model_name = message.model
        self.band_hz = {"needed_hz": message.needed_band_hz, "trained_hz": message.trained_band_hz}
        self.stall_limit_s = model_stall_limit_s(self.stall_margin_s, message.work_period_s)
        self.watchdog.set_limit("model", self.stall_limit_s)
        with self._send_lock:
            self._conn, self._process = parent_conn, process
        self.watchdog.arm("model")
        threading.Thread(target=self._read_loop, args=(parent_conn,), name="model-reader", daemon=True).start()

    def _offer(self, pose: PoseFrame) -> None:
        while True:
            try:
                self.poses.put_nowait(pose)
                return
            except queue.Full:
                try:
                    self.poses.get_nowait()
                    self.dropped_poses += 1
                except queue.Empty:
                    pass

    def _handle(self, message: ChildMessage) -> None:
        if isinstance(message, Beat):
            if message.lost != self.lost:
                self.lost = message.lost
        elif isinstance(message, Poses):
            received_s = time.monotonic()
            for i in range(message.positions.shape[0]):
                self._offer(
                    PoseFrame(
                        message.positions[i],
                        message.first_frame_index + i,
                        float(message.newest_audio_s[i]),
                        bool(message.speaking[i]),
                        message.computed_s,
                        received_s,
                        float(message.audio_level_db[i]),
                    )
                )
        elif isinstance(message, Band):
            self.measured_band_hz = message.measured_hz
        elif isinstance(message, SpeechFirst):
            with self._speech_ready:
                self._speech_first[message.request] = message
                self._speech_ready.notify_all()
        elif isinstance(message, Speech | SpeechError):
            with self._speech_ready:
                self._speech[message.request] = message
                self._pending_speech.discard(message.request)
                self._speech_ready.notify_all()
        elif isinstance(message, Finished):
            self.finished = True
            self.watchdog.disarm("model")
        elif isinstance(message, StageFailed):
            self._fail(message.message)

    def _fail(self, reason: str) -> None:
        """The child failed: the robot rests (`error` is set) until `supervise` has a new one."""
        if self._stopping.is_set() or self.error is not None:
            return
        self.error = reason
        log.error("%s: the robot rests while the features/model stage restarts", reason)
        with self._speech_ready:
            for request in self._pending_speech:
                self._speech[request] = SpeechError(
                    request,
                    "the features/model stage failed while preparing this file; it restarts, try again in a moment",
                )
            self._pending_speech.clear()
            self._speech_ready.notify_all()
        self._failed.set()

    def _read_loop(self, conn: Connection[DaemonMessage, ChildMessage]) -> None:
        from gesture_robot.runtime.scheduler import HELPER_PRIORITY

        # This thread takes the GIL 20+ times a second; time-shared, it could be preempted while
        # holding it and stall the control loop (it is started before the daemon's own threads
        # inherit the real-time policy, so it asks for it itself).
        raise_thread_priority(HELPER_PRIORITY)
        try:
            while True:
                message = conn.recv()
                if not self.finished:
                    self.watchdog.beat("model")
                self._handle(message)
        except (EOFError, OSError):
            if conn is self._conn:
                self._fail("the features/model process ended")

    def start_supervisor(self) -> None:
        """Restart failed children from now on, until `stop()`."""
        threading.Thread(target=self._supervise, name="model-supervisor", daemon=True).start()

    def _supervise(self) -> None:
        """After each failure, end the old child and start a new one (a live source resumes; a
        file resumes where real time has reached), waiting longer after each failed restart.
        This thread lives until `stop()`: on Linux a child ends with the thread that started it."""
        backoff_s = RESTART_BACKOFF_S[0]
        stop = self._stopping
        while not stop.is_set():
            self._failed.wait()
            if stop.wait(backoff_s):
                return
            with self._send_lock:
                old = self._process
            if old is not None:
                _end(old)
            self.restarts += 1
            try:
                self._spawn(self._restart_source())
                if self._went_s is not None:
                    self._send(Go())
            except (GestureRobotError, OSError) as exc:
                log.error(
                    "features/model stage restart %d failed (%s); trying again in %.0f s",
                    self.restarts,
                    str(exc).splitlines()[0],
                    backoff_s,
                )
                backoff_s = min(backoff_s * 2.0, RESTART_BACKOFF_S[1])
                continue
            backoff_s = RESTART_BACKOFF_S[0]
            self.error = None
            self._failed.clear()
            log.warning("features/model stage restarted (restart %d): gestures resume", self.restarts)

    def _restart_source(self) -> SourceSpec:
        spec = self._source_spec
        if self.finished or spec.input_path is None or self._went_s is None:
            return replace(spec, live=spec.live and not self.finished)
        return replace(spec, skip_seconds=spec.skip_seconds + time.monotonic() - self._went_s)

    def _send(self, message: DaemonMessage) -> None:
        with self._send_lock:
            if self._conn is None:
                raise BrokenPipeError("the features/model process has not been started")
            self._conn.send(message)

    def prepare_speech(self, path: str | Path, timeout_s: float = 120.0) -> Prepared:
        """(positions (T, J, 3), speaking (T,), samples, sample_rate) for a file, computed by the child."""
        request = self._ask(path, timeout_s, None)
        return _prepared(self._answer(request, path, timeout_s, lambda: request in self._speech))

    def prepare_speech_parts(
        self, path: str | Path, first_part_s: float, timeout_s: float = 120.0
    ) -> tuple[Prepared, Callable[[], tuple[np.ndarray, np.ndarray]] | None]:
        """Say's preparation in two parts: ((positions (n, J, 3), speaking (n,), samples, rate) of
        the first `first_part_s`, rest) where `rest()` waits for the whole utterance's
        (positions (T, J, 3), speaking (T,)) (T >= n; its first n the same), or None when the
        first part is all of it. Errors as `prepare_speech`'s."""
        request = self._ask(path, timeout_s, first_part_s)
        first = self._answer(request, path, timeout_s, lambda: request in self._speech_first or request in self._speech)
        if isinstance(first, SpeechFirst):  # the preparer computes the whole meanwhile

            def rest() -> tuple[np.ndarray, np.ndarray]:
                whole = self._answer(request, path, timeout_s, lambda: request in self._speech)
                return whole.positions, whole.speaking

            return _prepared(first), rest
        return _prepared(first), None

    def _ask(self, path: str | Path, timeout_s: float, first_part_s: float | None) -> int:
        if self.error is not None:
            raise GestureRobotError("the features/model stage is restarting; try again in a moment")
        with self._speech_ready:
            request = self._next_request
            self._next_request += 1
            self._pending_speech.add(request)
        try:
            self._send(Speak(request, str(path), timeout_s, first_part_s))
        except (OSError, ValueError) as exc:
            raise GestureRobotError("the features/model stage is restarting; try again in a moment") from exc
        return request

    def _answer(
        self, request: int, path: str | Path, timeout_s: float, ready: Callable[[], bool]
    ) -> Speech | SpeechFirst:
        """The reply to `request` once `ready()`: its first part, or its whole answer once that is
        in (the first part then goes unused); a `SpeechError` is raised as an `AudioError`."""
        with self._speech_ready:
            if not self._speech_ready.wait_for(ready, timeout_s + ANSWER_MARGIN_S):
                self._pending_speech.discard(request)
                raise GestureRobotError(f"preparing {path} took longer than {timeout_s:.0f} s")
            if request not in self._speech:
                return self._speech_first.pop(request)
            message = self._speech.pop(request)
            self._speech_first.pop(request, None)
        if isinstance(message, SpeechError):
            raise AudioError(message.message)
        return message

    def go(self) -> None:
        """Start the speech source (the child waits for this after "ready"). The stage is watched
        from here: before Go it sends nothing by design, however long the daemon takes to set up
        its bus and control loop after "ready" (0.36-0.41 s at load 7-11: "model stalled" at the
        control loop's first cycle, and the robot rested at start)."""
        self._went_s = time.monotonic()
        self._send(Go())
        self.watchdog.arm("model")

    @property
    def pid(self) -> int | None:
        return None if self._process is None else self._process.pid

    def stop(self) -> None:
        self._stopping.set()
        self._failed.set()  # wakes the supervisor, which then ends
        try:
            self._send(Stop())
        except (OSError, ValueError, AttributeError):
            pass
        if self._process is not None:
            _end(self._process)


def _prepared(answer: Speech | SpeechFirst) -> Prepared:
    return answer.positions, answer.speaking, answer.samples, answer.sample_rate


def _end(process: SpawnProcess, grace_s: float = 5.0) -> None:
    """Wait for a child to exit, then terminate it, then kill it: it never outlives its parent."""
    process.join(timeout=grace_s)
    if process.is_alive():
        process.terminate()
        process.join(timeout=2.0)
    if process.is_alive():
        process.kill()
        process.join(timeout=2.0)
