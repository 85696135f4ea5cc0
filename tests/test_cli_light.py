"""The command line starts at once: building its parser imports none of the heavy modules.

Each check runs in a fresh interpreter (this test process has imported much already), and looks
at `sys.modules` after the parser of every subcommand is built and its --help formatted.
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

import pytest

from gesture_robot.cli import SUBCOMMANDS, build_parser

#: Modules that take hundreds of milliseconds to import, or open devices: only a subcommand's run may.
HEAVY = (
    "torch",
    "scipy.signal",
    "scipy.interpolate",
    "mujoco",
    "dynamixel_sdk",
    "scservo_sdk",
    "sounddevice",
    "matplotlib",
    "gesture_robot.runtime.daemon",
)


def _fresh(code: str) -> dict:
    """Run `code` in a new interpreter; it prints a JSON object as its last line."""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


_LOADED = f"""
import json, sys
print(json.dumps({{"heavy": [m for m in {HEAVY!r} if m in sys.modules],
                   "cli": sorted(m for m in sys.modules if m.startswith("gesture_robot.cli."))}}))
"""


def test_building_every_subcommand_parser_imports_nothing_heavy() -> None:
    code = (
        """
import contextlib, io
from gesture_robot.cli import build_parser
parser = build_parser()
for name, sub in parser._subparsers._group_actions[0].choices.items():
    sub.format_help()
"""
        + _LOADED
    )
    assert _fresh(code)["heavy"] == []


def test_top_level_help_imports_no_subcommand_module() -> None:
    code = (
        """
import contextlib, io
from gesture_robot.cli import main
with contextlib.redirect_stdout(io.StringIO()) as out:
    try:
        main(["--help"])
    except SystemExit:
        pass
assert "examples:" in out.getvalue()
"""
        + _LOADED
    )
    loaded = _fresh(code)
    assert loaded == {"heavy": [], "cli": []}


@pytest.mark.parametrize("command", SUBCOMMANDS, ids=lambda c: c.name)
def test_a_subcommand_help_imports_its_module_only(command) -> None:
    code = (
        f"""
import contextlib, io
from gesture_robot.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    try:
        main([{command.name!r}, "--help"])
    except SystemExit:
        pass
"""
        + _LOADED
    )
    loaded = _fresh(code)
    assert loaded["heavy"] == []
    assert set(loaded["cli"]) <= {
        f"gesture_robot.cli.{command.module}",
        "gesture_robot.cli.sampling_args",
        "gesture_robot.cli.train",  # evaluate reuses train's split parser
        "gesture_robot.cli.run",
        "gesture_robot.cli.say_client",
    }  # say takes every option of run, and tries its client's path to a running daemon first


@pytest.mark.parametrize("command", SUBCOMMANDS, ids=lambda c: c.name)
def test_every_row_names_a_module_with_its_parts(command) -> None:
    module = importlib.import_module(f"gesture_robot.cli.{command.module}")
    for part in ("DESCRIPTION", "EPILOG", "add_arguments", "run"):
        assert hasattr(module, part), f"gesture_robot.cli.{command.module} lacks {part}"


def test_the_listing_follows_the_table() -> None:
    listed = list(build_parser(full=())._subparsers._group_actions[0].choices)
    assert listed == [c.name for c in SUBCOMMANDS]
