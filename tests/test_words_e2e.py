"""Words end to end: the daemon (a real process) says texts and takes live words while it drives
emulated Dynamixel servos on a pty; every limit holds where the servos are while the lexical
gestures play, and bad requests get clear answers without stopping or stiffening the robot."""

from __future__ import annotations

import json
import socket
import subprocess
import time

import numpy as np
import pytest
import soundfile
from cli_helpers import gesture_robot_command
from e2e_helpers import gesturing, goal_ticks, goals_changed_over, names_by_code, reaped, start_daemon_on, wait_for
from fault_helpers import as_hardware, received_limit_check
from test_api_abuse_e2e import _free_port
from test_daemon import load_record, model_path  # noqa: F401  (session fixture)
from test_live_audio import pulse_env  # noqa: F401  (module fixture: a running null sink)

from gesture_robot.bench.runtime import speech_with_pauses
from gesture_robot.description import load_robot
from gesture_robot.sim.emulator import ServoEmulator

pytestmark = pytest.mark.slow
ROBOT = "nao_dynamixel"
TEXT = "Well, no, I am not the one. You are right, this is it."


def http(port: int, method: str, path: str, body: bytes = b"", token: str = "") -> tuple[int, bytes]:
    """One request; /speak and /say answer once the utterance is prepared (seconds on a busy machine)."""
    head = (
        f"{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\n"
        + (f"Authorization: Bearer {token}\r\n" if token else "")
        + f"Content-Length: {len(body)}\r\n\r\n"
    )
    with socket.create_connection(("127.0.0.1", port), timeout=120) as sock:
        sock.sendall(head.encode() + body)
        data = b""
        while chunk := sock.recv(65536):
            data += chunk
    status, _, answer = data.partition(b"\r\n\r\n")
    return (int(status.split()[1]) if status else 0), answer


def _head_yaw_id(robot) -> int:
    return next(j.servo.id for j in robot.joints if j.name == "HeadYaw")


def _wire_stamps(record_path) -> np.ndarray:
    """When the bus put each sync write on the wire (time.monotonic), from the daemon's record."""
    run = load_record(record_path)
    return run["sent_t"][run["sent"]] + float(run["origin_s"])


