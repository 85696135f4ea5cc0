"""Bench rows of the words' gestures: `say` from command to first sound, and the stroke and
alignment figures of `evaluate --words` on utterances synthesised here.

Command to first sound is two measured parts, added: the command's own start and the daemon's
say path. The command's start (`command_start_seconds`): `gesture-robot say TEXT` spawned as a
user runs it (the console script beside this interpreter, as in a venv, else `python -m
gesture_robot`), finding a running daemon by an address file in a runtime folder of this run's
own, to the moment its whole request has arrived at the address; the listener there answers at
once, so the figure is the interpreter's start, the command's imports, the address file and the
request. The daemon's say path walks the daemon's own parts: the text synthesised in-process
(`runtime.say.DaemonWords.say`), its first part prepared in the features/model stage's loop (a
real `ModelProcess` as `say` starts it, its speech preparer warm, as in a daemon whose first
request has been served), the words' gestures laid over and the first frames retargeted, and the
sound started by `SpeakMode.start` (the rest is computed while it plays); it ends at the
monotonic time the player's first callback says its first sample reaches the sound card
(`heard_start_s`). Without an output device the rows say so and have no value.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gesture_robot.bench import BenchOptions, BenchRow, Goal

log = logging.getLogger(__name__)

AREA = "words"
#: The issue's goal: say to first sound for a 10-word sentence.
FIRST_SOUND_GOAL_S = 0.3
#: Ten words; their lexicon word ("you", 1.2 s in) leaves its preparation room, so no lead
#: delays the sound (`runtime.say`, SAY_LEAD_MAX_S).
TEN_WORDS = "The train leaves at nine, so you should hurry now."


def first_sound_seconds(repeats: int) -> tuple[list[float], str]:
    """Seconds from `say` to the first sample heard, per repeat; a note on what was measured."""
    from gesture_robot.audio.devices import resolve_device
    from gesture_robot.config import load_config
    from gesture_robot.description import load_robot
    from gesture_robot.errors import AudioError
    from gesture_robot.runtime.clocks import MonotonicClock
    from gesture_robot.runtime.model_process import ModelProcess, ModelSpec, SourceSpec
    from gesture_robot.runtime.say import DaemonWords
    from gesture_robot.runtime.speak import SpeakMode
    from gesture_robot.runtime.speech_prep import FIRST_PART_S
    from gesture_robot.runtime.watchdog import Watchdog
    from gesture_robot.runtime.wiring import make_retargeter

    try:  # no sound card: nothing to time, so the model process is not started for nothing
        resolve_device(None, "output")
    except AudioError as exc:
        return [], f"no sound output here ({str(exc).splitlines()[0]})"
    config = load_config()
    spec = ModelSpec(
        config.model.path or None,
        config.audio.vad_aggressiveness,
        config.audio.silence_to_rest_seconds,
        config.model.torch_threads,
        logging.WARNING,
        sampling=config.model.sampling,
        speak_requests=True,
    )
    stage = ModelProcess(spec, SourceSpec(live=False), queue.Queue(), Watchdog(MonotonicClock(), {}), 0.2)
    stage.start()
    stage.go()
    words = DaemonWords(None, tuple(stage.joint_names), stage.fps)
    retarget = make_retargeter(load_robot("nao_sim"), tuple(stage.joint_names), stage.mean_pose, stage.dataset_neutral)
    speaker = SpeakMode(
        stage.prepare_speech, lambda q: retarget.sequence(q)[0], stage.fps, None, None, stage.prepare_speech_parts
    )
    times: list[float] = []
    try:
        for k in range(repeats + 1):  # the first warms the preparer (its model loaded) and the caches
            asked = time.monotonic()
            path, layer, _ = words.say(TEN_WORDS, None)
            try:
                request = speaker.start(path, layer, first_part_s=FIRST_PART_S)
            except AudioError as exc:
                return [], f"no sound output here ({str(exc).splitlines()[0]})"
            player = request.player
            while player.heard_start_s is None:
                time.sleep(0.0005)
            if k:
                times.append(player.heard_start_s - asked)
            while not request.complete:
                time.sleep(0.01)
            speaker.stop()
    finally:
        speaker.stop()
        stage.stop()
        words.close()
    return times, f"espeak-ng, demo model, first part {FIRST_PART_S:.1f} s, warm speech preparer"


def say_command() -> list[str]:
    """`gesture-robot` as a user runs it: the console script beside this interpreter (a venv's
    bin folder), else this interpreter running the package."""
    script = Path(sys.executable).parent / "gesture-robot"
    return [str(script)] if script.exists() else [sys.executable, "-m", "gesture_robot"]


def command_start_seconds(repeats: int) -> tuple[list[float], str]:
    """Seconds from spawning `gesture-robot say TEN_WORDS` to its whole request at the running
    daemon's address (an address file naming a listener here, which answers at once)."""
    from gesture_robot.api.address_file import ApiAddress, write_address

    command = say_command()
    times: list[float] = []
    with tempfile.TemporaryDirectory(prefix="gesture-robot-bench-say-") as folder, socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(1)
        env = {**os.environ, "XDG_RUNTIME_DIR": folder}
        write_address(ApiAddress("127.0.0.1", listener.getsockname()[1], "", os.getpid()), env)
        for _ in range(repeats + 1):  # the first warms the file cache
            spawned = time.monotonic()
            process = subprocess.Popen([*command, "say", TEN_WORDS], env=env, stdout=subprocess.DEVNULL)
            try:
                listener.settimeout(60.0)
                connection, _ = listener.accept()
                with connection:
                    _read_request(connection)
                    arrived = time.monotonic()
                    body = json.dumps({"saying": TEN_WORDS, "duration_s": 2.7}).encode()
                    connection.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: %d\r\n\r\n%s" % (len(body), body))
            finally:
                process.wait(timeout=60)
            times.append(arrived - spawned)
    return times[
        1:
    ], f"{' '.join(Path(part).name for part in command[:1])}{' -m gesture_robot' if len(command) > 1 else ''}"


