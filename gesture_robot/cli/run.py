"""`gesture-robot [run] ...`: the daemon — listen, gesture, rest, recover, stop cleanly."""

from __future__ import annotations

import argparse
from pathlib import Path

DESCRIPTION = """\
Run the live daemon: speech in (microphone, a file, or an utterance the robot says), gestures
out on a servo bus or the simulated robot, in real time. Gestures while speech is heard, blends
to rest in silence, rests when a stage stalls or the microphone is lost, and on Ctrl-C / SIGTERM
blends to rest, switches torque off and exits 0.

`gesture-robot OPTIONS` is the same as `gesture-robot run OPTIONS`.
Defaults come from config/default.toml; --config FILE overrides them key by key."""

EXAMPLES = """\
examples:
  gesture-robot --sim                               microphone -> simulated robot (viewer if a display exists)
  gesture-robot --sim --input speech.wav --record out.npz   a file in real time, log every command
  gesture-robot --sim --input speech.wav --fast --record out.npz   as fast as the CPU allows
  gesture-robot --port /dev/ttyUSB0 --robot nao_dynamixel --stats 5   real servos, figures every 5 s
  gesture-robot --sim --speak hello.wav             say a WAV through the speakers and gesture to it
  gesture-robot --port /dev/ttyUSB0 --delay-audio   wizard-of-oz: voice replayed in sync with gestures
  gesture-robot --list-devices                      sound devices (use --device NAME|INDEX)
  curl localhost:8765/stats                         figures from the control API while it runs
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("run", help="the live daemon (default when no subcommand is given)",
                              description=DESCRIPTION, epilog=EXAMPLES,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    where = p.add_argument_group("robot")
    where.add_argument("--sim", action="store_true", help="drive the simulated MuJoCo robot (robot nao_sim)")
    where.add_argument("--port", help="serial port of a real servo bus (e.g. /dev/ttyUSB0, or an emulator's pty)")
    where.add_argument("--robot", help="robot file name in robots/ or a path (default: config [robot] file)")
    where.add_argument("--protocol", choices=("dynamixel", "feetech"), help="bus protocol (default: the robot file's)")
    where.add_argument("--baud", type=int, help="bus baud rate (default: the robot file's)")
    speech = p.add_argument_group("speech")
    speech.add_argument("--input", type=Path, metavar="FILE", help="speech from a file (in real time) instead of the microphone")
    speech.add_argument("--fast", action="store_true", help="with --input: as fast as possible (virtual time)")
    speech.add_argument("--speak", type=Path, metavar="FILE", help="say FILE through the speakers and gesture to it")
    speech.add_argument("--delay-audio", action="store_true",
                        help="play the microphone to the speakers delayed by the model's lookahead")
    speech.add_argument("--device", help="microphone by name (substring) or index (see --list-devices)")
    speech.add_argument("--output-device", help="speakers for --speak / --delay-audio (name or index)")
    speech.add_argument("--list-devices", action="store_true", help="list sound devices and exit")
    motion = p.add_argument_group("motion")
    motion.add_argument("--model", help="a shipped model's name (`gesture-robot models` lists them) or a "
                                            "checkpoint file (default: the shipped demo model)")
    motion.add_argument("--amplitude", type=float, help="gesture amplitude around rest, 0..1.5 (default 1)")
    motion.add_argument("--idle", choices=("rest", "breathe"), help="in silence: hold rest or a subtle sway")
    run = p.add_argument_group("run")
    run.add_argument("--config", type=Path, help="a TOML file overriding config/default.toml")
    run.add_argument("--record", type=Path, metavar="OUT.npz",
                     help="write every command (t, commanded, present, limits) to OUT.npz at exit")
    run.add_argument("--stats", type=float, metavar="N", help="print latency / jitter / misses every N seconds")
    run.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    run.add_argument("--api-port", type=int, help="control API port on loopback (0: off; default: config [api] port)")
    run.add_argument("--no-viewer", action="store_true", help="with --sim: never open the viewer window")
    p.set_defaults(func=run_command)


def _options(args: argparse.Namespace):
    from gesture_robot.config import load_config
    from gesture_robot.description import load_robot
    from gesture_robot.errors import ConfigError
    from gesture_robot.runtime.daemon import DaemonOptions

    cfg = load_config(args.config)
    if args.amplitude is not None and not 0.0 <= args.amplitude <= 1.5:
        raise ConfigError(None, "--amplitude", f"{args.amplitude} is outside 0..1.5", "give a value from 0 to 1.5")
    if args.fast and args.input is None:
        raise ConfigError(None, "--fast", "--fast needs --input FILE", "add --input speech.wav")
    if args.input is not None and args.speak is not None:
        raise ConfigError(None, "--speak", "--speak and --input both give the speech", "use one of them")
    if args.sim and args.port:
        raise ConfigError(None, "--port", "--sim and --port both name the robot", "use one of them")
    input_path = args.input
    if input_path is None and cfg.audio.source != "mic":
        input_path = Path(cfg.audio.source)
    robot = args.robot or ("nao_sim" if args.sim else cfg.robot.file)
    if args.port and not args.robot and load_robot(robot).bus.protocol == "mujoco":
        # `gesture-robot --port /dev/ttyUSB0` with the default (simulated) robot file: the
        # shipped robot for that bus protocol.
        robot = f"nao_{args.protocol or 'dynamixel'}"
    return DaemonOptions(
        robot=robot, sim=args.sim, port=args.port, protocol=args.protocol, baud=args.baud,
        input_path=input_path, fast=args.fast, speak_path=args.speak, delay_audio=args.delay_audio,
        device=args.device if args.device is not None else (cfg.audio.device or None),
        output_device=args.output_device, model_path=args.model or (cfg.model.path or None),
        amplitude=cfg.control.amplitude if args.amplitude is None else args.amplitude,
        idle=args.idle or cfg.control.idle, rate_hz=cfg.control.rate_hz, block_seconds=cfg.audio.block_seconds,
        vad_aggressiveness=cfg.audio.vad_aggressiveness,
        silence_to_rest_seconds=cfg.audio.silence_to_rest_seconds,
        model_stall_seconds=cfg.watchdog.model_stall_seconds, bus_stall_seconds=cfg.watchdog.bus_stall_seconds,
        record_path=args.record,
        stats_every_s=cfg.logging.stats_every_seconds if args.stats is None else args.stats,
        duration_s=args.duration, api_host=cfg.api.host,
        api_port=cfg.api.port if args.api_port is None else args.api_port,
        viewer=not args.no_viewer, torch_threads=cfg.model.torch_threads)


def run_command(args: argparse.Namespace) -> int:
    if args.list_devices:
        from gesture_robot.audio.devices import format_device_list

        print(format_device_list("all"))
        return 0
    from gesture_robot.runtime.daemon import Daemon

    return Daemon(_options(args)).run()
