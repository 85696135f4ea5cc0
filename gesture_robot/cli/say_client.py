"""`gesture-robot say TEXT` to the daemon already running: the command's path to first sound.

Where a daemon with its API runs here, `say TEXT` is a request to it (issue 24: command to first
sound <= 0.3 s), so this path reads its arguments, the daemon's address file and posts, before
the whole command line is built (`gesture_robot.cli.main`): `run`'s parser (every option, the
modules behind them), argparse itself (its help formatter pulls in shutil and lzma), logging,
typing and pathlib were most of the command's own time, and a user's interpreter, unlike this
project's editable install, has imported none of them at its start. Only json, socket and os are
imported here (tests/test_say_client.py). Any other command line goes to `say`'s whole parser
(`gesture_robot.cli.say`), which uses `daemon_address` and `say_through` from here.
"""

from __future__ import annotations

TYPE_CHECKING = False  # for the type checker only: no pathlib or typing on this path
if TYPE_CHECKING:
    from pathlib import Path


class DaemonRequest:
    """What a running daemon takes from this command: the text, its voice, where the daemon
    listens (--config, --api-port: its [api]), and whether only that daemon may say it."""

    __slots__ = ("text", "voice", "config", "api_port", "to_daemon")

    def __init__(self) -> None:
        self.text: str | None = None
        self.voice: str | None = None
        self.config: Path | None = None
        self.api_port: int | None = None
        self.to_daemon = False


#: The options of `run` with a value that a running daemon takes, spelled out.
_VALUED = ("--voice", "--config", "--api-port")


def daemon_request(argv: list[str]) -> DaemonRequest | None:
    """The arguments after `say` where they are only what a running daemon takes (TEXT, --voice,
    --config, --api-port, --to-daemon; each value after its flag or its `=`), converted as
    `run`'s parser converts them (tests/test_say_client.py compares the two on every kind of
    command line); None for any other, which the whole command line then parses and, where it
    is wrong, says why (so no error is worded twice, and --help is its own)."""
    request = DaemonRequest()
    args = iter(argv)
    for arg in args:
        flag, equals, value = arg.partition("=")
        if arg == "--to-daemon":
            request.to_daemon = True
        elif flag in _VALUED:
            value = value if equals else next(args, "-")
            if (not equals and value.startswith("-")) or not _take(request, flag, value):
                return None
        elif request.text is None and not arg.startswith("-"):
            request.text = arg
        else:
            return None
    return request if request.text is not None else None


def _take(request: DaemonRequest, flag: str, value: str) -> bool:
    """Set the option `flag` to `value` as `run`'s parser converts it; False where it cannot."""
    if flag == "--voice":
        request.voice = value
    elif flag == "--config":
        from pathlib import Path

        request.config = Path(value)
    else:
        try:
            request.api_port = int(value)
        except ValueError:
            return False
    return True


def to_running_daemon(argv: list[str]) -> int | None:
    """`say TEXT` given to the daemon already running, where the command line (the arguments after
    `say`) is only what such a daemon takes (`daemon_request`).

    This is the command's path to first sound, so it builds no more than that: `run`'s parser
    (every option, their modules), argparse itself and the logging set-up were most of the
    command's own time; it imports no numpy, no config validation, no TTS engine. None (the whole
    command line decides, as before) where the arguments are any other (a set-up option,
    --no-daemon, --help, a bad value) or, without --to-daemon, where no daemon takes the text."""
    from gesture_robot.api.address_file import NoDaemon

    request = daemon_request(argv)
    if request is None or request.text is None:
        return None
    try:
        return say_through(daemon_address(request.config, request.api_port), request.text, request.voice)
    except NoDaemon:
        if request.to_daemon:
            raise
        return None


def daemon_address(config: Path | None, api_port: int | None) -> tuple[str, int, str]:
    """(host, port, token) of the daemon to send the text to: the address file's, or the [api] of
    --config / --api-port; `NoDaemon` where there is none.

    Neither path validates the whole config (pydantic alone takes ~0.4 s to import): the address
    file holds the port and token, and a named [api] is read as plain TOML where it is plainly
    valid (`configured_address`), else through the config, whose errors say what to fix."""
    from gesture_robot.api.address_file import NoDaemon, configured_address, read_address

    if config is None and api_port is None:
        address = read_address()
        return address.host, address.port, address.token
    found = configured_address(config, api_port)
    if found is None:
        from gesture_robot.config import load_config

        api = load_config(config, {"api.port": api_port}, {"api.port": "--api-port"}).api
        found = api.host, api.port, api.token
    if found[1] == 0:
        raise NoDaemon(
            "the [api] port is 0 there (the API is off): give the running daemon's --api-port, "
            "or leave out --to-daemon to start one for this text"
        )
    return found


def say_through(daemon: tuple[str, int, str], text: str, voice: str | None) -> int:
    """POST the text to the daemon's /say; its answer comes once the sound has started."""
    from gesture_robot.api.client import post_json

    host, port, token = daemon
    body = {"text": text} if voice is None else {"text": text, "voice": voice}
    answer = post_json(host, port, "/say", body, token)
    print(f"saying: {answer.get('saying', text)} ({answer.get('duration_s', 0.0):.1f} s)")
    return 0
