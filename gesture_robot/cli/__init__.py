"""The `gesture-robot` command.

`gesture-robot [run options]` runs the daemon (speech in, gestures out). Subcommands do the
offline jobs. Each subcommand lives in its own module in this package, exposing
`register(subparsers)` which adds its parser and sets `func=run(args) -> int` as default.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from gesture_robot import __version__
from gesture_robot.errors import GestureRobotError

log = logging.getLogger("gesture_robot")

#: Subcommand modules, in the order `--help` lists them.
SUBCOMMAND_MODULES: list[str] = [
    "run",
    "bench",
    "import_iva19",
    "models",
    "generate",
    "retarget",
    "train",
    "evaluate",
    "synth_corpus",
    "render",
    "scan",
    "emulate",
]

EPILOG = """\
examples:
  gesture-robot --sim --input speech.wav      gesture to a WAV on the simulated robot
  gesture-robot --port /dev/ttyUSB0           listen to the microphone, drive a real bus
  gesture-robot generate speech.wav -o out.npz  3D joint positions for a file
  gesture-robot SUBCOMMAND --help             more on each subcommand
"""


def build_parser() -> argparse.ArgumentParser:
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
    for module_name in SUBCOMMAND_MODULES:
        importlib.import_module(f"gesture_robot.cli.{module_name}").register(subparsers)
    return parser


def setup_logging(verbose: int, quiet: bool) -> None:
    level = logging.WARNING if quiet else (logging.INFO if verbose < 2 else logging.DEBUG)
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)-7s %(name)s: %(message)s",
                        datefmt="%H:%M:%S", stream=sys.stderr)
    # PyOpenGL (pulled in by MuJoCo's GL bindings) logs at INFO that an optional speed-up module is
    # missing; that says nothing to a user, so only its warnings pass.
    logging.getLogger("OpenGL").setLevel(max(level, logging.WARNING))


_GLOBAL_FLAGS = ("-v", "--verbose", "-q", "--quiet", "--version", "-h", "--help")


def _is_verbosity(arg: str) -> bool:
    return len(arg) > 1 and arg[0] == "-" and set(arg[1:]) == {"v"}


def _subcommand_names(parser: argparse.ArgumentParser) -> set[str]:
    return {name for action in parser._subparsers._group_actions for name in action.choices}


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    # No subcommand: the daemon. Global options (-v, -q, ...) may come first; `run` goes after them.
    first = next((i for i, a in enumerate(argv) if a not in _GLOBAL_FLAGS and not _is_verbosity(a)), len(argv))
    if "run" in SUBCOMMAND_MODULES and (first == len(argv) or argv[first] not in _subcommand_names(parser)) \
            and not any(a in ("-h", "--help", "--version") for a in argv[:first]):
        argv.insert(first, "run")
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
