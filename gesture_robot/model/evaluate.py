"""Objective evaluation as in the paper's Table 1 and Figure 5 (Kucherenko et al., IVA 2019).

For each model, on the test split of a dataset: APE against the ground truth, average
acceleration and average jerk (per-frame differences at the model rate, joint norms averaged
over joints and frames; also per second), each as mean and std over the test files. Two
reference rows: the static mean pose (the training data's mean pose held still: APE of "doing
nothing", zero motion) and the ground truth itself (APE 0, the motion statistics to aim for).
Figure 5: histograms of per-frame acceleration for all joints, the shoulders and the hands.
The table averages over every joint the model predicts, or over Table 1's 64 nodes including End
Sites (`PAPER64_JOINTS`), optionally narrowed to named joints; its first line says which.
"""

from __future__ import annotations

import csv
import logging
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from tqdm import tqdm

from gesture_robot.audio.recipes import FeatureRecipe
from gesture_robot.errors import GestureRobotError
from gesture_robot.model.evaluate_options import JOINT_SETS, EvaluationOptions
from gesture_robot.model.fgd_embedder import FgdEmbedder, fgd
from gesture_robot.model.gesture_stats import GestureStatsTable, arm_joints, dataset_stats, lateral_axis_of
from gesture_robot.model.metrics import FileMetrics, MetricSummary, acceleration_magnitudes, file_metrics, summarise
from gesture_robot.model.protocol import PoseModel
from gesture_robot.model.sampling import SamplingOptions
from gesture_robot.model.train_options import TrainOptions
from gesture_robot.motion import Pair, Take, discover_pairs, load_takes, split_pairs
from gesture_robot.option_fields import default_of
from gesture_robot.text_table import format_text_table

log = logging.getLogger(__name__)

GROUND_TRUTH = "ground truth"
STATIC_MEAN_POSE = "static mean pose"
_FINGER_WORDS = ("thumb", "index", "middle", "ring", "pinky", "finger", "end")


#: The 64 nodes Table 1 averages over: the paper's skeleton (Takeuchi et al. 2017) with its 13 End
#: Sites, in the order of the authors' evaluation/joints.txt, whose `Site1..Site13` are named here as
#: this project names End Sites (`<parent>_End`, motion/bvh.py).
PAPER64_JOINTS: tuple[str, ...] = (
    "Hips",
    "Spine",
    "Spine1",
    "Neck",
    "Head",
    "Head_End",
    *(f"Left{part}" for part in ("Shoulder", "Arm", "ForeArm", "Hand")),
    *(
        f"LeftHand{finger}{k}"
        for finger in ("Thumb", "Index", "Middle", "Ring", "Pinky")
        for k in ("1", "2", "3", "3_End")
    ),
    *(f"Right{part}" for part in ("Shoulder", "Arm", "ForeArm", "Hand")),
    *(
        f"RightHand{finger}{k}"
        for finger in ("Thumb", "Index", "Middle", "Ring", "Pinky")
        for k in ("1", "2", "3", "3_End")
    ),
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "LeftToeBase",
    "LeftToeBase_End",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
    "RightToeBase",
    "RightToeBase_End",
)


@dataclass(frozen=True)
class JointSelection:
    """Which joints Table 1's measures average over, and a line that says so."""

    indices: tuple[int, ...]
    description: str


def select_joints(
    joint_names: Sequence[str], joint_set: str = JOINT_SETS[0], subset: Sequence[str] | None = None
) -> JointSelection:
    """The joints of `joint_set` ("model": every joint the model predicts; "paper64": Table 1's
    64 nodes incl. End Sites), narrowed to `subset` (the authors' `calc_errors.py -s JOINT ...`)."""
    names = list(joint_names)
    end_sites = sum(n.endswith("_End") for n in names)
    if joint_set == "model":
        chosen = names
        description = f"all {len(names)} joints of the model ({end_sites} End Sites)"
    elif joint_set == "paper64":
        missing = [n for n in PAPER64_JOINTS if n not in names]
        if missing:
            raise GestureRobotError(
                f"--joints paper64 needs the paper's 64 nodes, but the model's skeleton lacks {len(missing)} "
                f"({', '.join(missing[:4])}, ...); it applies to models trained with --end-sites on data with "
                "the paper's (Takeuchi) skeleton; use --joints model"
            )
        chosen = list(PAPER64_JOINTS)
        description = "the paper's 64 nodes incl. 13 End Sites (Table 1)"
    else:
        raise GestureRobotError(f"--joints must be one of {', '.join(JOINT_SETS)}, not {joint_set!r}")
    if subset:
        unknown = [n for n in subset if n not in chosen]
        if unknown:
            raise GestureRobotError(
                f"-s {' '.join(unknown)}: not among {description}; pick from {', '.join(chosen[:6])}, ..."
            )
        chosen = [n for n in chosen if n in set(subset)]
        description = f"{len(chosen)} selected joints ({', '.join(chosen[:4])}{', ...' if len(chosen) > 4 else ''})"
    return JointSelection(indices=tuple(names.index(n) for n in chosen), description=description)


