"""`gesture-robot evaluate`: the paper's objective measures for models on a dataset's test split."""

from __future__ import annotations

import argparse
from pathlib import Path

from gesture_robot.cli.train import _split

DESCRIPTION = """\
Evaluate one or more models on the test split of a dataset as in Kucherenko et al. (IVA 2019),
Table 1: APE (average position error against the motion capture), average acceleration and
average jerk (per-frame differences at 20 fps, joint norms averaged over joints and frames;
also in units per second), each as mean ± std over the test files. Two reference rows follow:
the static mean pose (the training mean pose held still) and the ground truth.

The test split is the one each model was trained with (recorded in the model file) unless
--split / --seed are given. --histograms draws the paper's Figure 5: the distribution of
per-frame acceleration for all joints, the shoulders and the hands, against the ground truth.
"""

EPILOG = """\
examples:
  gesture-robot evaluate corpus/ --model model.pt
  gesture-robot evaluate corpus/ --model model.pt --model base.pt -o table.csv --histograms fig5.png
  gesture-robot evaluate corpus/                     the shipped demo model
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("evaluate", help="APE, acceleration and jerk of models on a test split (Table 1)",
                              description=DESCRIPTION, epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dataset", type=Path, metavar="DATASET", help="folder of audio + .bvh pairs, or a CSV manifest")
    p.add_argument("--model", action="append", type=Path, default=[], metavar="MODEL",
                   help="model file (repeatable; default: the shipped demo model)")
    p.add_argument("-o", "--output", type=Path, metavar="TABLE.csv", help="also save the table as CSV")
    p.add_argument("--histograms", type=Path, metavar="OUT.png", help="save the acceleration histograms (Fig. 5)")
    p.add_argument("--split", type=_split, default=None, metavar="TR,VA,TE",
                   help="split to take the test files from (default: the models' own)")
    p.add_argument("--seed", type=int, default=0, help="split seed, with --split (default 0)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gesture_robot.model.evaluate import evaluate_models, format_table, save_csv, save_histograms
    from gesture_robot.model.gesture_model import DEFAULT_MODEL_PATH, GestureModel, load_default_model

    if args.model:
        models = {}
        for path in args.model:
            name = path.stem if path.stem not in models else str(path)
            models[name] = GestureModel.load(path)
    else:
        models = {f"demo ({DEFAULT_MODEL_PATH.name})": load_default_model()}
    evaluation = evaluate_models(args.dataset, models, split=args.split, seed=args.seed)
    print(f"test split: {len(evaluation.test_files)} files of {args.dataset}")
    print(format_table(evaluation))
    if args.output:
        print(f"saved {save_csv(evaluation, args.output)}")
    if args.histograms:
        print(f"saved {save_histograms(evaluation, args.histograms)}")
    return 0
