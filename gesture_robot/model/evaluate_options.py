"""What `gesture-robot evaluate` measures over (`EvaluationOptions`), with each default and its help once.

Apart from `model.evaluate` (numpy, torch for the FGD embedder) so that the command builds its
parser from these fields (`gesture_robot.option_fields`) without importing the evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass

from gesture_robot.model.train_options import split_fractions
from gesture_robot.option_fields import option

#: The joints Table 1's measures can average over (`evaluate.select_joints`).
JOINT_SETS: tuple[str, ...] = ("model", "paper64")


@dataclass(frozen=True)
class EvaluationOptions:
    """The test split and the joints of `evaluate_models`; `subset` narrows the joint set to named
    joints (`-s JOINT ...`, the authors' calc_errors.py), None: all of it."""

    split: tuple[float, float, float] | None = option(
        None,
        "split to take the test files from (default: the models' own)",
        metavar="TR,VA,TE",
        parse=split_fractions,
    )
    seed: int = option(0, "split seed, with --split (default {default})")
    joint_set: str = option(
        "model",
        "joints Table 1's measures average over: model (every joint the model predicts) "
        "or paper64 (the paper's 64 nodes incl. End Sites: models trained with --end-sites on the "
        "paper's skeleton); the table says which (default {default})",
        flag="--joints",
        choices=JOINT_SETS,
    )
    subset: tuple[str, ...] | None = None  # cli/evaluate.py's -s/--select JOINT ...
    gesture_statistics: bool = option(
        True,
        "skip the gesture statistics (they run each model twice more per file: full band and band-limited)",
        flag="--no-gestures",
    )