@dataclass
class Evaluation:
    """Table rows in order (models, then the two references) and per-frame accelerations.

    accelerations[name]: (N frames of all test files, J) acceleration norms, units / frame^2.
    """

    summaries: list[MetricSummary]
    accelerations: dict[str, np.ndarray]
    joint_names: tuple[str, ...]
    units: str
    test_files: list[str]
    per_file: dict[str, list[FileMetrics]] = field(default_factory=dict)
    joints: str = ""  # which joints the table's measures average over (JointSelection)
    gestures: GestureStatsTable | None = None
    #: Fréchet Gesture Distance of each row's motion to the test split's (with an FGD embedder)
    fgd: dict[str, float] = field(default_factory=dict)


def sampled_and_regression(models: dict[str, PoseModel], sampling: SamplingOptions) -> dict[str, PoseModel]:
    """The rows to compare: a model with a sampler gives two, its draws (with `sampling`) and its
    regression output (the same SpeechE + MotionD without the sampler); others one."""
    rows: dict[str, PoseModel] = {}
    for name, model in models.items():
        if not model.has_sampler:
            rows[name] = model
        else:
            rows[f"{name} sampled (T={sampling.temperature:g}, seed {sampling.seed})"] = model.with_sampling(sampling)
            rows[f"{name} regression"] = model.with_sampling(None)
    return rows


def _test_names_from_models(models: Sequence[PoseModel]) -> list[str] | None:
    """The test files the models were trained with (their provenance), where all agree."""
    lists = [tuple(m.provenance.get("split", {}).get("test", [])) for m in models]
    if lists and all(lists) and len(set(lists)) == 1:
        return list(lists[0])
    return None


def choose_test_pairs(
    dataset: str | Path, models: Sequence[PoseModel], split: Sequence[float] | None, seed: int
) -> list[Pair]:
    """The test split: the models' own (from training) unless `split` is given, else the default split."""
    pairs = discover_pairs(dataset)
    remembered = None if split is not None else _test_names_from_models(models)
    if remembered is not None:
        by_name = {p.name: p for p in pairs}
        found = [by_name[n] for n in remembered if n in by_name]
        if found:
            if len(found) < len(remembered):
                log.warning(
                    "%d of the models' %d test files are not in %s",
                    len(remembered) - len(found),
                    len(remembered),
                    dataset,
                )
            return found
    try:
        return list(split_pairs(pairs, split or default_of(TrainOptions, "split"), seed=seed).test)
    except ValueError as exc:
        raise GestureRobotError(f"{dataset}: cannot split {len(pairs)} pairs: {exc}") from None


def _check_skeleton(model: PoseModel, name: str, joint_names: tuple[str, ...]) -> None:
    if tuple(model.joint_names) != tuple(joint_names):
        raise GestureRobotError(
            f"model {name} has {len(model.joint_names)} joints ({', '.join(model.joint_names[:3])}"
            f" ...) but the dataset's BVH has {len(joint_names)} ({', '.join(joint_names[:3])} ...);"
            " evaluate a model on data with its own skeleton"
        )


def _load_for(
    recipe: FeatureRecipe, pairs: Sequence[Pair], cache: dict[str, list[Take]], end_sites: bool = False
) -> list[Take]:
    key = f"{recipe.name}|{end_sites}"
    if key not in cache:
        takes = load_takes(pairs, recipe, fps=float(recipe.fps), include_end_sites=end_sites).takes
        cache[key] = [t for t in takes if t.n_frames >= 4]
    return cache[key]


