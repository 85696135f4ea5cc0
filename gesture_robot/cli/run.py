"""`gesture-robot [run] ...`: the daemon — listen, gesture, rest, recover, stop cleanly."""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gesture_robot.runtime.daemon_options import DaemonOptions

DESCRIPTION = """\
Run the live daemon: speech in (microphone, a file, or an utterance the robot says), gestures
out on a servo bus or the simulated robot, in real time. Gestures while speech is heard, blends
to rest in silence, rests when a stage stalls or the microphone is lost, and on Ctrl-C, SIGTERM,
SIGHUP (a clean stop, never a config reload) or any other signal that would end it, blends to
rest, switches torque off, writes --record and exits 0.

`gesture-robot OPTIONS` is the same as `gesture-robot run OPTIONS`.
Defaults come from config/default.toml; --config FILE overrides them key by key."""

EPILOG = """\
examples:
  gesture-robot --sim                               microphone -> simulated robot (viewer if a display exists)
  gesture-robot --sim --input speech.wav --record out.npz   a file in real time, log every command
  gesture-robot --sim --input speech.wav --fast --record out.npz   as fast as the CPU allows
  gesture-robot --port /dev/ttyUSB0 --robot nao_dynamixel --stats 5   real servos, figures every 5 s
  gesture-robot --sim --speak hello.wav             say a WAV through the speakers and gesture to it
  gesture-robot --sim --say "No, I did not."        say a text (TTS) and gesture to its words
  gesture-robot --port /dev/ttyUSB0 --delay-audio   wizard-of-oz: voice replayed in sync with gestures
  gesture-robot --list-devices                      sound devices (use --device NAME|INDEX)
  curl localhost:8765/stats                         figures from the control API while it runs
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    from gesture_robot.cli.sampling_args import add_sampling_arguments
    from gesture_robot.ranges import AMPLITUDE_RANGE, IDLE_MODES
    from gesture_robot.vendors import SERIAL_PROTOCOLS as PROTOCOLS
    from gesture_robot.vendors import SIMULATED_ROBOT
    from gesture_robot.words import DEFAULT_VOICE

    low, high = AMPLITUDE_RANGE
    where = p.add_argument_group("robot")
    where.add_argument("--sim", action="store_true", help=f"drive the simulated MuJoCo robot (robot {SIMULATED_ROBOT})")
    where.add_argument("--port", help="serial port of a real servo bus (e.g. /dev/ttyUSB0, or an emulator's pty)")
    where.add_argument("--robot", help="robot file name in robots/ or a path (default: config [robot] file)")
    where.add_argument("--protocol", choices=PROTOCOLS, help="bus protocol (default: the robot file's)")
    where.add_argument("--baud", type=int, help="bus baud rate (default: the robot file's)")
    speech = p.add_argument_group("speech")
    speech.add_argument(
        "--input", type=Path, metavar="FILE", help="speech from a file (in real time) instead of the microphone"
    )
    speech.add_argument("--fast", action="store_true", help="with --input: as fast as possible (virtual time)")
    speech.add_argument("--speak", type=Path, metavar="FILE", help="say FILE through the speakers and gesture to it")
    speech.add_argument("--say", metavar="TEXT", help="say TEXT (TTS) and gesture to its words and its sound")
    speech.add_argument(
        "--voice",
        metavar="ENGINE[:NAME]",
        help="TTS voice for --say and the API's /say: espeak-ng[:VOICE], festival[:VOICE] or "
        f"flite[:VOICE] (default {DEFAULT_VOICE})",
    )
    speech.add_argument(
        "--lexicon",
        type=Path,
        metavar="FILE",
        help="a gesture lexicon (TOML) extending or replacing the shipped one (docs/words.md)",
    )
    speech.add_argument(
        "--delay-audio",
        action="store_true",
        help="play the microphone to the speakers delayed by the model's lookahead",
    )
    speech.add_argument("--device", help="microphone by name (substring) or index (see --list-devices)")
    speech.add_argument("--output-device", help="speakers for --speak / --delay-audio (name or index)")
    speech.add_argument("--list-devices", action="store_true", help="list sound devices and exit")
    motion = p.add_argument_group("motion")
    motion.add_argument(
        "--model",
        help="a shipped model's name (`gesture-robot models` lists them) or a "
        "checkpoint file (default: the shipped demo model)",
    )
    motion.add_argument(
        "--live-model",
        help="the model for the live source only (microphone, --input, --fast; default: --model's): "
        "one with less lookahead trails live speech less; say and speak mode keep --model",
    )
    motion.add_argument(
        "--exact",
        action="store_true",
        help="one feature analysis per frame, as the model's authors computed it (default: the "
        "recipe's steadied average over shifted analyses, where it asks for one)",
    )
    motion.add_argument(
        "--amplitude",
        type=float,
        help=f"gesture amplitude around rest, {low:g}..{high:g} (default: config [control] amplitude)",
    )
    motion.add_argument("--idle", choices=IDLE_MODES, help="in silence: hold rest or a subtle sway")
    add_sampling_arguments(motion, from_config=True)
    run_group = p.add_argument_group("run")
    run_group.add_argument("--config", type=Path, help="a TOML file overriding config/default.toml")
    run_group.add_argument(
        "--record",
        type=Path,
        metavar="OUT.npz",
        help="record every command (sent, when, present positions, limits) to OUT.npz, "
        "in 1 s chunks while running (a kill loses at most the last second)",
    )
    run_group.add_argument("--stats", type=float, metavar="N", help="print latency / jitter / misses every N seconds")
    run_group.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    run_group.add_argument(
        "--api-port", type=int, help="control API port on loopback (0: off; default: config [api] port)"
    )
    run_group.add_argument("--no-viewer", action="store_true", help="with --sim: never open the viewer window")


#: Each config key a flag overrides, and the flag (named in errors about that key).
_FLAG_KEYS = {
    "robot.file": "--robot",
    "audio.source": "--input",
    "audio.device": "--device",
    "model.path": "--model",
    "model.live_path": "--live-model",
    "control.amplitude": "--amplitude",
    "control.idle": "--idle",
    "api.port": "--api-port",
    "logging.stats_every_seconds": "--stats",
    "model.seed": "--seed",
    "model.temperature": "--temperature",
}


def _robot_file(args: argparse.Namespace, configured: str) -> str | None:
    """--robot, else nao_sim for --sim; with --port and the (simulated) configured robot, the
    shipped robot file for that bus protocol; None keeps the configured one."""
    from gesture_robot.description import load_robot
    from gesture_robot.vendors import SERIAL_PROTOCOLS, SIMULATED_ROBOT, example_robot

    if args.robot:
        return args.robot
    if args.sim:
        return SIMULATED_ROBOT
    if args.port and load_robot(configured).bus.protocol == "mujoco":
        return example_robot(args.protocol or SERIAL_PROTOCOLS[0])
    return None


def _options(args: argparse.Namespace) -> DaemonOptions:
    from gesture_robot.config import load_config
    from gesture_robot.errors import ConfigError
    from gesture_robot.runtime.daemon_options import DaemonOptions

    given = [
        flag
        for flag, value in (("--input", args.input), ("--speak", args.speak), ("--say", args.say))
        if value is not None
    ]
    if len(given) > 1:
        raise ConfigError(None, given[1], f"{given[0]} and {given[1]} both give the speech", "use one of them")
    if args.say is not None or args.voice is not None:
        from gesture_robot.words.timed_words import check_text
        from gesture_robot.words.tts import check_voice

        check_voice(args.voice)  # an unknown voice fails before the bus opens
        if args.say is not None:
            check_text(args.say, "--say")
    if args.lexicon is not None:
        from gesture_robot.words.lexicon import load_lexicon

        load_lexicon(args.lexicon)  # a bad lexicon fails before the bus opens
    if args.sim and args.port:
        raise ConfigError(None, "--port", "--sim and --port both name the robot", "use one of them")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ConfigError(
            None,
            "--duration",
            f"{args.duration:g} is not a number of seconds",
            "give a positive finite number (e.g. --duration 30), or leave it out to run to the end",
        )
    configured = load_config(args.config)
    flags = {
        "audio.source": str(args.input) if args.input is not None else None,
        "audio.device": args.device,
        "model.path": args.model,
        "model.live_path": args.live_model,
        "control.amplitude": args.amplitude,
        "control.idle": args.idle,
        "api.port": args.api_port,
        "logging.stats_every_seconds": args.stats,
        "robot.file": _robot_file(args, configured.robot.file),
        "model.seed": args.sampling_seed,
        "model.temperature": args.temperature,
    }
    cfg = load_config(args.config, flags, _FLAG_KEYS)
    options = DaemonOptions(
        config=cfg,
        sim=args.sim,
        port=args.port,
        protocol=args.protocol,
        baud=args.baud,
        fast=args.fast,
        speak_path=args.speak,
        say_text=args.say,
        say_voice=args.voice,
        lexicon_path=args.lexicon,
        delay_audio=args.delay_audio,
        output_device=args.output_device,
        record_path=args.record,
        duration_s=args.duration,
        viewer=not args.no_viewer,
        exact=args.exact,
        log_level=logging.getLogger().getEffectiveLevel(),
    )  # -q / -v reach the model process
    return options  # what the command line alone makes impossible: `daemon_options.check_options`


def run(args: argparse.Namespace) -> int:
    if args.list_devices:
        from gesture_robot.audio.devices import format_device_list

        print(format_device_list("all"))
        return 0
    from gesture_robot.runtime.daemon import Daemon

    return Daemon(_options(args)).run()
