"""Speak requests are prepared in a process of their own, beside the live features/model stage.

Why not in the live stage: preparing a file (read, resample, whole-file features, the model over
every frame, speech activity) takes seconds, and parts of it hold the GIL throughout: measured
here, iva19_trinity's whole-file Praat prosody held it for 1.26 s in one call for 31 s of speech,
and the demo model prepared 62 s of speech in 1.4 s. Done in the live stage's loop (or in a
thread of its process), the live source goes unread and the stage sends nothing for longer than
the watchdog's limit (0.25 s for the demo model, 0.7 s for iva19_trinity), so the robot rests in
the middle of a live run. In its own process the live stage keeps its GIL and its heartbeat, and
the preparer runs `PREPARER_NICENESS` lower, so on a busy machine it takes the CPU the live stage
leaves. A preparer that fails, even by a native crash, costs the requests it was preparing an
error answer; the next request starts a new one.

The preparer starts with the stage where speak requests can come (speak mode, `[api] speak_dirs`;
the model is loaded a second time only there), else with the first request, and serves them in
order. Messages in (`runtime.stage_messages`): the `ModelSpec` first, then `Prepare` and `Stop`;
out: what `speech_reply` answers (`Speech` or `SpeechError`), framed by `send_answer` and taken
as it arrives (`AnswerFrames`): the live stage's loop never waits for the rest of an answer.

Say's first part: an utterance to be said at once (`say`, `POST /say`) need not wait for the
model over all of it. The poses of its first `FIRST_PART_S` need only that much audio and the
model's lookahead after it (the model and the speech activity look no further), so the live
stage computes them in its own loop, at its own priority (bounded work: a few tens of ms), and
the sound starts once they are laid over and retargeted; the preparer computes the whole
meanwhile and the rest of the poses join while the first part plays (`first_part_reply`).
"""

from __future__ import annotations

import logging
import os
import pickle
import select
import socket
import struct
import subprocess
import sys
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING, Callable, TypeAlias, TypeVar

import numpy as np

from gesture_robot.errors import GestureRobotError
from gesture_robot.paths import shown
from gesture_robot.runtime.stage_messages import (
    ModelSpec,
    Prepare,
    PreparerMessage,
    Speech,
    SpeechAnswer,
    SpeechError,
    SpeechFirst,
    Stop,
)

if TYPE_CHECKING:
    from gesture_robot.audio.loading import AudioReader
    from gesture_robot.model.protocol import PoseModel

#: The live stage's end of its socket to the preparer, and the preparer's end.
ToPreparer: TypeAlias = "Connection[ModelSpec | PreparerMessage, Speech | SpeechError]"
FromLiveStage: TypeAlias = "Connection[Speech | SpeechError, ModelSpec | PreparerMessage]"

log = logging.getLogger(__name__)

#: How much lower the preparer's CPU priority is than the live stage's (nice(2) steps): it uses
#: what the live stage leaves. 10: a nice-10 process gets about 1/10 of the CPU a nice-0 one gets
#: when both want it (Linux CFS weights 1024 vs 110, kernel/sched/core.c sched_prio_to_weight).
PREPARER_NICENESS = 10
#: How much longer than a request's time-out its asker waits: the preparer's own answer (why it
#: took too long) crosses the live stage's loop and two pipes first.
ANSWER_MARGIN_S = 2.0


#: The longest file speak mode takes (s). An utterance is prepared whole (the model over every frame
#: ahead of playing, as the whole utterance is known) and played from memory, so its samples, features
#: and poses are held at once: 10 minutes of 48 kHz audio are 115 MB of float32 samples, a 6-hour
#: file 4 GB. Longer speech streams from a file with `run --input FILE`.
UTTERANCE_MAX_SECONDS = 600.0
#: How much of a file is read at once while it is checked against the limit (s).
UTTERANCE_READ_BLOCK_SECONDS = 5.0
#: An answer's frame on the socket: its length (8 bytes, big-endian), then the pickled answer.
ANSWER_HEADER = struct.Struct("!Q")
#: The most of an answer the live stage's loop takes from the socket in one pass (bytes): a
#: minute of speech is about 4 MB of samples, taken over a few passes of the loop.
ANSWER_READ_BYTES = 1 << 20


