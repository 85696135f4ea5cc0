"""Where the running daemon's API listens, written down for commands on the same computer.

`gesture-robot say TEXT` must reach a running daemon at once: loading and validating the
config to learn its `[api]` port and token would cost the command most of its 0.3 s budget
(pydantic alone takes ~0.4 s to import). So the API server writes its address and token, when it
starts serving, to a file only this user can read (mode 0600 in a 0700 folder, as the token is a
secret: the config that holds it is the user's too), and removes it when it stops. A daemon that
was killed leaves the file behind; its process id tells a reader that it is stale.

The file is `$XDG_RUNTIME_DIR/gesture-robot/api.json` (the per-user runtime folder systemd makes),
else `/tmp/gesture-robot-UID/api.json`. With several daemons, the last one started is named.
Where the command names the `[api]` itself (--config, --api-port), `configured_address` reads it
as plain TOML, for the same reason.
"""

from __future__ import annotations

import json
import os
from collections import namedtuple

from gesture_robot.errors import GestureRobotError

#: For the type checker only: reading the address (`read_address`) is `say TEXT`'s path to a
#: running daemon, which imports neither typing nor pathlib (a tenth of that command's own time).
TYPE_CHECKING = False
if TYPE_CHECKING:
    from collections.abc import Mapping
    from pathlib import Path
    from typing import Any, NamedTuple


class NoDaemon(GestureRobotError):
    """No daemon is there to take a request (no address file, a daemon that is gone, an API that
    is off): `say` may start one of its own for its text without two daemons fighting for a bus."""


if TYPE_CHECKING:

    class ApiAddress(NamedTuple):
        """What a client needs to reach the daemon's API: where it listens, its token, whose it is."""

        host: str
        port: int
        token: str
        pid: int

else:  # the same named tuple as typing.NamedTuple makes, without importing typing
    ApiAddress = namedtuple("ApiAddress", ("host", "port", "token", "pid"))
    ApiAddress.__doc__ = "What a client needs to reach the daemon's API: where it listens, its token, whose it is."


def _address_file(environ: Mapping[str, str]) -> str:
    runtime = environ.get("XDG_RUNTIME_DIR")
    folder = os.path.join(runtime, "gesture-robot") if runtime else f"/tmp/gesture-robot-{os.getuid()}"
    return os.path.join(folder, "api.json")


def address_file_path(environ: Mapping[str, str] = os.environ) -> Path:
    from pathlib import Path

    return Path(_address_file(environ))


def write_address(address: ApiAddress, environ: Mapping[str, str] = os.environ) -> Path:
    """Write the address file for this user only (where `environ` puts it); returns its path."""
    path = address_file_path(environ)
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    os.chmod(path.parent, 0o700)
    temporary = path.with_name(f".{path.name}.{address.pid}")
    fd = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as stream:
        json.dump(address._asdict(), stream)
    os.replace(temporary, path)  # readers see the old file or the new one, never half of one
    return path


def remove_address(pid: int) -> None:
    """Remove the address file if it names `pid` (another daemon's is left alone)."""
    path = address_file_path()
    try:
        if json.loads(path.read_text(encoding="utf-8")).get("pid") == pid:
            path.unlink()
    except (OSError, ValueError, AttributeError):
        pass


def read_address() -> ApiAddress:
    """The running daemon's address, or an error saying why there is none and what to do."""
    path = _address_file(os.environ)
    start = "start one with `gesture-robot run ...` (its [api] port not 0), or give --api-port"
    try:
        with open(path, encoding="utf-8") as stream:
            fields = json.load(stream)
        address = ApiAddress(str(fields["host"]), int(fields["port"]), str(fields["token"]), int(fields["pid"]))
    except FileNotFoundError:
        raise NoDaemon(f"no daemon with an API is running ({path} is missing): {start}") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise NoDaemon(f"{path}: cannot be read ({exc}): {start}") from None
    if not _alive(address.pid):
        raise NoDaemon(f"the daemon named in {path} (pid {address.pid}) is not running: {start}")
    return address


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # it exists, run by someone else
    return True


def configured_address(config_path: Path | None, port: int | None) -> tuple[str, int, str] | None:
    """(host, port, token) of the `[api]` that config/default.toml, then `config_path` (--config),
    then `port` (--api-port) give, read as plain TOML without the config's validation (pydantic:
    most of the command's time). None where a value is not plainly valid (a port that is no whole
    number in 0..65535, a host or a token that is no string): the caller then loads the config,
    whose validation is the one that says what is wrong and how to fix it."""
    from pathlib import Path

    from gesture_robot.paths import default_config_path
    from gesture_robot.toml_file import read_toml

    api: dict[str, Any] = {}
    files = [(default_config_path(), "reinstall gesture-robot")]
    if config_path is not None:
        files.append((Path(config_path), "check the path given to --config"))
    for path, fix in files:
        section = read_toml(path, "config file", fix).get("api", {})
        if not isinstance(section, dict):
            return None
        api.update(section)
    if port is not None:
        api["port"] = port
    host, number, token = api.get("host"), api.get("port"), api.get("token")
    if not (isinstance(host, str) and isinstance(token, str) and type(number) is int and 0 <= number <= 65535):
        return None
    return host, number, token
