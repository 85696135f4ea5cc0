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
    """The pad frame beyond each take's edges: the audio stage's silence frame for the recipe.

    Like the authors' pad (the first frame of a silent recording, prosody 0), so a live model
    hears before speech starts what it was trained to see beyond the edges. Where a recipe gives
    non-finite values for digital silence, the per-dimension minimum over the training frames
    stands in (the quietest the model has heard).
    """
    from gesture_robot.audio.windows import silence_pad_frame as audio_silence_pad_frame

    pad = audio_silence_pad_frame(recipe)
    if np.all(np.isfinite(pad)):
        return pad.astype(np.float32)
    log.info("silence gives non-finite %s features; padding with the training minimum", recipe.name)
    return np.concatenate(list(train_features)).min(axis=0).astype(np.float32)


class ChunkSource:
    """Runs of `chunk_frames` consecutive frames of one take, with their context and targets.

    An item is a chunk: the padded feature frames its windows need (chunk + past + future
    frames) and the chunk's targets. SpeechE's per-frame layers then run once per frame of a
    chunk instead of once per window that contains the frame (61 times in the paper's setup);
    `ChunkedSpeechEncoder` unfolds the windows after those layers. Each take is tiled by chunks
    from its start; the last chunk is aligned to the take's end (it may overlap the one before),
    so every frame is a target at least once per epoch. Takes shorter than a chunk are one
    shorter chunk each and are kept out of batches of full chunks by the caller's chunk size.
    """

    def __init__(self, features: Sequence[np.ndarray], targets: torch.Tensor, past_frames: int,
                 future_frames: int, pad_frame: np.ndarray, chunk_frames: int):
        shortest = min(len(f) for f in features)
        self.chunk_frames = max(1, min(int(chunk_frames), shortest))
        if self.chunk_frames < chunk_frames:
            log.info("chunks shortened to %d frames (the shortest take)", self.chunk_frames)
        self.windows = WindowSource(features, targets, past_frames, future_frames, pad_frame)
        starts, take_start = [], 0
        for take_features in features:
            n_frames = len(take_features)
            local = list(range(0, n_frames - self.chunk_frames + 1, self.chunk_frames))
            if local[-1] + self.chunk_frames < n_frames:
                local.append(n_frames - self.chunk_frames)
            starts += [take_start + s for s in local]
            take_start += n_frames
        self.chunk_starts = torch.tensor(starts, dtype=torch.long)        # first frame index of each chunk
        self.span = torch.arange(self.chunk_frames + past_frames + future_frames)
        self.chunk_offsets = torch.arange(self.chunk_frames)

    def __len__(self) -> int:
        return len(self.chunk_starts)

    def batch(self, indices: torch.Tensor, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        """(frames (B, chunk + past + future, F), targets (B * chunk, D)) on `device`."""
        first = self.chunk_starts[indices]
        padded_rows = self.windows.starts[first][:, None] + self.span[None, :]
        target_rows = (first[:, None] + self.chunk_offsets[None, :]).reshape(-1)
        return self.windows.padded[padded_rows].to(device), self.windows.targets[target_rows].to(device)
