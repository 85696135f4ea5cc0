"""Speak mode: the robot says a file through the speakers and gestures to it.

Why apart from live listening: the whole utterance is known, so its gestures are computed ahead
with the model's full lookahead (in the features/model process), and played against the output
stream's clock, so each pose moves with the voice the listener hears rather than with when the
samples were handed to PortAudio (`audio.sources.SpeechPlayer`).

`SpeakMode.start(path)` prepares and starts an utterance (a new one replaces the one playing);
the control loop calls `feed(now_s, loop)` first in every cycle, which offers the loop the frames
due and says whether speak mode owns the targets this cycle.

`start(path, gestures, first_part_s=...)` (say) starts the sound at once, and a thread computes
its gestures while it plays (`_complete`): the poses of the first part (`speech_prep.first_part`,
in the features/model stage's loop), laid over and retargeted, then the rest of the utterance,
handed to the control loop a chunk at a time. Why not before the sound: no frame is offered
before the output clock has settled (`SpeechPlayer.position_s`: callbacks agreeing over 0.3 s),
while the first part's poses take 30-60 ms and retargeting 1-9 ms a frame here; computed
before the sound they were most of say's way to it. The thread first waits for the stream's
first callback: computed at the daemon's real-time priority while the stream starts, they held
the first sample back from the sound server (POST /say to first sound, median of 10: 0.10 s, and
0.06 s waiting). A frame not there when it is due is never played late (the robot holds, then
goes on from what is heard). The frames only ever grow, those handed over unchanged, so the
control loop reads whatever is there without a lock.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from gesture_robot.paths import shown
from gesture_robot.runtime.pipeline import level_db

if TYPE_CHECKING:
    from gesture_robot.audio.sources import SpeechPlayer
    from gesture_robot.runtime.control_loop import ControlLoop
    from gesture_robot.runtime.recorder import CommandRecorder

log = logging.getLogger(__name__)

#: Frames go to the controller this long before they are heard (the controller moves towards
#: each target over one frame, and the output stream's clock estimate settles within this).
SPEAK_FEED_AHEAD_S = 0.2
#: How long say's gestures wait for its sound's first callback before they are computed (s).
FIRST_CALLBACK_WAIT_S = 0.2
#: Frames a say's rest is retargeted and handed to the control loop in, while it plays (0.5 s).
RETARGET_CHUNK_FRAMES = 10


#: path -> (positions (T, J, 3), speaking (T,), samples (n,), sample_rate): the model process's job.
PrepareSpeech = Callable[[str | Path], tuple[np.ndarray, np.ndarray, np.ndarray, int]]
#: (path, first_part_s) -> ((positions (n, J, 3), speaking (n,), samples, rate), rest): `rest()`
#: gives the whole utterance's (positions (T, J, 3), speaking (T,)), or is None when n is all.
PrepareInParts = Callable[
    [str | Path, float],
    tuple[tuple[np.ndarray, np.ndarray, np.ndarray, int], Callable[[], tuple[np.ndarray, np.ndarray]] | None],
]
#: positions (T, J, 3) -> robot angles (T, n_joints); stateful (each call goes on from the last
#: frame it retargeted), so the rest of an utterance retargeted later continues its first part.
RetargetSequence = Callable[[np.ndarray], np.ndarray]
#: (positions, speaking, samples, rate) -> (positions, speaking): lexical gestures laid over the
#: utterance (`runtime.say`), before it is retargeted.
GestureLayer = Callable[[np.ndarray, np.ndarray, np.ndarray, int], tuple[np.ndarray, np.ndarray]]


@dataclass
class SpeakRequest:
    """An utterance being said: gestures computed for all of it ahead of playing (full lookahead)."""

    path: Path
    angles_rad: np.ndarray  # (T, n_joints) retargeted, at the model's fps
    speaking: np.ndarray  # (T,) speech activity per model frame
    fps: float
    player: SpeechPlayer
    #: (T, J, 3) the model's skeleton and (T,) the audio level (dBFS) per frame: what the console
    #: plots for live poses, so a said file shows its hands and level too.
    positions: np.ndarray | None = None
    level_db: np.ndarray | None = None
    next_frame: int = 0
    started_s: float = field(default_factory=time.monotonic)
    audio_s: float = 0.0  # the utterance's length (its frames may still be coming: say's rest)
    #: The player reached the end of the frames before the rest came: frames already heard are
    #: skipped when it comes (never played late).
    starved: bool = False
    complete: bool = True  # False while say's rest is being computed

    @property
    def duration_s(self) -> float:
        return max(self.audio_s, self.angles_rad.shape[0] / self.fps)


class SpeakMode:
    """Owns the utterance being said; safe to `start` from any thread (the API's)."""

    def __init__(
        self,
        prepare: PrepareSpeech,
        retarget: RetargetSequence,
        fps: float,
        output_device: str | None,
        recorder: CommandRecorder | None,
        prepare_in_parts: PrepareInParts | None = None,
    ):
        self._prepare = prepare
        self._prepare_in_parts = prepare_in_parts
        self._retarget = retarget
        self._fps = fps
        self._output_device = output_device
        self._recorder = recorder
        self._lock = threading.Lock()
        self._current: SpeakRequest | None = None
        #: One retargeting at a time (the retargeter is stateful; say's rest runs in its own thread).
        self._retarget_lock = threading.Lock()
        #: Utterances started so far: a rest still being retargeted stops once a newer one has
        #: retargeted its first frames (each goes on from the retargeter's last frame).
        self._started = 0

    @property
    def current(self) -> SpeakRequest | None:
        """The utterance being said, None when quiet."""
        return self._current

    def start(
        self, path: str | Path, gestures: GestureLayer | None = None, first_part_s: float | None = None
    ) -> SpeakRequest:
        """Compute the gestures for the whole utterance (`gestures`: its words' gestures laid
        over), then play it through the speakers. With `first_part_s` (and `prepare_in_parts`):
        play once that much is computed and its first frames retargeted; the rest is computed
        while it plays."""
        from gesture_robot.audio.loading import AudioReader
        from gesture_robot.audio.sources import SpeechPlayer
        from gesture_robot.runtime.speech_prep import check_utterance_length, read_utterance

        # A file that is missing, does not decode or is too long is refused now, not after preparing.
        check_utterance_length(AudioReader(path))
        if first_part_s is not None and self._prepare_in_parts is not None:
            samples, rate = read_utterance(path)
            request = SpeakRequest(
                Path(path),
                np.zeros((0, 0)),
                np.zeros(0, bool),
                self._fps,
                SpeechPlayer(samples, rate, self._output_device),
                audio_s=samples.size / rate,
                complete=False,
            )
            with self._retarget_lock:
                self._started += 1
                number = self._started
            self._play(request)
            threading.Thread(
                target=self._complete,
                args=(request, number, path, first_part_s, gestures, samples, rate),
                name="speak-rest",
                daemon=True,
            ).start()
            return request
        asked_s = time.monotonic()
        positions, speaking, samples, rate = self._prepare(path)
        prepared_s = time.monotonic()
        if gestures is not None:
            positions, speaking = gestures(positions, speaking, samples, rate)
        with self._retarget_lock:
            self._started += 1
            angles = self._retarget(positions)
        log.info(
            "speech %s: %.1f s, %d gesture frames computed ahead (prepared in %.3f s, laid over, retargeted in %.3f s)",
            shown(Path(path).name),
            samples.size / rate,
            angles.shape[0],
            prepared_s - asked_s,
            time.monotonic() - prepared_s,
        )
        request = SpeakRequest(
            Path(path),
            angles,
            speaking,
            self._fps,
            SpeechPlayer(samples, rate, self._output_device),
            positions=positions,
            level_db=frame_levels_db(samples, rate, self._fps, angles.shape[0]),
            audio_s=samples.size / rate,
        )
        self._play(request)
        return request

    def _play(self, request: SpeakRequest) -> None:
        """Start `request`'s sound; it replaces the utterance playing."""
        request.player.start()
        with self._lock:
            previous, self._current = self._current, request
        if previous is not None:
            previous.player.stop()

    def _complete(
        self,
        request: SpeakRequest,
        number: int,
        path: str | Path,
        first_part_s: float,
        gestures: GestureLayer | None,
        samples: np.ndarray,
        rate: int,
    ) -> None:
        """The frames of a say whose sound has started: its first part's poses (laid over), then,
        where there is more, the rest of the utterance laid over and retargeted on from the first
        part's last frame; handed over a chunk at a time."""
        from gesture_robot.errors import GestureRobotError

        assert self._prepare_in_parts is not None, "start() sends only a say in parts here"
        asked_s = time.monotonic()
        n = 0
        request.player.wait_first_callback(FIRST_CALLBACK_WAIT_S)
        try:
            (first, speaking, _, _), rest = self._prepare_in_parts(path, first_part_s)
            prepared_s = time.monotonic()
            if gestures is not None:
                first, speaking = gestures(first, speaking, samples, rate)
            n = first.shape[0]
            request.speaking = np.asarray(speaking, dtype=bool)  # what the loop reads beside each frame first
            request.positions = np.asarray(first)
            request.level_db = frame_levels_db(samples, rate, self._fps, n)
            if not self._retarget_into(request, number, first):
                return
            log.info(
                "speech %s: %.1f s, its first %d gesture frames prepared in %.3f s while it plays "
                "(laid over, retargeted in %.3f s)",
                shown(Path(path).name),
                samples.size / rate,
                n,
                prepared_s - asked_s,
                time.monotonic() - prepared_s,
            )
            if rest is None:
                return
            positions, speaking = rest()
            if gestures is not None:
                positions, speaking = gestures(positions, speaking, samples, rate)
            request.speaking = np.concatenate([request.speaking[:n], np.asarray(speaking[n:], dtype=bool)])
            request.positions = np.asarray(positions)
            request.level_db = frame_levels_db(samples, rate, self._fps, positions.shape[0])
            if not self._retarget_into(request, number, positions):
                return
        except GestureRobotError as exc:
            log.error(
                "the gestures of %s could not be prepared (%s): stopped speaking it", shown(request.path.name), exc
            )
            with self._lock:
                if self._current is request:
                    self._current = None
            request.player.stop()
            return
        finally:
            request.complete = True
        if request.starved:
            late_s = time.monotonic() - (request.player.heard_start_s or 0.0) - (n / request.fps - SPEAK_FEED_AHEAD_S)
            log.warning(
                "the rest of %s came %.2f s late: the robot held its pose meanwhile",
                shown(request.path.name),
                late_s,
            )

    def _retarget_into(self, request: SpeakRequest, number: int, positions: np.ndarray) -> bool:
        """Retarget `positions` on from the request's last frame, `RETARGET_CHUNK_FRAMES` at a
        time, each chunk handed over as it is done; False once the request (utterance `number`)
        is replaced or stopped."""
        while (done := request.angles_rad.shape[0]) < positions.shape[0]:
            with self._retarget_lock:
                if self._started != number or self._current is not request:
                    return False
                chunk = self._retarget(positions[done : done + RETARGET_CHUNK_FRAMES])
            request.angles_rad = chunk if done == 0 else np.concatenate([request.angles_rad, chunk])
        return True

    def stop(self) -> None:
        with self._lock:
            request, self._current = self._current, None
        if request is not None:
            request.player.stop()

    def feed(self, now_s: float, loop: ControlLoop) -> bool:
        """Each control cycle while a file is spoken: offer `loop` the poses of the moments the
        listener hears, `SPEAK_FEED_AHEAD_S` early. True while speak mode owns the targets."""
        request = self._current
        if request is None:
            return False
        if request.player.finished:
            with self._lock:
                if self._current is request:
                    self._current = None
            # Close the finished stream, off the control thread (closing waits on the host API). A
            # stream left running after its player is dropped calls back into freed memory: seen
            # as an abort in PortAudio's callback thread at the next garbage collection.
            threading.Thread(target=request.player.stop, name="speaker-close", daemon=True).start()
            heard_at_s = request.player.heard_start_s  # known: only a callback finishes the player
            if self._recorder is not None and loop.t0_s is not None and heard_at_s is not None:
                self._recorder.utterance_start_t.append(heard_at_s - loop.t0_s)
            log.info("finished speaking %s", shown(request.path.name))
            return False
        heard_s = request.player.position_s(time.monotonic())
        if heard_s is None or heard_s < -SPEAK_FEED_AHEAD_S:
            return True
        # Each frame carries the monotonic time at which the listener hears it.
        wanted = int((heard_s + SPEAK_FEED_AHEAD_S) * request.fps) + 1
        due = min(wanted, request.angles_rad.shape[0])
        if wanted > due and not request.complete:
            request.starved = True  # waiting for say's rest: the controller holds the last frame
        elif request.starved:  # the rest came: skip what was heard meanwhile, once
            request.next_frame = max(request.next_frame, int(heard_s * request.fps))
            request.starved = False
        heard_start = request.player.heard_start_s
        assert heard_start is not None, "position_s gave a position, so the first sample's time is known"
        while request.next_frame < due:
            k = request.next_frame
            loop.offer_target(
                request.angles_rad[k], bool(request.speaking[k]), float("nan"), heard_start + k / request.fps
            )
            _show_on_console(loop, now_s, request, k)
            request.next_frame += 1
        return True


def frame_levels_db(samples: np.ndarray, sample_rate: int, fps: float, n_frames: int) -> np.ndarray:
    """(n_frames,) RMS level of each model frame's audio, dBFS (`pipeline.level_db`, as live poses)."""
    frame = sample_rate / fps
    return np.array([level_db(samples[int(k * frame) : int((k + 1) * frame)]) for k in range(n_frames)])


def _show_on_console(loop: ControlLoop, now_s: float, request: SpeakRequest, k: int) -> None:
    """Frame k of the utterance into the console's pose ring, at the cycle that offers it (as a
    live pose is written at the cycle that plays it); negative indices keep it apart from live ones."""
    if loop.telemetry is None or loop.t0_s is None or request.positions is None or request.level_db is None:
        return
    loop.telemetry.write_pose(
        now_s - loop.t0_s, -(k + 1), request.positions[k], float(request.level_db[k]), bool(request.speaking[k])
    )
