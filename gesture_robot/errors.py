"""Error types whose messages tell a user what to do.

Every error raised on purpose by gesture-robot derives from `GestureRobotError`; the CLI prints
its message on one line and exits non-zero instead of showing a traceback.
"""

from __future__ import annotations

#: For the type checker only: every command imports this module, and `say TEXT` to a running
#: daemon needs no pathlib (gesture_robot.cli.say_client).
TYPE_CHECKING = False
if TYPE_CHECKING:
    from pathlib import Path

#: The fix for a value of the wrong type in a config, robot or limits file, by pydantic's error type
#: (the files are validated strictly: `true` is not 1, `"100"` is not 100).
TYPE_FIXES = {
    "float_type": "write a number without quotes (e.g. 100 or 0.5)",
    "int_type": "write a whole number without quotes (e.g. 8765)",
    "bool_type": "write true or false without quotes",
    "string_type": 'write it in quotes (e.g. "127.0.0.1")',
    "list_type": 'write a list (e.g. ["~/utterances"])',
    "tuple_type": 'write a list (e.g. ["HeadYaw", "HeadPitch"])',
    "dict_type": "write a table ([section] or {key = value})",
}


class GestureRobotError(Exception):
    """Base class: the message alone must be enough for the user to act on."""


class ConfigError(GestureRobotError):
    """A config or robot file is invalid. Names the file, the key and the fix."""

    def __init__(self, path: str | Path | None, key: str | None, problem: str, fix: str | None = None):
        self.path = str(path) if path is not None else None
        self.key = key
        self.problem = problem
        self.fix = fix
        parts = [p for p in (self.path, f"'{key}'" if key else None) if p]
        where = ": ".join(parts)
        message = f"{where}: {problem}" if where else problem
        if fix:
            message += f"; {fix}"
        super().__init__(message)


class AudioError(GestureRobotError):
    """Audio could not be read, or is unusable (empty, non-finite, no device)."""


class CheckpointError(GestureRobotError):
    """A model checkpoint is missing, corrupt or from an unsupported format version."""


class BusError(GestureRobotError):
    """A servo bus could not be opened or used (port busy, no permission, no servos)."""


class SafetyError(GestureRobotError):
    """A request would break a safety rule and was refused."""