def check_utterance_length(reader: AudioReader, read_s: float | None = None) -> None:
    """Refuse a file longer than `UTTERANCE_MAX_SECONDS`: by its header's length, or, where the
    header gives none, by the `read_s` seconds read so far."""
    from gesture_robot.errors import AudioError

    header_s = None if reader.n_samples is None else reader.n_samples / reader.sample_rate
    seconds = header_s if read_s is None else read_s
    if seconds is not None and seconds > UTTERANCE_MAX_SECONDS:
        length = f"{seconds / 60:.1f} min long" if read_s is None else "longer than that"
        raise AudioError(
            f"{reader.where}: {length}, over the {UTTERANCE_MAX_SECONDS / 60:g} min an utterance may last "
            "(it is prepared and played from memory); cut it into shorter files, or play it with "
            "`gesture-robot run --input FILE`, which reads it as it goes"
        )


def read_utterance(path: str | Path) -> tuple[np.ndarray, int]:
    """The samples of a speak file and their rate, refused past `UTTERANCE_MAX_SECONDS` before it is
    read where its header gives its length, else as soon as what was read goes past it."""
    from gesture_robot.audio.loading import AudioReader

    reader = AudioReader(path)
    check_utterance_length(reader)
    blocks, samples = [], 0
    for block in reader.blocks(int(UTTERANCE_READ_BLOCK_SECONDS * reader.sample_rate)):
        samples += block.size
        check_utterance_length(reader, samples / reader.sample_rate)
        blocks.append(block)
    return np.concatenate(blocks), reader.sample_rate


