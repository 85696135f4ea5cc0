"""A dataset made ready for training: aligned takes per split, and batch sources over them.

Frames (not files) are the training items. The DAE sees single poses; SpeechE and the baseline
see context windows of speech features (past + 1 + future frames, the pad frame beyond each
take's edges) that are gathered per batch from one padded array, so a corpus of 206,000 frames
never needs its 61-frame windows in memory (that would be ~1.5 GB of float32 for 30 features).
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np
import torch

from gesture_robot.errors import GestureRobotError
from gesture_robot.motion import Split, Take, discover_pairs, load_takes, split_pairs
from gesture_robot.motion.features import MotionNormalizer, motion_features

if TYPE_CHECKING:
    from gesture_robot.audio import FeatureRecipe

log = logging.getLogger(__name__)


@dataclass
class PreparedDataset:
    """Aligned takes of each split part at the recipe's rate, and what was left out."""

    source: Path
    recipe: "FeatureRecipe"
    split: Split
    train: list[Take]
    validation: list[Take]
    test: list[Take]
    joint_names: tuple[str, ...]
    rejected: list[str] = field(default_factory=list)

    @property
    def fps(self) -> float:
        return float(self.recipe.fps)

    def fingerprint(self) -> str:
        """Changes when the files, their split or their frame counts change (guards --resume)."""
        digest = hashlib.sha256(self.recipe.name.encode())
        for part in (self.train, self.validation, self.test):
            for take in part:
                digest.update(f"{take.name}:{take.n_frames};".encode())
            digest.update(b"|")
        return digest.hexdigest()[:16]


def prepare_dataset(source: str | Path, recipe: "FeatureRecipe",
                    split: Sequence[float] = (0.9, 0.05, 0.05), seed: int = 0, progress: bool = True,
                    parts: Sequence[str] = ("train", "validation", "test")) -> PreparedDataset:
    """Find the pairs, split them by file and load the parts asked for (others stay empty)."""
    pairs = discover_pairs(source)
    try:
        chosen = split_pairs(pairs, split, seed=seed)
    except ValueError as exc:
        raise GestureRobotError(f"{source}: cannot split {len(pairs)} pairs: {exc}") from None
    loaded: dict[str, list[Take]] = {}
    rejected: list[str] = []
    for part in ("train", "validation", "test"):
        if part not in parts or not getattr(chosen, part):
            loaded[part] = []
            continue
        result = load_takes(getattr(chosen, part), recipe, fps=float(recipe.fps), progress=progress)
        loaded[part] = result.takes
        rejected += [f"{r.name}: {r.reason}" for r in result.rejected]
    names = {t.joint_names for takes in loaded.values() for t in takes}
    if len(names) > 1:
        raise GestureRobotError(f"{source}: the split parts use different skeletons; a dataset needs one skeleton")
    for part in parts:
        if not loaded[part]:
            raise GestureRobotError(f"{source}: the {part} part of the split has no usable take "
                                    f"({len(pairs)} pairs, split {tuple(split)}); add files or change --split")
    return PreparedDataset(source=Path(source), recipe=recipe, split=chosen, train=loaded["train"],
                           validation=loaded["validation"], test=loaded["test"],
                           joint_names=next(iter(names)), rejected=rejected)


def fit_motion_normalizer(takes: Sequence[Take]) -> MotionNormalizer:
    """The paper's statistics over the training takes: positions + velocities, (J * 6,) each."""
    return MotionNormalizer.fit(motion_features(t.positions, t.fps) for t in takes)


def flat_positions(takes: Sequence[Take]) -> np.ndarray:
    """All frames of all takes as flat poses (N, J * 3) float32."""
    return np.concatenate([t.positions.reshape(t.n_frames, -1) for t in takes]).astype(np.float32)


def normalised_motion(takes: Sequence[Take], normalizer: MotionNormalizer) -> np.ndarray:
    """All frames' normalised positions + velocities (N, J * 6) float32."""
    return np.concatenate([normalizer.normalize(motion_features(t.positions, t.fps)) for t in takes]).astype(np.float32)


class WindowSource:
    """Context windows of speech features, one per frame of every take, with a target per frame.

    features: per take (T_k, F); targets: (sum T_k, D), frames in take order. Window i holds the
    frames i - past .. i + future of its take, the pad frame where those fall outside it.
    """

    def __init__(self, features: Sequence[np.ndarray], targets: torch.Tensor, past_frames: int,
                 future_frames: int, pad_frame: np.ndarray):
        pad = np.asarray(pad_frame, dtype=np.float32)[None, :]
        padded, starts, offset = [], [], 0
        for take_features in features:
            n_frames = len(take_features)
            padded.append(np.concatenate([np.repeat(pad, past_frames, 0), take_features.astype(np.float32),
                                          np.repeat(pad, future_frames, 0)]))
            starts.append(offset + np.arange(n_frames))
            offset += n_frames + past_frames + future_frames
        if sum(len(f) for f in features) != len(targets):
            raise ValueError(f"{sum(len(f) for f in features)} feature frames but {len(targets)} targets")
        self.padded = torch.from_numpy(np.concatenate(padded))             # (frames + pads, F)
        self.starts = torch.from_numpy(np.concatenate(starts))             # (N,)
        self.offsets = torch.arange(past_frames + 1 + future_frames)      # (W,)
        self.targets = targets

    def __len__(self) -> int:
        return len(self.starts)

    def batch(self, indices: torch.Tensor, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        """(windows (B, W, F), targets (B, D)) on `device`."""
        rows = self.starts[indices][:, None] + self.offsets[None, :]
        return self.padded[rows].to(device), self.targets[indices].to(device)


def silence_pad_frame(recipe: "FeatureRecipe", train_features: Sequence[np.ndarray]) -> np.ndarray:
    """The features of one second of silence (what a live model hears before speech starts).

    Like the authors' pad (the first frame of a silent recording). Where a recipe gives
    non-finite values for digital silence, the per-dimension minimum over the training frames
    stands in (the quietest the model has heard).
    """
    from gesture_robot.audio import extract_features

    silence = np.zeros(int(recipe.sample_rate), dtype=np.float32)
    try:
        frames = extract_features(silence, int(recipe.sample_rate), recipe)
    except GestureRobotError as exc:
        log.info("silence gives no features (%s); padding with the training minimum", exc)
        frames = np.zeros((0, int(recipe.n_features)), dtype=np.float32)
    if len(frames) and np.all(np.isfinite(frames[len(frames) // 2])):
        return frames[len(frames) // 2].astype(np.float32)
    return np.concatenate(list(train_features)).min(axis=0).astype(np.float32)
