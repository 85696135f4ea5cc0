"""The `gesture-robot` command.

`gesture-robot [run options]` runs the daemon (speech in, gestures out). Subcommands do the
offline jobs. They are rows of `SUBCOMMANDS` (name, one-line help, module): the module is imported
only when its subcommand runs or shows its own --help, so `gesture-robot --help` imports none of
them and `SUBCOMMAND --help` imports one. A subcommand module exposes `DESCRIPTION`, `EPILOG`
(with examples), `add_arguments(parser)` and `run(args) -> int`, and imports at its top only what
building its parser needs (heavy modules such as torch, scipy, mujoco or the servo SDKs are
imported inside `run`). A new subcommand is one row here plus its module.
"""

from __future__ import annotations

import importlib
import sys

from gesture_robot import __version__
from gesture_robot.errors import GestureRobotError

#: For the type checker only: `say TEXT` to a running daemon imports neither argparse nor typing
#: (`gesture_robot.cli.say_client`; argparse and its help formatter's imports are a
#: quarter of that command's own time), so they are imported where a parser is built.
TYPE_CHECKING = False
if TYPE_CHECKING:
    import argparse
    from collections.abc import Collection


class Subcommand:
    """One subcommand: its name on the command line, its line in `gesture-robot --help`, and the
    module (under gesture_robot.cli) that builds its arguments and runs it. A plain class: a
    dataclass would import `dataclasses` (and `inspect`), a named tuple `typing`, into every
    command's start."""

    __slots__ = ("name", "help", "module")

    def __init__(self, name: str, help: str, module: str) -> None:
        self.name = name
        self.help = help
        self.module = module

    def __repr__(self) -> str:
        return f"Subcommand({self.name!r}, {self.help!r}, {self.module!r})"


#: Every subcommand, in the order `--help` lists them.
SUBCOMMANDS: tuple[Subcommand, ...] = (
    Subcommand("run", "the live daemon (default when no subcommand is given)", "run"),
    Subcommand("bench", "measure speed figures (latency, jitter, throughput) and print a table", "bench"),
    Subcommand(
        "import-iva19", "convert the authors' published IVA'19 model into a gesture-robot checkpoint", "import_iva19"
    ),
    Subcommand("models", "the shipped gesture models (names for --model) and their cards", "models"),
    Subcommand("generate", "3D joint positions for a speech file (npz, optional PNG plot)", "generate"),
    Subcommand(
        "retarget", "3D joint positions (npz) -> robot joint angles within limits (npz, optional plot)", "retarget"
    ),
    Subcommand("train", "train SpeechE + MotionD (or the baseline) on audio + BVH", "train"),
    Subcommand("evaluate", "APE, acceleration and jerk of models on a test split (Table 1)", "evaluate"),
    Subcommand("synth-corpus", "write a small synthetic speech + gesture corpus (WAV + BVH)", "synth_corpus"),
    Subcommand("say", "say a text (TTS) and make the gestures its words call for", "say"),
    Subcommand("render", "video (MP4 with sound) of the simulated robot gesturing to a speech file", "render"),
    Subcommand("scan", "list the servos that answer on a serial port (ids, models, positions, errors)", "scan"),
    Subcommand(
        "emulate", "serve virtual Dynamixel or Feetech servos on a pseudo-terminal (no hardware needed)", "emulate"
    ),
)

SUBCOMMAND_NAMES: tuple[str, ...] = tuple(s.name for s in SUBCOMMANDS)

EPILOG = """\
examples:
  gesture-robot --sim --input speech.wav      gesture to a WAV on the simulated robot
  gesture-robot --port /dev/ttyUSB0           listen to the microphone, drive a real bus
  gesture-robot generate speech.wav -o out.npz  3D joint positions for a file
  gesture-robot SUBCOMMAND --help             more on each subcommand
"""


def _add_subcommand(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser], command: Subcommand, full: bool
) -> None:
    """The subcommand's parser; with `full`, its module is imported and adds its arguments."""
    import argparse

    if not full:
        subparsers.add_parser(command.name, help=command.help)
        return
    module = importlib.import_module(f"gesture_robot.cli.{command.module}")
    parser = subparsers.add_parser(
        command.name,
        help=command.help,
        description=module.DESCRIPTION,
        epilog=module.EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    module.add_arguments(parser)
    parser.set_defaults(func=module.run)


def build_parser(full: Collection[str] | None = None) -> argparse.ArgumentParser:
    """The whole command line. `full` names the subcommands whose arguments are built (their
    modules imported); None builds every one (tests, documentation)."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="gesture-robot",
        description="Make a humanoid robot gesture while speech is heard (Kucherenko et al., IVA 2019).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"gesture-robot {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    parser.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors")
    subparsers = parser.add_subparsers(dest="command", metavar="SUBCOMMAND")
    for command in SUBCOMMANDS:
        _add_subcommand(subparsers, command, full is None or command.name in full)
    return parser


def setup_logging(verbose: int, quiet: bool) -> None:
    import logging  # here, not at the top: `say TEXT` to a running daemon logs nothing (5 ms)

    level = logging.WARNING if quiet else (logging.INFO if verbose < 2 else logging.DEBUG)
    logging.basicConfig(
        level=level, format="%(asctime)s %(levelname)-7s %(name)s: %(message)s", datefmt="%H:%M:%S", stream=sys.stderr
    )
    # PyOpenGL (pulled in by MuJoCo's GL bindings) logs at INFO that an optional speed-up module is
    # missing; that says nothing to a user, so only its warnings pass.
    logging.getLogger("OpenGL").setLevel(max(level, logging.WARNING))


_GLOBAL_FLAGS = ("-v", "--verbose", "-q", "--quiet", "--version", "-h", "--help")


def _is_verbosity(arg: str) -> bool:
    return len(arg) > 1 and arg[0] == "-" and set(arg[1:]) == {"v"}


def _with_subcommand(argv: list[str]) -> tuple[list[str], str | None]:
    """argv with `run` inserted after the global options when no subcommand is named (the daemon
    is the default), unless only global help or the version is asked for; and the subcommand."""
    first = next((i for i, a in enumerate(argv) if a not in _GLOBAL_FLAGS and not _is_verbosity(a)), len(argv))
    if first < len(argv) and argv[first] in SUBCOMMAND_NAMES:
        return argv, argv[first]
    if any(a in ("-h", "--help", "--version") for a in argv[:first]):
        return argv, None
    return argv[:first] + ["run"] + argv[first:], "run"


def main(argv: list[str] | None = None) -> int:
    argv, command = _with_subcommand(list(sys.argv[1:] if argv is None else argv))
    if command == "say" and not any(a in ("-h", "--help", "--version") for a in argv[: argv.index("say")]):
        said = _say_to_running_daemon(argv[argv.index("say") + 1 :])
        if said is not None:
            return said
    parser = build_parser(full=() if command is None else (command,))
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    setup_logging(args.verbose, args.quiet)
    try:
        return int(args.func(args) or 0)
    except GestureRobotError as exc:
        print(f"gesture-robot: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def _say_to_running_daemon(argv: list[str]) -> int | None:
    """`say TEXT` handed to the daemon already running, before the whole command line is built
    (run's every option, their modules: most of the command's own time); None where it takes
    more than the running daemon's arguments or finds no daemon (the whole command decides)."""
    from gesture_robot.cli.say_client import to_running_daemon

    try:
        return to_running_daemon(argv)
    except GestureRobotError as exc:
        print(f"gesture-robot: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
