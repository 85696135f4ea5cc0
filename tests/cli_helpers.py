"""The `gesture-robot` command line as the tests write it: flags from keyword options, one spelling.

`past_frames=3` is `--past-frames 3`, a Path or number its text, a tuple comma-joined (`split=(4, 1,
1)` is `--split 4,1,1`), True the bare flag (`sim=True` is `--sim`) and False its `--no-` form
(`viewer=False` is `--no-viewer`).
"""

from __future__ import annotations

import sys


def cli_flags(**options: object) -> list[str]:
    """The command-line flags that say `options`, in their order."""
    flags: list[str] = []
    for name, value in options.items():
        flag = "--" + name.replace("_", "-")
        if value is True:
            flags.append(flag)
        elif value is False:
            flags.append("--no-" + flag[2:])
        elif isinstance(value, tuple):
            flags += [flag, ",".join(str(part) for part in value)]
        else:
            flags += [flag, str(value)]
    return flags


def gesture_robot_command(*arguments: str, **options: object) -> list[str]:
    """`python -m gesture_robot ARGUMENTS... FLAGS...`: the installed command, run by this interpreter
    (so the package under test is the one that runs)."""
    return [sys.executable, "-m", "gesture_robot", *arguments, *cli_flags(**options)]