def _read_request(connection: socket.socket) -> None:
    """Read one HTTP request whole: its head and the Content-Length of body after it."""
    data = b""
    while True:
        head, found, body = data.partition(b"\r\n\r\n")
        if found:
            lengths = [
                int(line.split(b":")[1]) for line in head.split(b"\r\n") if line.lower().startswith(b"content-length:")
            ]
            if len(body) >= sum(lengths):
                return
        chunk = connection.recv(65536)
        if not chunk:
            return
        data += chunk


def run(options: BenchOptions) -> list[BenchRow]:
    from gesture_robot.config import load_config
    from gesture_robot.description import load_robot
    from gesture_robot.model import load_model
    from gesture_robot.words.evaluate import WITH_WORDS, WITHOUT_WORDS, evaluate_words, words_corpus
    from gesture_robot.words.lexicon import load_lexicon

    times, note = first_sound_seconds(2 if options.quick else 10)
    starts, command = command_start_seconds(2 if options.quick else 10)
    daemon_s = float(np.median(times)) if times else float("nan")
    start_s = float(np.median(starts))
    rows = [
        BenchRow.judged(
            AREA,
            "say: command to first sound, 10 words",
            start_s + daemon_s,
            "s",
            Goal(FIRST_SOUND_GOAL_S, "s"),
            note="the two rows below added (their medians), a daemon running" if times else note,
        ),
        BenchRow(
            AREA,
            "say: the command's start to its request at the daemon",
            start_s,
            "s",
            note=f"{command}, median of {len(starts)} ({min(starts):.3f}-{max(starts):.3f} s)",
        ),
        BenchRow(
            AREA,
            "say: the daemon's say path, request to first sound",
            daemon_s,
            "s",
            note=note + (f"; median of {len(times)} ({min(times):.3f}-{max(times):.3f} s)" if times else ""),
        ),
    ]
    texts = WITH_WORDS[:1] if options.quick else WITH_WORDS + WITHOUT_WORDS
    with tempfile.TemporaryDirectory(prefix="gesture-robot-bench-words-") as folder:
        corpus = words_corpus(Path(folder), texts=texts)
        result = evaluate_words(corpus, load_model(None), load_robot(options.robot), load_config(), load_lexicon())
    errors = [abs(s.error_s) for s in result.strokes]
    rows.append(
        BenchRow.judged(
            AREA,
            "strokes: apex at the servos within 150 ms of the word",
            result.landed_share * 100,
            "%",
            Goal(90, "%", at_least=True),
            note=f"{len(result.strokes)} lexicon hits, median |error| {np.median(errors) * 1e3:.0f} ms",
        )
    )
    align = float(np.median(result.alignment_errors_s)) if result.alignment_errors_s else float("nan")
    rows.append(
        BenchRow.judged(
            AREA,
            "alignment: median |aligned - engine| word start",
            align * 1e3,
            "ms",
            Goal(60, "ms"),
            note=f"festival speech aligned with espeak-ng, {len(result.alignment_errors_s)} words",
        )
    )
    return rows