def evaluate_models(
    dataset: str | Path,
    models: dict[str, PoseModel],
    options: EvaluationOptions | None = None,
    fgd_embedder: "FgdEmbedder | None" = None,
    **settings: Any,
) -> Evaluation:
    """Evaluate each named model on the test split (see module docstring). `options` (default:
    `EvaluationOptions()`, the one home of the defaults), with `settings` (its fields by name:
    `split=(4, 1, 1)`) over it: with `gesture_statistics`, also the six gesture figures
    (`gesture_stats.py`) of each model on the test files' audio and of the ground truth;
    `joint_set` / `subset`: the joints the table's measures average over (`select_joints`); the
    histograms always use every joint. With `fgd_embedder` (trained on this dataset: `train
    --stage fgd-embedder`), also each row's FGD to the test split's motion."""
    options = replace(options or EvaluationOptions(), **settings)
    if not models:
        raise GestureRobotError("no model to evaluate; give --model")
    pairs = choose_test_pairs(dataset, list(models.values()), options.split, options.seed)
    cache: dict[str, list[Take]] = {}
    summaries: list[MetricSummary] = []
    accelerations: dict[str, np.ndarray] = {}
    per_file: dict[str, list[FileMetrics]] = {}
    generated: dict[str, list[np.ndarray]] = {}
    reference_takes: list[Take] = []
    for name, model in models.items():
        takes = _load_for(model.recipe, pairs, cache, any(n.endswith("_End") for n in model.joint_names))
        if not takes:
            raise GestureRobotError(f"{dataset}: no usable test file (of {len(pairs)}) for model {name}")
        _check_skeleton(model, name, takes[0].joint_names)
        selection = select_joints(model.joint_names, options.joint_set, options.subset)
        joints = list(selection.indices)
        predictions = [
            model.predict_features(t.features)
            for t in tqdm(takes, desc=f"evaluating {name}", unit="file", disable=len(takes) < 2)
        ]
        per_file[name] = [file_metrics(p[:, joints], t.positions[:, joints]) for p, t in zip(predictions, takes)]
        summaries.append(summarise(name, per_file[name], model.fps))
        accelerations[name] = np.concatenate([acceleration_magnitudes(p) for p in predictions])
        generated[name] = predictions
        reference_takes = reference_takes or takes
    first = next(iter(models.values()))
    mean_pose = first.mean_pose
    per_file[STATIC_MEAN_POSE] = [
        file_metrics(np.broadcast_to(mean_pose, t.positions.shape)[:, joints], t.positions[:, joints])
        for t in reference_takes
    ]
    per_file[GROUND_TRUTH] = [file_metrics(t.positions[:, joints], t.positions[:, joints]) for t in reference_takes]
    summaries.append(summarise(STATIC_MEAN_POSE, per_file[STATIC_MEAN_POSE], first.fps))
    summaries.append(summarise(GROUND_TRUTH, per_file[GROUND_TRUTH], first.fps))
    accelerations[GROUND_TRUTH] = np.concatenate([acceleration_magnitudes(t.positions) for t in reference_takes])
    gestures = None
    if options.gesture_statistics:
        arm = arm_joints(reference_takes[0].joint_names, lateral_axis_of(first.skeleton.up_axis, first.skeleton.facing))
        gestures = dataset_stats(
            pairs, models, {t.name: t.positions for t in reference_takes}, arm, GROUND_TRUTH, first.fps
        )
        gestures.units = first.skeleton.units
    fgd_rows = {}
    if fgd_embedder is not None:
        fgd_embedder.check_skeleton(reference_takes[0].joint_names, str(dataset))
        if abs(fgd_embedder.fps - first.fps) > 1e-9:
            raise GestureRobotError(
                f"the FGD embedder was trained at {fgd_embedder.fps:g} fps, the models run at "
                f"{first.fps:g}; train one at their rate (train --stage fgd-embedder --fps)"
            )
        real = [t.positions for t in reference_takes]
        generated[STATIC_MEAN_POSE] = [np.broadcast_to(mean_pose, t.positions.shape) for t in reference_takes]
        fgd_rows = {name: fgd(fgd_embedder, motion, real) for name, motion in generated.items()}
    return Evaluation(
        summaries=summaries,
        accelerations=accelerations,
        joint_names=reference_takes[0].joint_names,
        units=first.skeleton.units,
        test_files=[t.name for t in reference_takes],
        per_file=per_file,
        gestures=gestures,
        joints=selection.description,
        fgd=fgd_rows,
    )


# ------------------------------------------------------------------------------------ table
CSV_COLUMNS = (
    "model",
    "files",
    "ape_mean",
    "ape_std",
    "acceleration_mean",
    "acceleration_std",
    "acceleration_per_s2_mean",
    "acceleration_per_s2_std",
    "jerk_mean",
    "jerk_std",
    "jerk_per_s3_mean",
    "jerk_per_s3_std",
    "units",
    "joints",
    "fgd",
)


