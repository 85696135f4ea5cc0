"""Dataclass fields that are also command-line options: each default, and its help, written once.

An options dataclass (`TrainOptions`, `RenderOptions`, `CorpusOptions`, `BenchOptions`, ...) marks
its fields with `option(default, help, ...)`; its command adds them with
`add_option_arguments(parser, OptionsType)` and builds the options back with
`options_from_arguments`. The parser's defaults are None ("not given"), so the dataclass decides
every value and `--help` shows the dataclass's default: a default changed in the dataclass changes
the command line, its help and the Python API together. Imports nothing but the standard library,
so a parser built from an options module stays light (`tests/test_cli_light.py`) as long as that
module is light too.
"""

from __future__ import annotations

import argparse
from dataclasses import MISSING, field, fields
from pathlib import Path
from typing import Any, Callable


def option(
    default: Any,
    help: str,
    *,
    flag: str | None = None,
    metavar: str | None = None,
    parse: Callable[[str], Any] | None = None,
    choices: tuple[str, ...] | None = None,
    cli: bool = True,
) -> Any:
    """A dataclass field that is also a command-line option.

    `help` may name `{default}`; `flag` defaults to the field name with dashes; `parse` turns the
    text into the value (default: the field's type); `cli=False`: set from Python only. A bool
    whose default is True becomes `--no-...` (store false), one whose default is False a switch.
    """
    metadata = {"help": help, "flag": flag, "metavar": metavar, "parse": parse, "choices": choices, "cli": cli}
    if isinstance(default, (list, dict, set)):
        return field(default_factory=lambda: type(default)(default), metadata=metadata)
    return field(default=default, metadata=metadata)


def shared_with(options_type: type, name: str) -> Any:
    """`options_type`'s field `name` again, off the command line (the flag is that type's): a
    setting several stages share keeps its default in one place."""
    source = next(item for item in fields(options_type) if item.name == name)
    metadata = {**source.metadata, "cli": False}
    if source.default_factory is not MISSING:
        return field(default_factory=source.default_factory, metadata=metadata)
    return field(default=source.default, metadata=metadata)


def add_option_arguments(parser: argparse.ArgumentParser, options_type: type) -> None:
    """One argument per `option(...)` field of `options_type` that the command line sets."""
    for item in fields(options_type):
        meta = item.metadata
        if not meta or not meta["cli"] or parser_has(parser, item.name):
            continue
        default = item.default if item.default is not MISSING else None
        flag = meta["flag"] or "--" + item.name.replace("_", "-")
        text = meta["help"].replace("{default}", shown_default(default))
        if isinstance(default, bool):
            if default:
                parser.add_argument(
                    meta["flag"] or f"--no-{item.name.replace('_', '-')}",
                    dest=item.name,
                    action="store_false",
                    default=None,
                    help=text,
                )
            else:
                parser.add_argument(flag, dest=item.name, action="store_true", default=None, help=text)
            continue
        parser.add_argument(
            flag,
            dest=item.name,
            type=meta["parse"] or _scalar_type(item),
            default=None,
            metavar=meta["metavar"],
            choices=meta["choices"],
            help=text,
        )


def shown_default(default: Any) -> str:
    """A default as a user types it: 0.001 as 0.001, 25.0 as 25, a tuple as comma-separated values."""
    if isinstance(default, tuple):
        return ",".join(shown_default(value) for value in default)
    return f"{default:g}" if isinstance(default, float) else str(default)


def default_of(options_type: type, name: str) -> Any:
    """The default of `options_type`'s field `name` (made, for a field with a default factory): for
    help that a hand-written flag shows, such as render's `--size WxH` of two fields."""
    item = next(item for item in fields(options_type) if item.name == name)
    return item.default_factory() if item.default_factory is not MISSING else item.default


def parser_has(parser: argparse.ArgumentParser, dest: str) -> bool:
    return any(action.dest == dest for action in parser._actions)


def _scalar_type(item: Any) -> Callable[[str], Any]:
    annotation = str(item.type)
    for name, kind in (("float", float), ("int", int), ("Path", Path)):
        if annotation.startswith(name):
            return kind
    return str


def options_from_arguments(options_type: type, args: argparse.Namespace, **given: Any) -> Any:
    """`options_type` from the parsed arguments: a flag not given leaves the dataclass's default."""
    values = {
        item.name: getattr(args, item.name)
        for item in fields(options_type)
        if getattr(args, item.name, None) is not None
    }
    return options_type(**{**values, **given})