def test_say_plays_its_lexical_gestures_within_every_limit_at_the_servos(
    model_path,
    pulse_env,
    tmp_path,  # noqa: F811
    short_gil_slices,
):
    """Every goal the servos applied, at when it reached them, inside every limit. The arrivals
    are the emulator's stamps placed at the bus's own wire stamps (`sent_s`, from the record):
    the emulator's thread shares this process and, at load 8-20, stamped a goal up to 4 ms after
    it was written, which alone read as 1.2-1.6x the acceleration limit on an elbow (RElbowRoll,
    RElbowYaw; the same goals at their sends: 0.28x; measured in 2 of 4 runs at load 8.5). A
    goal stream really too fast still fails: it is judged on the same intervals the limiter
    planned, plus up to 1 ms of arrival lag."""
    robot = load_robot(ROBOT)
    record = tmp_path / "said.npz"
    with ServoEmulator(robot, link_path=tmp_path / "ttyEMU") as emulator:
        as_hardware(emulator)
        head = _head_yaw_id(robot)
        command = gesture_robot_command(
            "-v", "say", TEXT, port=emulator.device_path, robot=ROBOT, model=model_path, api_port=0, record=record
        )
        process = subprocess.Popen(command, env=pulse_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        with reaped(process):
            _, stderr = process.communicate(timeout=120)
        goals = emulator.received_goals()
        head_ticks = goals.goal_ticks[goals.servo_id == head]
        check = received_limit_check(emulator, robot, sent_s=_wire_stamps(record))
    assert process.returncode == 0, stderr[-2000:]
    assert "Traceback" not in stderr
    assert "head_shake on 'no'" in stderr and "hand_to_chest on 'I'" in stderr, stderr[-3000:]
    assert np.ptp(head_ticks) > 100  # the head turned both ways (ticks of 0.088 degrees)
    assert check.ok, check.summary()


def test_api_say_and_live_words_answer_bad_input_clearly_and_keep_the_robot_moving(
    model_path,
    pulse_env,  # noqa: F811
    tmp_path,
    short_gil_slices,
):
    robot = load_robot(ROBOT)
    wav = speech_with_pauses(40.0, tmp_path / "speech.wav")
    speak_dir = tmp_path / "utterances"
    speak_dir.mkdir()
    samples, rate = soundfile.read(wav, dtype="float32")
    soundfile.write(speak_dir / "part.wav", samples[: 4 * rate], rate)
    port = _free_port()
    config = tmp_path / "lab.toml"
    config.write_text(f'[api]\nport = {port}\nspeak_dirs = ["{speak_dir}"]\ntoken = "lab-secret"\n')
    env = {**pulse_env, "XDG_RUNTIME_DIR": str(tmp_path / "run")}  # the API's address file goes here
    with ServoEmulator(robot, link_path=tmp_path / "ttyEMU") as emulator:
        as_hardware(emulator)
        rest = goal_ticks(emulator)
        with reaped(
            start_daemon_on(emulator, ROBOT, wav, model_path, "-v", config=config, record=tmp_path / "api.npz", env=env)
        ) as process:
            assert wait_for(lambda: gesturing(emulator, rest), 60)

            def post(path: str, body) -> tuple[int, dict]:
                """One request, answered before the next is sent (as a dialogue system sends them);
                `body` a function of the daemon's clock at the moment it is sent (CLOCK_MONOTONIC,
                shared by every process): a word's lateness is the one it is sent with, whatever
                the requests before it took on this machine (a late word past
                LATE_WORDS_LIMIT_S is refused)."""
                made = body(time.monotonic())
                raw = made if isinstance(made, bytes) else json.dumps(made).encode()
                code, answer = http(port, "POST", path, raw, token="lab-secret")
                return code, json.loads(answer or b"{}")

            def words(*timed: tuple[str, float, float]):
                """/words' body: each (word, start, end) in seconds from the moment it is sent."""
                return lambda now: {"words": [{"word": w, "start_s": now + a, "end_s": now + b} for w, a, b in timed]}

            answers = {
                "empty": post("/say", lambda now: {"text": "  "}),
                "unknown voice": post("/say", lambda now: {"text": "hello", "voice": "klingon"}),
                "not utf-8": post("/say", lambda now: b'{"text": "caf\xe9"}'),
                "100 kB": post("/say", lambda now: {"text": "word " * 20_000}),
                "out of order": post("/words", words(("no", 1.0, 1.2), ("yes", 0.0, 0.2))),
                "in the past": post("/words", words(("no", -60.0, -59.0))),
                "late no": post("/words", words(("no", -0.8, -0.5))),
                "late I": post("/words", words(("I", -0.4, -0.3))),
                "mismatched transcript": post(
                    "/speak",
                    lambda now: {"path": str(speak_dir / "part.wav"), "text": "Yes, I am quite sure about this one."},
                ),
            }
            time.sleep(1.0)
            # The command a dialogue system's script would run: plain `say` goes to the running daemon,
            # found by the address file, token and all (a daemon of its own could not open the bus).
            said = subprocess.run(
                gesture_robot_command("say", "Yes, you are right."),
                env=env,
                capture_output=True,
                text=True,
                timeout=120,
            )
            address_written = (tmp_path / "run" / "gesture-robot" / "api.json").stat().st_mode & 0o777
            # Still gesturing after it all: the goals keep changing (waited for, not after a guessed
            # time: right as `say` returns, its utterance takes over from the one before).
            moving = wait_for(lambda: goals_changed_over(emulator, 0.5) >= 2, 10.0)
            stopped = http(port, "POST", "/shutdown", b"{}", token="lab-secret")
            _, stderr = process.communicate(timeout=30)
        check = received_limit_check(emulator, robot, sent_s=_wire_stamps(tmp_path / "api.npz"))
    assert names_by_code(answers) == {
        400: ["empty", "unknown voice", "not utf-8", "out of order", "in the past"],
        413: ["100 kB"],
        200: ["late no", "late I", "mismatched transcript"],
    }, answers
    assert "is empty" in answers["empty"][1]["error"]
    assert "unknown TTS engine" in answers["unknown voice"][1]["error"]
    assert "before the previous word" in answers["out of order"][1]["error"]
    assert "in the past" in answers["in the past"][1]["error"]
    assert answers["late no"][1] == {"words": 1, "gestures": 1}  # a head shake can still be made
    assert answers["late I"][1] == {"words": 1, "gestures": 0}  # a stroke in the wrong place is not
    assert said.returncode == 0 and said.stdout.startswith("saying: Yes, you are right. ("), said.stderr
    assert address_written == 0o600  # the token is in it: this user's only
    assert not (tmp_path / "run" / "gesture-robot" / "api.json").exists()  # removed at the stop
    assert "does not match part.wav" in stderr and "gesturing to the audio only" in stderr
    assert "nod on 'Yes'" in stderr or "open_hand_to_listener on 'you'" in stderr
    assert moving and stopped[0] == 200 and process.returncode == 0, stderr[-2000:]
    assert "Traceback" not in stderr
    # Every limit at the servos, as in the say test above (the emulator's stamps placed at the
    # bus's wire stamps): judged on raw stamps this run read up to 10x the acceleration limit at
    # load 12-16, with or without gestures (four /words requests without any: 8.7x on LHand), the
    # emulator's thread stamping late while the test's requests ran in its process.
    assert check.ok, check.summary()
