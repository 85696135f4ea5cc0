"""`gesture-robot evaluate`: the paper's objective measures for models on a dataset's test split."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from gesture_robot.cli.sampling_args import add_sampling_arguments, sampling_options
from gesture_robot.model.evaluate_options import EvaluationOptions
from gesture_robot.option_fields import add_option_arguments, options_from_arguments
from gesture_robot.vendors import SIMULATED_ROBOT

if TYPE_CHECKING:
    from gesture_robot.model.gesture_stats import GestureStatsTable
    from gesture_robot.model.protocol import PoseModel

DESCRIPTION = """\
Evaluate one or more models on the test split of a dataset as in Kucherenko et al. (IVA 2019),
Table 1: APE (average position error against the motion capture), average acceleration and
average jerk (per-frame differences at 20 fps, joint norms averaged over joints and frames;
also in units per second), each as mean ± std over the test files. Two reference rows follow:
the static mean pose (the training mean pose held still) and the ground truth. The measures
average over every joint the model predicts (--joints model) or over the paper's 64 nodes
including End Sites (--joints paper64, as Table 1); -s narrows either to named joints. The
table's first line says which joints were used: compare with Table 1 only under paper64.

The test split is the one each model was trained with (recorded in the model file) unless
--split / --seed are given. --histograms draws the paper's Figure 5: the distribution of
per-frame acceleration for all joints, the shoulders and the hands, against the ground truth.

