"""`gesture-robot bench`: measure every speed figure and print one table."""

from __future__ import annotations

import argparse
from pathlib import Path

from gesture_robot.bench import BENCH_MODULES, BenchOptions, format_table, run_bench, save_json
from gesture_robot.option_fields import add_option_arguments, options_from_arguments

EPILOG = """\
examples:
  gesture-robot bench                                   every figure (minutes), as the README's speed table
  gesture-robot bench --quick                           a rough look in seconds
  gesture-robot bench --only runtime --only model       only those areas
  gesture-robot bench --only bus --port /dev/ttyUSB0 --robot nao_dynamixel   a real bus
  gesture-robot bench --json figures.json               also keep the figures
  gesture-robot bench --only reference --reference ../iva19-demo   the authors' TensorFlow stack beside ours
"""


DESCRIPTION = (
    "Measure every speed figure of gesture-robot on this machine and print one table. "
    "Goals are those the project set itself; 'met' says whether this machine reached them."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `BenchOptions` (`bench/__init__.py`, the one home of their defaults and help)
    and --json."""
    add_option_arguments(p, BenchOptions)  # --quick, --port, --robot, --reference
    p.add_argument(
        "--only",
        action="append",
        choices=BENCH_MODULES,
        metavar="AREA",
        help=f"only this area (repeatable): {', '.join(BENCH_MODULES)}",
    )
    p.add_argument("--json", type=Path, metavar="OUT.json", help="also save the figures as JSON")


def bench_options(args: argparse.Namespace) -> BenchOptions:
    """What to measure: BenchOptions' defaults where a flag is not given; --reference with --only
    adds the reference area."""
    options: BenchOptions = options_from_arguments(BenchOptions, args)
    if options.reference and options.only and "reference" not in options.only:
        options.only.append("reference")
    return options


def run(args: argparse.Namespace) -> int:
    rows = run_bench(bench_options(args))
    print(format_table(rows))
    if args.json:
        save_json(rows, args.json)
        print(f"saved {args.json}")
    return 0