def format_table(evaluation: Evaluation) -> str:
    """The paper's Table 1 as plain text: mean ± std over test files, per frame and per second."""
    u = evaluation.units
    header = (
        "model",
        "files",
        f"APE ({u})",
        f"acceleration ({u}/frame²)",
        f"({u}/s²)",
        f"jerk ({u}/frame³)",
        f"({u}/s³)",
    )
    rows: list[tuple[str, ...]] = [header]
    for s in evaluation.summaries:
        acc_s, acc_s_std = s.acceleration_per_second2
        jerk_s, jerk_s_std = s.jerk_per_second3
        rows.append(
            (
                s.name,
                str(s.n_files),
                f"{s.ape_mean:.3f} ± {s.ape_std:.3f}",
                f"{s.acceleration_mean:.4f} ± {s.acceleration_std:.4f}",
                f"{acc_s:.1f} ± {acc_s_std:.1f}",
                f"{s.jerk_mean:.4f} ± {s.jerk_std:.4f}",
                f"{jerk_s:.0f} ± {jerk_s_std:.0f}",
            )
        )
    if evaluation.fgd:
        rows = [
            (*rows[0], "FGD"),
            *((*row, _fgd_cell(evaluation.fgd.get(s.name))) for row, s in zip(rows[1:], evaluation.summaries)),
        ]
    table = format_text_table(rows)
    return f"joints: {evaluation.joints}\n{table}" if evaluation.joints else table


def _fgd_value(evaluation: Evaluation, name: str) -> float | str:
    """The row's FGD for the CSV: empty without an embedder, 0 for the ground truth itself."""
    if not evaluation.fgd:
        return ""
    return evaluation.fgd.get(name, 0.0)


def _fgd_cell(value: float | None) -> str:
    if value is None:
        return "0 (itself)"
    return f"{value:.3f}" if np.isfinite(value) else "- (too short)"


def save_csv(evaluation: Evaluation, path: str | Path) -> Path:
    """One row per table row, numbers unrounded, columns `CSV_COLUMNS`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(CSV_COLUMNS)
        for s in evaluation.summaries:
            writer.writerow(
                [
                    s.name,
                    s.n_files,
                    s.ape_mean,
                    s.ape_std,
                    s.acceleration_mean,
                    s.acceleration_std,
                    *s.acceleration_per_second2,
                    s.jerk_mean,
                    s.jerk_std,
                    *s.jerk_per_second3,
                    evaluation.units,
                    evaluation.joints,
                    _fgd_value(evaluation, s.name),
                ]
            )
    return path


# ------------------------------------------------------------------------------------ Figure 5
def joint_group(joint_names: Sequence[str], group: str) -> list[int]:
    """Indices of the shoulder or hand (wrist) joints of a skeleton, found by name.

    BVH skeletons of the Trinity / Mixamo kind call the shoulder ball joint "RightArm" (the
    "RightShoulder" is the clavicle) and the wrist "RightHand"; others say "shoulder"/"wrist".
    """
    lower = [n.lower() for n in joint_names]
    if group == "all":
        return list(range(len(joint_names)))
    if group == "shoulders":
        rules = [lambda n: n in ("rightarm", "leftarm"), lambda n: "upperarm" in n, lambda n: "shoulder" in n]
    elif group == "hands":
        rules = [
            lambda n: n in ("righthand", "lefthand"),
            lambda n: "wrist" in n,
            lambda n: "hand" in n and not any(w in n for w in _FINGER_WORDS),
        ]
    else:
        raise ValueError(f"unknown joint group {group!r}")
    for rule in rules:
        found = [i for i, n in enumerate(lower) if rule(n)]
        if found:
            return found
    return []


def save_histograms(evaluation: Evaluation, path: str | Path, bins: int = 40) -> Path:
    """Relative frequency of per-frame acceleration (mean over the group's joints), each model
    against the ground truth, for all joints, shoulders and hands (the paper's Fig. 5)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = [(g, joint_group(evaluation.joint_names, g)) for g in ("all", "shoulders", "hands")]
    groups = [(g, idx) for g, idx in groups if idx]
    figure, axes = plt.subplots(1, len(groups), figsize=(5.2 * len(groups), 4), squeeze=False)
    for axis, (group, indices) in zip(axes[0], groups):
        per_frame = {name: acc[:, indices].mean(axis=1) for name, acc in evaluation.accelerations.items()}
        top = max(float(np.percentile(v, 99.5)) for v in per_frame.values() if len(v)) or 1.0
        edges = np.linspace(0.0, top, bins + 1)
        centres = 0.5 * (edges[1:] + edges[:-1])
        for name, values in per_frame.items():
            counts, _ = np.histogram(np.clip(values, 0, top), bins=edges)
            share = 100.0 * counts / max(len(values), 1)
            style = dict(color="black", linewidth=2.2) if name == GROUND_TRUTH else dict(linewidth=1.5)
            axis.plot(centres, share, label=name, **style)
        names = ", ".join(evaluation.joint_names[i] for i in indices[:4]) if group != "all" else "all joints"
        axis.set_title(f"{group} ({names})" if group != "all" else "all joints", fontsize=10)
        axis.set_xlabel(f"acceleration ({evaluation.units}/frame²)")
        axis.set_ylabel("frames (%)")
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=8)
    figure.suptitle("Acceleration distribution vs ground truth (cf. Kucherenko et al. 2019, Fig. 5)")
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path