def prepare_speech(model: PoseModel, spec: ModelSpec, path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Positions (T, J, 3) for a whole utterance (full lookahead), speech activity (T,) per model
    frame, the samples and their rate. `spec`: the stage's."""
    from gesture_robot.audio.vad import speech_per_frame_with

    samples, rate = read_utterance(path)
    model.bandwidth_guard().check(samples, rate, shown(path))
    positions = model.generate(samples, rate, spec.analysis_phases, where=shown(path))
    speaking = speech_per_frame_with(spec, samples, rate, positions.shape[0], model.fps)
    return positions, speaking, samples, rate


#: Say's first part (s of poses), computed in the live stage's loop: longer than the time the
#: preparer takes for the whole of a 10-word sentence on a loaded machine (0.43-0.53 s at load
#: 15, measured), so the rest is there before the first part has played.
FIRST_PART_S = 1.5
#: Audio past the first part's last frame and the model's lookahead that its poses may still
#: see (the features' analysis window, steadied inference's shifts): their latency bound is at
#: most 0.1 s (`audio.streaming`); tests/test_say_parts.py checks the poses equal the whole's.
FIRST_PART_MARGIN_S = 0.3


def first_part(
    model: PoseModel, spec: ModelSpec, path: str, first_s: float
) -> tuple[str, np.ndarray, np.ndarray, np.ndarray, int]:
    """(kind, positions (n, J, 3), speaking (n,), samples, rate) of the first `first_s` of an
    utterance: kind "speech_first", or "speech" where that part is all of it (nothing left for
    the preparer). The poses are the whole utterance's first n (the model sees no further)."""
    samples, rate = read_utterance(path)
    return first_part_of(model, spec, samples, rate, first_s, shown(path))


def first_part_of(
    model: PoseModel, spec: ModelSpec, samples: np.ndarray, rate: int, first_s: float, where: str
) -> tuple[str, np.ndarray, np.ndarray, np.ndarray, int]:
    """`first_part` of samples in memory (`where` names them in errors)."""
    from gesture_robot.audio.vad import speech_per_frame_with

    needed_s = first_s + model.future_frames / model.fps + FIRST_PART_MARGIN_S
    whole = samples.size <= needed_s * rate
    head = samples if whole else samples[: int(needed_s * rate)]
    positions = model.generate(head, rate, spec.analysis_phases, where=where)
    n = positions.shape[0] if whole else min(positions.shape[0], round(first_s * model.fps))
    speaking = speech_per_frame_with(spec, head, rate, positions.shape[0], model.fps)
    return ("speech" if whole else "speech_first"), positions[:n], speaking[:n], samples, rate


def warm_first_part(model: PoseModel, spec: ModelSpec) -> None:
    """Compute a first part once on a synthetic signal, so the first say does not pay for what a
    first call loads and allocates (measured: 1.4 s instead of 0.03 s at load 15); at espeak-ng's
    rate, so the resampling is warm too."""
    rate = 22050
    t = np.arange(int(2 * FIRST_PART_S * rate)) / rate
    first_part_of(model, spec, (0.1 * np.sin(2 * np.pi * 150 * t)).astype(np.float32), rate, FIRST_PART_S, "warm-up")


def speech_reply(model: PoseModel, spec: ModelSpec, request: int, path: str) -> Speech | SpeechError:
    """The answer to one speak request, the whole utterance prepared or why it could not be:
    whatever goes wrong is an answer, never the end."""
    return _answer_or_error(request, path, lambda: Speech(request, *prepare_speech(model, spec, path)))


def first_part_reply(model: PoseModel, spec: ModelSpec, request: int, path: str, first_s: float) -> SpeechAnswer:
    """`speech_reply` of the first `first_s` only (`first_part`): a `SpeechFirst`, or a `Speech`
    where that part is all of the utterance."""

    def answer() -> Speech | SpeechFirst:
        kind, positions, speaking, samples, rate = first_part(model, spec, path, first_s)
        return (SpeechFirst if kind == "speech_first" else Speech)(request, positions, speaking, samples, rate)

    return _answer_or_error(request, path, answer)


_Answer = TypeVar("_Answer", Speech, "Speech | SpeechFirst")


def _answer_or_error(request: int, path: str, answer: Callable[[], _Answer]) -> _Answer | SpeechError:
    try:
        return answer()
    except GestureRobotError as exc:
        return SpeechError(request, str(exc))
    except MemoryError:
        return SpeechError(request, f"{path!r}: too large to prepare in memory; give a shorter file")
    except Exception as exc:  # bad input must not end the preparer; the log keeps the details
        log.exception("preparing %r failed", path)
        return SpeechError(request, f"{path!r}: cannot be prepared ({type(exc).__name__}: {exc})")


def preparer_main(conn: FromLiveStage, model_spec: ModelSpec, parent_pid: int) -> None:
    """Entry point of the preparer process: load the model, then answer requests until `Stop`."""
    from gesture_robot.runtime.child_start import die_with_parent, load_sampling_model
    from gesture_robot.runtime.signals import ignore_stop_signals

    die_with_parent(parent_pid)  # no preparer outlives the live stage
    ignore_stop_signals()
    os.nice(PREPARER_NICENESS)
    logging.basicConfig(
        level=model_spec.log_level, format="%(asctime)s %(levelname)-7s %(name)s: %(message)s", datefmt="%H:%M:%S"
    )
    model: PoseModel | None = None
    load_error = ""
    try:
        from gesture_robot.blas import use_threads

        use_threads(model_spec.torch_threads)
        model = load_sampling_model(model_spec.model_path, model_spec.sampling)
        warm_first_part(model, model_spec)  # the first request is a say's rest, due while it plays
    except Exception as exc:  # every request is answered with why, rather than waiting for a timeout
        load_error = f"the speech preparer could not load the model ({exc})"
    try:
        while True:
            message = conn.recv()
            if not isinstance(message, Prepare):
                return  # Stop (or a second spec, which no live stage sends)
            if model is None:
                send_answer(conn, SpeechError(message.request, load_error))
            else:
                send_answer(conn, speech_reply(model, model_spec, message.request, message.path))
    except (EOFError, OSError):
        return  # the live stage is gone
    finally:
        conn.close()


def send_answer(conn: FromLiveStage, answer: Speech | SpeechError) -> None:
    """One answer to the live stage, framed for `AnswerFrames` (the preparer may block here
    until the live stage has taken it: the live stage never waits for the preparer)."""
    data = pickle.dumps(answer, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(ANSWER_HEADER.pack(len(data)) + data)
    fd = conn.fileno()
    while view:
        view = view[os.write(fd, view) :]


class AnswerFrames:
    """The preparer's answers as they come, never waiting for the rest of one.

    Why not `Connection.recv`: it reads a whole message before it returns, and a minute of
    speech is a 4.5 MB answer from a process `PREPARER_NICENESS` below the live stage: the live
    stage's loop waited in it for as long as a preparer stopped (or not scheduled) in the middle
    of writing it stayed so. Here each `take` reads what the socket holds (at most
    `ANSWER_READ_BYTES`) and returns the answers completed so far. (Taking a whole answer still
    costs the loop its unpickling: 5-20 ms here, once 214 ms at load 9 on this VM.)"""

    def __init__(self, fd: int):
        self.fd = fd
        self._buffer = bytearray()

    def take(self) -> list[Speech | SpeechError]:
        """Answers completed by what has arrived; EOFError when the preparer's end is closed."""
        read = 0
        while read < ANSWER_READ_BYTES and select.select([self.fd], [], [], 0)[0]:
            chunk = os.read(self.fd, ANSWER_READ_BYTES - read)
            if not chunk:
                raise EOFError("the speech preparer closed its socket")
            self._buffer += chunk
            read += len(chunk)
        answers = []
        while len(self._buffer) >= ANSWER_HEADER.size:
            (size,) = ANSWER_HEADER.unpack_from(self._buffer)
            end = ANSWER_HEADER.size + size
            if len(self._buffer) < end:
                break
            answers.append(pickle.loads(self._buffer[ANSWER_HEADER.size : end]))
            del self._buffer[:end]
        return answers


@dataclass(frozen=True)
class _Pending:
    """A request handed to the preparer: its file, and when its answer is due (monotonic s)."""

    path: str
    deadline_s: float
    timeout_s: float


class SpeechPreparer:
    """The live stage's side of the preparer: `submit` never blocks on preparing, `replies` hands
    back what is ready. Used from one thread (the live stage's loop)."""

    def __init__(self, model_spec: ModelSpec):
        self._model_spec = model_spec
        self._process: subprocess.Popen[bytes] | None = None
        self._conn: ToPreparer | None = None  # to the preparer, while one runs
        self._answers: AnswerFrames | None = None  # from it, on the same socket
        self._pending: dict[int, _Pending] = {}  # by request id, in the order sent

    def submit(self, request: int, path: str, timeout_s: float) -> None:
        """Hand one request over (starting the preparer if none runs); its answer comes from
        `replies`, within `timeout_s` of now, else as an error (and the preparer is replaced)."""
        self.start()
        conn = self._conn
        assert conn is not None, "start() leaves the running preparer's connection"
        self._pending[request] = _Pending(path, time.monotonic() + timeout_s, timeout_s)
        try:
            conn.send(Prepare(request, path))
        except (OSError, ValueError):
            pass  # the preparer is gone: `replies` reads the EOF and answers

    def replies(self) -> list[Speech | SpeechError]:
        """The answers ready now (never waits). A preparer that died, or that is still on a
        request past its time-out (a file that never ends, a stuck disk), is ended: the requests
        it held are answered with an error, so no later request waits behind them."""
        out: list[Speech | SpeechError] = []
        try:
            for reply in self._answers.take() if self._answers is not None else []:
                self._pending.pop(reply.request, None)
                out.append(reply)
        except (EOFError, OSError):
            return out + self._lost()
        now = time.monotonic()
        late = [(request, job) for request, job in self._pending.items() if now > job.deadline_s]
        if late:
            out.extend(
                SpeechError(
                    request, f"preparing {job.path!r} took longer than {job.timeout_s:.0f} s; give a shorter file"
                )
                for request, job in late
            )
            for request, _ in late:
                del self._pending[request]
            log.error(
                "the speech preparer took longer than %.0f s on %s: it is replaced",
                late[0][1].timeout_s,
                shown(Path(late[0][1].path).name),
            )
            out.extend(self._lost(reason="replaced"))
        return out

    def connections(self) -> list[ToPreparer]:
        """What to wait on for the preparer's answers (none while it is not started)."""
        return [] if self._conn is None else [self._conn]

    def close(self) -> None:
        if self._conn is not None:
            try:
                self._conn.send(Stop())
            except (OSError, ValueError):
                pass
        self._end(grace_s=2.0)

    def start(self) -> None:
        """Start the preparer now if none runs (its model loads meanwhile), so a first request
        does not wait for that."""
        if self._conn is not None:
            return
        from gesture_robot.runtime.scheduler import time_shared

        # A subprocess, not a multiprocessing child: the live stage is a daemonic multiprocessing
        # process, which multiprocessing forbids to have children of its own. Started time-shared:
        # a child inherits its parent thread's policy, and the live stage's loop runs at a
        # real-time priority, which a whole file computed flat out must never hold.
        ours, theirs = socket.socketpair()
        with time_shared():
            process = subprocess.Popen(
                [sys.executable, "-m", __name__, str(theirs.fileno()), str(os.getpid())],
                pass_fds=(theirs.fileno(),),
                stdin=subprocess.DEVNULL,
            )
        theirs.close()  # only the preparer holds its end, so its death reads as EOF here
        self._conn = Connection(ours.detach())
        self._answers = AnswerFrames(self._conn.fileno())
        self._process = process
        self._conn.send(self._model_spec)

    def _lost(self, reason: str = "") -> list[Speech | SpeechError]:
        """The preparer ended (or is ended, `reason`): every request it held is answered, and the
        next one starts a new preparer."""
        process = self._process
        self._end()
        held = ", ".join(shown(Path(job.path).name) for job in self._pending.values())
        if not reason:
            log.error(
                "the speech preparer ended (exit status %s)%s; the next request starts a new one",
                None if process is None else process.returncode,
                f" while preparing {held}" if held else "",
            )
        answers: list[Speech | SpeechError] = [
            SpeechError(request, f"{job.path!r}: the speech preparer ended while preparing it; try again")
            for request, job in self._pending.items()
        ]
        self._pending.clear()
        return answers

    def _end(self, grace_s: float = 0.0) -> None:
        """Close the socket and end the preparer: after `grace_s` to finish (a clean stop), else at
        once, so the live stage's loop never waits on a busy preparer."""
        if self._conn is not None:
            self._conn.close()
        process, self._process, self._conn, self._answers = self._process, None, None, None
        if process is None:
            return
        if grace_s > 0:
            try:
                process.wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                pass
        if process.poll() is None:
            process.kill()
            try:
                process.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                log.error("the speech preparer (pid %d) did not end after SIGKILL", process.pid)


if __name__ == "__main__":
    # argv: the socket's file descriptor, the live stage's pid; the model spec comes first on the socket.
    _conn: FromLiveStage = Connection(int(sys.argv[1]))
    _spec = _conn.recv()
    if not isinstance(_spec, ModelSpec):
        raise SystemExit(f"speech preparer: started with a {type(_spec).__name__}, not the live stage's ModelSpec")
    preparer_main(_conn, _spec, int(sys.argv[2]))