Then the gesture statistics: arm-pose variance, PCA participation ratio of the arm
pose, left/right mirror correlation of the wrists, hand speed in speech / in pauses (by the
daemon's speech activity detector), jerk, and how much the gestures change when the audio's top
band (above 8 kHz) is removed; per model and for the ground truth, with the goals. DATASET may
also be a folder of audio alone (no BVH): then only the gesture statistics are computed, so
anyone can compare models on their own speech. A model with a sampler (train --stage sampler)
gives two rows: its draws (--sampling-seed, --temperature) and its regression output.
"""

EPILOG = """\
examples:
  gesture-robot evaluate corpus/ --model model.pt
  gesture-robot evaluate corpus/ --model model.pt --model base.pt -o table.csv --histograms fig5.png
  gesture-robot evaluate corpus/                     the shipped demo model
  gesture-robot evaluate takeuchi/ --model m.pt --joints paper64 -s RightHand LeftHand   as Table 1
  gesture-robot evaluate my_recordings/ --model a.pt --model b.pt --per-file   audio only: gesture statistics
  gesture-robot train corpus/ --stage fgd-embedder -o corpus.fgd.pt && gesture-robot evaluate corpus/ \
      --model a.pt --model b.pt --fgd-embedder corpus.fgd.pt              FGD of both in one embedding
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dataset", type=Path, metavar="DATASET", help="folder of audio + .bvh pairs, or a CSV manifest")
    p.add_argument(
        "--model",
        action="append",
        default=[],
        metavar="MODEL",
        help="model file or shipped model name (repeatable; default: the shipped demo model; "
        "`gesture-robot models` lists the names)",
    )
    p.add_argument("-o", "--output", type=Path, metavar="TABLE.csv", help="also save the table as CSV")
    p.add_argument("--histograms", type=Path, metavar="OUT.png", help="save the acceleration histograms (Fig. 5)")
    add_option_arguments(p, EvaluationOptions)  # --split, --seed, --joints, --no-gestures
    p.add_argument(
        "-s",
        "--select",
        dest="subset",
        nargs="+",
        type=str,
        metavar="JOINT",
        help="only these joints of the set, as the authors' calc_errors.py -s (e.g. -s RightHand LeftHand)",
    )
    add_sampling_arguments(p, seed_flag="--sampling-seed")
    p.add_argument("--per-file", action="store_true", help="also print the gesture statistics of every file")
    p.add_argument(
        "--gestures-csv", type=Path, metavar="OUT.csv", help="save the gesture statistics (per file and overall) as CSV"
    )
    p.add_argument(
        "--fgd-embedder",
        type=Path,
        metavar="FILE",
        help="add each row's Frechet Gesture Distance to the test motion, in the embedding trained on "
        "this dataset by `gesture-robot train DATASET --stage fgd-embedder -o FILE`",
    )
    p.add_argument(
        "--words",
        action="store_true",
        help="DATASET is a folder of speech files with NAME.txt transcripts and/or NAME.json timed "
        "words: how the words' gestures land (stroke apex at the servos against each word's "
        "onset, on the simulated robot) and how well transcripts align (docs/words.md)",
    )
    p.add_argument("--lexicon", type=Path, metavar="FILE", help="with --words: a gesture lexicon of your own")
    p.add_argument(
        "--robot",
        default=SIMULATED_ROBOT,
        metavar="ROBOT",
        help="with --words: the robot file whose simulated servos play the gestures, a name in robots/ "
        f"or a path (default: {SIMULATED_ROBOT})",
    )


def run(args: argparse.Namespace) -> int:
    from gesture_robot.model import load_model
    from gesture_robot.model.evaluate import (
        evaluate_models,
        format_table,
        sampled_and_regression,
        save_csv,
        save_histograms,
    )
    from gesture_robot.paths import DEFAULT_MODEL_NAME

    models = {}
    for name_or_path in args.model or [DEFAULT_MODEL_NAME]:
        name = Path(name_or_path).stem
        models[name if name not in models else str(name_or_path)] = load_model(name_or_path)
    models = sampled_and_regression(models, sampling_options(args))
    if args.words:
        return _words(args, next(iter(models.values())))
    if _audio_only(args.dataset):
        from gesture_robot.model.gesture_stats import arm_joints, audio_folder_stats, lateral_axis_of

        first = next(iter(models.values()))
        arm = arm_joints(first.joint_names, lateral_axis_of(first.skeleton.up_axis, first.skeleton.facing))
        table = audio_folder_stats(args.dataset, models, arm)
        table.units = first.skeleton.units
        print(f"{args.dataset}: audio only ({len(next(iter(table.per_file.values())))} files): gesture statistics")
        _print_gestures(table, args)
        return 0
    embedder = None
    if args.fgd_embedder is not None:
        from gesture_robot.model.fgd_embedder import FgdEmbedder

        embedder = FgdEmbedder.load(args.fgd_embedder)
    evaluation = evaluate_models(args.dataset, models, evaluation_options(args), fgd_embedder=embedder)
    print(f"test split: {len(evaluation.test_files)} files of {args.dataset}")
    print(format_table(evaluation))
    if args.output:
        print(f"saved {save_csv(evaluation, args.output)}")
    if args.histograms:
        print(f"saved {save_histograms(evaluation, args.histograms)}")
    if evaluation.gestures is not None:
        print("\ngesture statistics ('!' misses the goal):")
        _print_gestures(evaluation.gestures, args)
    return 0


def evaluation_options(args: argparse.Namespace) -> EvaluationOptions:
    """The split and joints the command line asks for (EvaluationOptions' defaults where a flag is
    not given)."""
    options: EvaluationOptions = options_from_arguments(EvaluationOptions, args)
    return replace(options, subset=tuple(options.subset)) if options.subset is not None else options


def _words(args: argparse.Namespace, model: PoseModel) -> int:
    from gesture_robot.config import load_config
    from gesture_robot.description import load_robot
    from gesture_robot.text_table import format_text_table
    from gesture_robot.words.evaluate import evaluate_words
    from gesture_robot.words.lexicon import load_lexicon

    robot = load_robot(args.robot)
    result = evaluate_words(args.dataset, model, robot, load_config(), load_lexicon(args.lexicon))
    print(
        f"{args.dataset}: the words' gestures (model {Path(str(args.model[0] if args.model else 'demo')).stem}, "
        f"robot {Path(args.robot).stem} ({robot.name}), the daemon's control loop offline)"
    )
    print(format_text_table([("figure", "value"), *result.rows()]))
    return 0


def _audio_only(dataset: Path) -> bool:
    """A folder with audio files and no BVH anywhere under it."""
    from gesture_robot.motion.dataset import AUDIO_EXTENSIONS, MOTION_EXTENSION

    if not dataset.is_dir():
        return False
    suffixes = {p.suffix.lower() for p in dataset.rglob("*") if p.is_file()}
    return MOTION_EXTENSION not in suffixes and bool(suffixes & set(AUDIO_EXTENSIONS))


def _print_gestures(table: GestureStatsTable, args: argparse.Namespace) -> None:
    from gesture_robot.model.gesture_stats import format_per_file, format_stats_table, save_stats_csv

    print(format_stats_table(table.overall, table.units))
    if args.per_file:
        print(format_per_file(table))
    if args.gestures_csv:
        print(f"saved {save_stats_csv(table, args.gestures_csv)}")
