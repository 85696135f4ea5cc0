"""The child side of the features + model stage (`runtime.model_process`, which starts it and
documents the messages): open the speech source, load the model, serve poses and speak requests.

Apart from the parent side because the two never run in one process: this module is what the
spawned interpreter runs (`child_main`), the parent only starts, reads and restarts it.
"""

from __future__ import annotations

import logging
import select
import time
from multiprocessing.connection import Connection
from multiprocessing.connection import wait as wait_for_messages
from typing import TYPE_CHECKING, Callable, TypeAlias

import numpy as np

from gesture_robot.blas import use_threads
from gesture_robot.errors import GestureRobotError
from gesture_robot.retarget.neutral import stored_neutral
from gesture_robot.runtime import stage_messages as messages
from gesture_robot.runtime.child_start import die_with_parent, load_sampling_model
from gesture_robot.runtime.pipeline import GesturePipeline
from gesture_robot.runtime.scheduler import MODEL_PRIORITY, raise_thread_priority, use_time_sharing
from gesture_robot.runtime.speech_prep import SpeechPreparer, first_part_reply, warm_first_part
from gesture_robot.runtime.stage_messages import ModelSpec, SourceSpec

if TYPE_CHECKING:
    from gesture_robot.audio.sources import FileSource, MicrophoneSource
    from gesture_robot.model.protocol import PoseModel

log = logging.getLogger(__name__)

#: The child's heartbeat (s) between computations (the parent's watchdog counts every message).
BEAT_EVERY_S = 0.05
#: The most the live loop waits for its next pose's samples (a pose period is 50 ms): a source
#: that stalls still lets it beat well within the parent's watchdog ([watchdog] model_stall_seconds).
POSE_WAIT_S = 0.075
#: The most of one core the child may use at its real-time priority, over each `CPU_WINDOW_S`: a
#: model too heavy for the machine would otherwise hold a core at it, and the kernel's real-time
#: throttling (95 % of each second by default) would then stall the control loop too. Beyond it
#: the child runs time-shared for good. (The whole daemon with the demo model, both processes,
#: uses about a fifth of a core.)
REALTIME_CPU_SHARE = 0.5
CPU_WINDOW_S = 1.0


class CpuShare:
    """The calling thread's CPU time over wall time, one `window_s` at a time."""

    def __init__(self, window_s: float = CPU_WINDOW_S):
        self.window_s = window_s
        self.restart()

    def restart(self) -> None:
        """Begin a new window now (what came before, e.g. time-shared work, does not count)."""
        self._start_wall_s = time.monotonic()
        self._start_cpu_s = time.thread_time()

    def completed_window(self) -> float | None:
        """The share of the window just completed, or None while it runs."""
        wall_s = time.monotonic() - self._start_wall_s
        if wall_s < self.window_s:
            return None
        share = (time.thread_time() - self._start_cpu_s) / wall_s
        self.restart()
        return share

    def exclude(self, cpu_s: float) -> None:
        """Leave out work that was asked for and bounded (say's first parts): only the live
        stream's own load decides whether it may keep the real-time priority."""
        self._start_cpu_s += cpu_s


def _open_source(spec: SourceSpec, model: PoseModel) -> FileSource | MicrophoneSource | None:
    from gesture_robot.audio.sources import FileSource, MicrophoneSource

    if not spec.live:
        return None
    if spec.input_path is not None:
        return FileSource(
            spec.input_path,
            spec.block_seconds,
            trailing_silence_s=spec.trailing_silence_s,
            skip_seconds=spec.skip_seconds,
        )
    # A negative delay asks for the model's lookahead (`--delay-audio`).
    delay = (
        model.future_frames / model.fps
        if spec.delay_output_s is not None and spec.delay_output_s < 0
        else spec.delay_output_s
    )
    return MicrophoneSource(
        spec.device,
        model.recipe.sample_rate,
        spec.block_seconds,
        delay_output_s=delay,
        output_device=spec.output_device,
    )


def live_lag_message(lookahead_s: float, delay_output_s: float | None) -> str:
    """What a live listener should know: gestures come `lookahead_s` after the speech they belong to."""
    lag = f"live microphone: gestures trail the speech by {lookahead_s:.2f} s (the model's lookahead)"
    if delay_output_s is not None:
        return f"{lag}; the voice is replayed delayed to match (--delay-audio)"
    return (
        f"{lag}; --delay-audio replays the voice to the speakers {lookahead_s:.2f} s late so that "
        "listeners hear it in sync with the gestures"
    )


