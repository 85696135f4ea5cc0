"""`gesture-robot say TEXT`: the robot says a text and makes the gestures its words call for."""

from __future__ import annotations

import argparse

DESCRIPTION = """\
Say TEXT through the speakers with an installed TTS engine (espeak-ng by default; festival,
flite) and gesture to it: the learned motion from the sound, computed with the whole utterance
known, and the lexical gestures its words call for (the gesture lexicon: "I" a hand to the
chest, "you" an open hand to the listener, "no" a head shake, ...; docs/words.md), each stroke
timed by the engine's own word times.

Where a daemon with its API is already running on this computer, TEXT goes to it (POST /say)
and the command returns once the sound has started: that daemon's bus, model and TTS engine are
ready, so the sound starts within a fraction of a second, and a second daemon would only fight
it for the bus and the API port. It is found by the address file its API writes
($XDG_RUNTIME_DIR/gesture-robot/api.json, else /tmp/gesture-robot-UID/api.json), or by the
[api] of --config / --api-port; --voice goes with the text.
Otherwise (no daemon, --no-daemon, or an option that sets up a daemon: --sim, --port, --robot,
--model, --record, ...) the command starts a daemon of its own for this text, says it, rests and
exits: `say TEXT` is then `run --say TEXT`, and takes every option of `run`. --to-daemon insists
on the running daemon (an error when there is none)."""

EPILOG = """\
examples:
  gesture-robot say "Hello, I am glad you came."                   the running daemon, else the configured robot
  gesture-robot say "No, that is not it." --sim --voice festival   festival's voice on the simulated robot
  gesture-robot say "Yes, you are right." --port /dev/ttyUSB0 --robot nao_dynamixel --record said.npz
  gesture-robot say "This is MY turn." --lexicon my_gestures.toml  a lexicon of your own on top of the shipped one
  gesture-robot say "Nice to meet you." --to-daemon                only the daemon already running
"""

#: The arguments a running daemon takes from this command: the text, its voice, where it listens.
TO_DAEMON_ARGUMENTS = frozenset({"text", "voice", "config", "api_port", "to_daemon", "no_daemon"})


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from gesture_robot.cli import run
    from gesture_robot.words import MAX_TEXT_CHARS

    parser.add_argument("text", metavar="TEXT", help=f"what to say (UTF-8, at most {MAX_TEXT_CHARS} characters)")
    which = parser.add_mutually_exclusive_group()
    which.add_argument(
        "--to-daemon",
        action="store_true",
        help="only through the daemon already running here (an error when there is none)",
    )
    which.add_argument(
        "--no-daemon",
        action="store_true",
        help="start a daemon of its own for this text, even where one is running",
    )
    run.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from gesture_robot.api.address_file import NoDaemon
    from gesture_robot.cli import run as run_command
    from gesture_robot.cli.say_client import daemon_address, say_through
    from gesture_robot.errors import ConfigError

    if args.say is not None:
        raise ConfigError(None, "--say", "say takes its text as TEXT", "leave out --say")
    setup = setup_options_given(args)
    if args.to_daemon and setup:
        raise ConfigError(
            None,
            setup[0],
            "sets up a daemon of its own, which --to-daemon does not start",
            f"leave out --to-daemon to start one for this text, or leave out {setup[0]}",
        )
    if args.to_daemon:
        return say_through(daemon_address(args.config, args.api_port), args.text, args.voice)
    if not (args.no_daemon or setup):
        try:
            return say_through(daemon_address(args.config, args.api_port), args.text, args.voice)
        except NoDaemon as exc:
            import logging

            logging.getLogger(__name__).info("no running daemon takes the text (%s); starting one for it", exc)
    args.say = args.text
    return run_command.run(args)


def setup_options_given(args: argparse.Namespace) -> list[str]:
    """The options of `run` given here (not left at their defaults) that set up a daemon, which a
    running daemon cannot take: each by its flag, in the order `run --help` lists them."""
    from gesture_robot.cli import run as run_command

    probe = argparse.ArgumentParser(add_help=False)
    run_command.add_arguments(probe)
    return [
        max(action.option_strings, key=len)
        for action in probe._actions
        if action.dest not in TO_DAEMON_ARGUMENTS and getattr(args, action.dest, action.default) != action.default
    ]