#: The child's end of its pipe to the daemon.
DaemonConnection: TypeAlias = "Connection[messages.ChildMessage, messages.DaemonMessage]"


def _readable(conn: DaemonConnection) -> Callable[[], bool]:
    """`conn.poll()` (a message or the parent's end of the pipe is waiting) at the cost of one
    poll(2): the loop asks twice a pose, and `Connection.poll` builds a selector each time (49 us
    of the child's CPU a call, measured live). A message is read whole by `recv`, so the pipe's
    descriptor being readable is all `Connection.poll` checks too."""
    poller = select.poll()
    poller.register(conn.fileno(), select.POLLIN)
    return lambda: bool(poller.poll(0))


def _serve(
    conn: DaemonConnection,
    source: FileSource | MicrophoneSource | None,
    pipeline: GesturePipeline | None,
    preparer: SpeechPreparer,
    realtime: bool,
    model: PoseModel,
    model_spec: ModelSpec,
) -> None:
    """`realtime`: whether this thread runs at `MODEL_PRIORITY` (it gives it up for good once it
    uses more than `REALTIME_CPU_SHARE` of a core)."""
    cpu = CpuShare()
    message_waiting = _readable(conn)
    last_beat = 0.0
    lost_sent: bool | None = None
    finished_sent = False
    band_sent = False
    while True:
        while message_waiting():
            message = conn.recv()
            if isinstance(message, messages.Stop):
                return
            if isinstance(message, messages.Speak):
                cpu.exclude(_take_speak(conn, message, preparer, model, model_spec))
        for reply in preparer.replies():
            conn.send(reply)
        now = time.monotonic()
        lost = bool(source is not None and source.lost)
        # Every message is a beat to the parent: a Beat goes out only when nothing else did for
        # BEAT_EVERY_S, or at once when the source is lost or back (live, the poses' 20 a second
        # are the beat: half the messages, and the parent's reader woke for each).
        if now - last_beat >= BEAT_EVERY_S or lost != lost_sent:
            conn.send(messages.Beat(lost))
            last_beat, lost_sent = now, lost
        if source is None or pipeline is None or finished_sent:  # a source always has its pipeline
            # Wake for a request or the preparer's answer at once: say's first sound waits on both.
            wait_for_messages([conn, *preparer.connections()], timeout=0.02)
            continue
        source.supervise()
        chunk = source.read(*_next_read(pipeline, model_spec.speak_requests))
        poses = pipeline.push(chunk.samples, chunk.newest_sample_time_s)
        share = cpu.completed_window() if realtime else None
        if share is not None and share > REALTIME_CPU_SHARE:
            realtime = not use_time_sharing()
            log.warning(
                "the features/model stage used %.0f %% of a core over %.0f s: too much for a "
                "real-time priority; it runs time-shared from now on",
                100 * share,
                cpu.window_s,
            )
        if poses:
            conn.send(
                messages.Poses(
                    np.stack([p.positions for p in poses]),
                    poses[0].frame_index,
                    tuple(float(p.newest_audio_s) for p in poses),
                    tuple(bool(p.speaking) for p in poses),
                    time.monotonic(),
                    tuple(float(np.float32(p.audio_level_db)) for p in poses),
                )
            )
            last_beat = time.monotonic()
        if not band_sent and pipeline.bandwidth.measured_hz is not None:
            conn.send(messages.Band(float(pipeline.bandwidth.measured_hz)))
            band_sent = True
        if source.finished:
            conn.send(messages.Finished())
            finished_sent = True


def _next_read(pipeline: GesturePipeline, requests: bool) -> tuple[float, int]:
    """(timeout, at least how many samples) of the loop's next read. Where no request can come
    (no say/speak), the blocks before the one that can complete the next pose are read together
    and that one alone: two wake-ups per pose instead of one per audio block, and the pose is
    computed from the same last block as before, at the same moment (`samples_to_next_pose`).
    A request waits for at most the 20 ms of a plain read, as before."""
    ahead = pipeline.samples_to_next_pose() - pipeline.stamp_samples
    if requests or ahead <= 0:
        return 0.02, 1
    return POSE_WAIT_S, ahead


def _take_speak(
    conn: DaemonConnection, message: messages.Speak, preparer: SpeechPreparer, model: PoseModel, model_spec: ModelSpec
) -> float:
    """A speak request: to the preparer (beside this loop, never in it); one with a first part
    (say) has that part computed here first, bounded work (`speech_prep.first_part`). Returns
    the CPU seconds this thread spent on it."""
    cpu_s = time.thread_time()
    if message.first_part_s is not None:
        reply = first_part_reply(model, model_spec, message.request, message.path, message.first_part_s)
        conn.send(reply)
        if not isinstance(reply, messages.SpeechFirst):
            return time.thread_time() - cpu_s  # an error, or the first part was all of it
    preparer.submit(message.request, message.path, message.timeout_s)
    return time.thread_time() - cpu_s


def child_main(conn: DaemonConnection, model_spec: ModelSpec, source_spec: SourceSpec, parent_pid: int) -> None:
    """Entry point of the child process."""
    from gesture_robot.runtime.signals import ignore_stop_signals

    die_with_parent(parent_pid)
    # A child restarted by the supervisor (a real-time thread) inherits its policy: loading the
    # model computes flat out, so it starts time-shared.
    use_time_sharing()
    ignore_stop_signals()  # the parent decides when to stop
    logging.basicConfig(
        level=model_spec.log_level, format="%(asctime)s %(levelname)-7s %(name)s: %(message)s", datefmt="%H:%M:%S"
    )
    source = None
    preparer = SpeechPreparer(model_spec)
    try:
        early = model_spec.speak_requests and not source_spec.live
        if early:
            preparer.start()  # say / speak mode: its model loads beside this one's, for the first rest
        use_threads(model_spec.torch_threads)  # BLAS (and a torch model's torch): gesture_robot/blas.py
        live_path = model_spec.live_model_path if source_spec.live else None
        model = load_sampling_model(live_path or model_spec.model_path, model_spec.sampling)
        source = _open_source(source_spec, model)
        pipeline = None
        from gesture_robot.audio.sources import FileSource

        starts_at_go = isinstance(source, FileSource)
        if source is not None and not starts_at_go:
            source.start()  # a microphone opens now, so "no device" errors reach the parent at once
            log.info("%s", live_lag_message(model.future_frames / model.fps, source_spec.delay_output_s))
        if source is not None:
            pipeline = GesturePipeline(
                model,
                source.sample_rate,
                model_spec.vad_aggressiveness,
                model_spec.silence_to_rest_seconds,
                model_spec.analysis_phases,
            )
        if model_spec.speak_requests:
            warm_first_part(model, model_spec)  # before "ready": the watchdog is not armed yet
        name = "none" if source is None else getattr(getattr(source, "device", None), "name", source_spec.input_path)
        conn.send(
            messages.Ready(
                sample_rate=0 if source is None else source.sample_rate,
                source=str(name),
                fps=float(model.fps),
                future_frames=int(model.future_frames),
                work_period_s=float(model.recipe.streaming_twin().work_period_seconds),
                joint_names=tuple(model.joint_names),
                mean_pose=np.asarray(model.mean_pose, dtype=np.float64),
                model=str(model.name),
                needed_band_hz=float(model.needed_audio_band_hz),
                trained_band_hz=float(model.trained_audio_band_hz),
                dataset_neutral=stored_neutral(model.provenance),
            )
        )
        # Audio starts flowing only once the parent's control loop is ready for it, so a file
        # played in real time is not half over before the robot listens.
        while True:
            message = conn.recv()
            if isinstance(message, messages.Stop):
                return
            if isinstance(message, messages.Go):
                break
        if model_spec.speak_requests and not early:
            preparer.start()  # a live run: as before, once the control loop is ready
        # From here on the child's work is paced by the audio; at a real-time priority below the
        # daemon's threads, other work on the machine cannot hold up a pose (the source's own
        # thread, started now, inherits it). Without a source (say, speak mode) the loop computes
        # only say's first parts (bounded, `speech_prep.first_part`) at that priority, so the
        # first sound does not wait for the rest of a loaded machine.
        realtime = (source is not None or model_spec.speak_requests) and raise_thread_priority(MODEL_PRIORITY)
        if source is not None and starts_at_go:
            source.start()
        elif source is not None:
            source.read(timeout_s=0.0)  # drop what the microphone heard while the robot was not ready
        _serve(conn, source, pipeline, preparer, realtime, model, model_spec)
    except GestureRobotError as exc:
        conn.send(messages.StageFailed(type(exc).__name__, str(exc)))
    except Exception as exc:  # reported to the parent, which rests the robot
        conn.send(messages.StageFailed(type(exc).__name__, f"features/model process failed: {exc!r}"))
    finally:
        preparer.close()
        if source is not None:
            source.stop()
        conn.close()
