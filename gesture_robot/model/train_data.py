"""What training reads: a dataset's takes split by file, their noisy copies, and the batches of context windows.

The authors' data pipeline in one place (Kucherenko et al., IVA 2019; their
data_processing/ scripts): takes aligned at the recipe's frame rate, a white-noise copy of each
training take (add_noisy_data.sh), the DAE's values and the baseline's raw targets, and the two
batch sources SpeechE trains on (windows, or chunks of consecutive frames). `train.py` runs the
stages on them.
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np
import torch
from tqdm import tqdm

from gesture_robot.errors import GestureRobotError
from gesture_robot.model.pose_layout import interleave_velocities
from gesture_robot.motion import Split, Take, discover_pairs, load_takes, split_pairs
from gesture_robot.motion.features import motion_features, motion_velocities

if TYPE_CHECKING:
    from gesture_robot.audio import FeatureRecipe
    from gesture_robot.motion import Pair

log = logging.getLogger(__name__)

#: add_noisy_data.sh: `synth whitenoise vol 0.01` is uniform noise of peak 0.01 (full scale 1),
#: and `sox -m` scales each of its 2 inputs by 1/n = 1/2 to avoid clipping (sox(1), "mix").
AUGMENT_NOISE_PEAK = 0.01
AUGMENT_MIX_GAIN = 0.5


@dataclass
class PreparedDataset:
    """Aligned takes of each split part at the recipe's rate, and what was left out.

    `augmented` holds the white-noise and damaged copies of the training takes (same motion,
    noisier or damaged speech).
    """

    source: Path
    recipe: "FeatureRecipe"
    split: Split
    train: list[Take]
    validation: list[Take]
    test: list[Take]
    joint_names: tuple[str, ...]
    rejected: list[str] = field(default_factory=list)
    augmented: list[Take] = field(default_factory=list)

    @property
    def fps(self) -> float:
        return float(self.recipe.fps)

    @property
    def training_takes(self) -> list[Take]:
        """What SpeechE and the baseline learn from: the training takes and their noisy copies."""
        return self.train + self.augmented

    def fingerprint(self) -> str:
        """Changes when the files, their split or their frame counts change (guards --resume)."""
        digest = hashlib.sha256(self.recipe.name.encode())
        for part in (self.train, self.validation, self.test):
            for take in part:
                digest.update(f"{take.name}:{take.n_frames};".encode())
            digest.update(b"|")
        return digest.hexdigest()[:16]


def prepare_dataset(
    source: str | Path,
    recipe: "FeatureRecipe",
    split: Sequence[float],
    seed: int,
    progress: bool = True,
    parts: Sequence[str] = ("train", "validation", "test"),
    include_end_sites: bool = False,
) -> PreparedDataset:
    """Find the pairs, split them by file and load the parts asked for (others stay empty).

    `split` and `seed` have no defaults here: the training options' (`TrainOptions`) are theirs.
    include_end_sites: the BVH End Sites are joints of the skeleton (`<parent>_End`).
    """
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
        result = load_takes(
            getattr(chosen, part), recipe, fps=float(recipe.fps), progress=progress, include_end_sites=include_end_sites
        )
        loaded[part] = result.takes
        rejected += [f"{r.name}: {r.reason}" for r in result.rejected]
    names = {t.joint_names for takes in loaded.values() for t in takes}
    if len(names) > 1:
        raise GestureRobotError(f"{source}: the split parts use different skeletons; a dataset needs one skeleton")
    for part in parts:
        if not loaded[part]:
            raise GestureRobotError(
                f"{source}: the {part} part of the split has no usable take "
                f"({len(pairs)} pairs, split {tuple(split)}); add files or change --split"
            )
    return PreparedDataset(
        source=Path(source),
        recipe=recipe,
        split=chosen,
        train=loaded["train"],
        validation=loaded["validation"],
        test=loaded["test"],
        joint_names=next(iter(names)),
        rejected=rejected,
    )


def mix_white_noise(samples: np.ndarray, seed: int) -> np.ndarray:
    """`sox -m speech <(sox speech -p synth whitenoise vol 0.01)`: (speech + U(-0.01, 0.01)) / 2.

    float32 in [-1, 1] -> float32; the noise is uniform white noise of peak `AUGMENT_NOISE_PEAK`
    (sox's whitenoise spans full scale before `vol`), and both inputs are scaled by sox's mix gain.
    """
    rng = np.random.default_rng(seed)
    noise = rng.uniform(-AUGMENT_NOISE_PEAK, AUGMENT_NOISE_PEAK, size=len(samples))
    return (AUGMENT_MIX_GAIN * (np.asarray(samples, dtype=np.float64) + noise)).astype(np.float32)


def _take_seed(seed: int, name: str) -> int:
    return int.from_bytes(hashlib.sha256(f"{seed}\x00noise\x00{name}".encode()).digest()[:8], "little")


def noisy_copies(
    takes: Sequence[Take], pairs: Sequence["Pair"], recipe: "FeatureRecipe", seed: int, progress: bool = True
) -> list[Take]:
    """A copy of every take whose speech features come from its audio with white noise mixed in.

    The motion is the take's own; each take's noise is seeded by (seed, name), so every DDP rank
    and every resumed run sees the same copies.
    """
    from gesture_robot.audio import extract_features, load_audio
    from gesture_robot.audio.feature_cache import CachedFeatures, cached_features

    by_name = {pair.name: pair for pair in pairs}
    copies = []
    for take in tqdm(takes, desc="noisy copies", unit="take", disable=not progress or len(takes) < 2):
        audio_path, noise_seed = by_name[take.name].audio_path, _take_seed(seed, take.name)

        def analyse() -> CachedFeatures:
            samples, rate = load_audio(audio_path, recipe.sample_rate)
            noisy = mix_white_noise(samples, noise_seed)
            return CachedFeatures(extract_features(noisy, rate, recipe), len(samples) / rate)

        variant = f"white noise peak {AUGMENT_NOISE_PEAK}, gain {AUGMENT_MIX_GAIN}, seed {noise_seed}"
        features = cached_features(audio_path, recipe, analyse, variant).features
        copies.append(_copy_with_features(take, features, "noise"))
    return copies


def _copy_with_features(take: Take, features: np.ndarray, suffix: str) -> Take:
    """`take` named `NAME+suffix` with other features of its own audio and its own motion, both
    cut to the shorter of the two (an altered copy's analysis may give a frame more or less)."""
    n_frames = min(len(features), take.n_frames)
    return replace(
        take,
        name=f"{take.name}+{suffix}",
        features=features[:n_frames].astype(np.float32),
        positions=take.positions[:n_frames],
    )


def damaged_copies(
    takes: Sequence[Take],
    pairs: Sequence["Pair"],
    recipe: "FeatureRecipe",
    chains: Sequence[str],
    progress: bool = True,
) -> list[Take]:
    """A copy of every take per damage chain (`audio.degrade`: "8k", "11k", "mulaw", "mp3like",
    "+"-joined), features from its audio through that chain, motion the take's own.

    The damage is applied at the recipe's rate (what the features read), so a band limit above
    the recipe's Nyquist frequency changes nothing; features are cached per chain."""
    from gesture_robot.audio import extract_features, load_audio
    from gesture_robot.audio.degrade import check_chain, degrade
    from gesture_robot.audio.feature_cache import CachedFeatures, cached_features

    for chain in chains:
        check_chain(chain)
    by_name = {pair.name: pair for pair in pairs}
    copies = []
    jobs = [(take, chain) for chain in chains for take in takes]
    for take, chain in tqdm(jobs, desc="damaged copies", unit="take", disable=not progress or len(jobs) < 2):
        audio_path = by_name[take.name].audio_path

        def analyse(path: Path = audio_path, chain: str = chain) -> CachedFeatures:
            samples, rate = load_audio(path, recipe.sample_rate)
            return CachedFeatures(extract_features(degrade(samples, rate, chain), rate, recipe), len(samples) / rate)

        features = cached_features(audio_path, recipe, analyse, f"damage {chain}").features
        copies.append(_copy_with_features(take, features, chain))
    return copies


def dae_values(takes: Sequence[Take], with_velocities: bool) -> np.ndarray:
    """All frames of all takes as the DAE's values (N, J * 3) or (N, J * 6) float32.

    With velocities: positions and their derivative (units per second) interleaved per joint,
    the authors' layout (`pose_layout.interleave_velocities`).
    """
    if not with_velocities:
        return np.concatenate([t.positions.reshape(t.n_frames, -1) for t in takes]).astype(np.float32)
    return np.concatenate(
        [interleave_velocities(t.positions, motion_velocities(t.positions, t.fps)) for t in takes]
    ).astype(np.float32)


def raw_motion(takes: Sequence[Take]) -> np.ndarray:
    """All frames' raw positions + velocities (N, J * 6) float32, positions first (the baseline's Y)."""
    return np.concatenate([motion_features(t.positions, t.fps) for t in takes]).astype(np.float32)


class WindowSource:
    """Context windows of speech features, one per frame of every take, with a target per frame.

    features: per take (T_k, F); targets: (sum T_k, D), frames in take order. Window i holds the
    frames i - past .. i + future of its take, the pad frame where those fall outside it. The
    padded frames live once in one array; windows are gathered per batch (a 206,000-frame corpus
    never needs its 61-frame windows in memory: ~1.5 GB of float32 for 30 features).
    """

    def __init__(
        self,
        features: Sequence[np.ndarray],
        targets: torch.Tensor,
        past_frames: int,
        future_frames: int,
        pad_frame: np.ndarray,
    ):
        pad = np.asarray(pad_frame, dtype=np.float32)[None, :]
        padded, starts, offset = [], [], 0
        for take_features in features:
            n_frames = len(take_features)
            padded.append(
                np.concatenate(
                    [np.repeat(pad, past_frames, 0), take_features.astype(np.float32), np.repeat(pad, future_frames, 0)]
                )
            )
            starts.append(offset + np.arange(n_frames))
            offset += n_frames + past_frames + future_frames
        if sum(len(f) for f in features) != len(targets):
            raise ValueError(f"{sum(len(f) for f in features)} feature frames but {len(targets)} targets")
        self.take_frames = [len(f) for f in features]
        self.padded = torch.from_numpy(np.concatenate(padded))  # (frames + pads, F)
        self.starts = torch.from_numpy(np.concatenate(starts))  # (N,)
        self.offsets = torch.arange(past_frames + 1 + future_frames)  # (W,)
        self.targets = targets

    def __len__(self) -> int:
        return len(self.starts)

    def batch(self, indices: torch.Tensor, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        """(windows (B, W, F), targets (B, D)) on `device`."""
        rows = self.starts[indices][:, None] + self.offsets[None, :]
        return self.padded[rows].to(device), self.targets[indices].to(device)


class ChunkSource:
    """Runs of `chunk_frames` consecutive frames of one take of `windows`, with their context and targets.

    The one input path of SpeechE and the baseline. An item is a chunk: the padded feature
    frames its windows need (chunk + past + future frames) and the chunk's targets; SpeechE's
    per-frame layers then run once per frame instead of once per window that contains it
    (`ChunkedSpeechEncoder`). `chunk_frames=1` gives the paper's independent windows. Each take
    is tiled by chunks from its start; the last chunk is aligned to the take's end (it may
    overlap the one before), so every frame is a target at least once per epoch. Chunks are
    shortened to the shortest take.
    """

    def __init__(self, windows: WindowSource, chunk_frames: int):
        self.chunk_frames = max(1, min(int(chunk_frames), min(windows.take_frames)))
        if self.chunk_frames < chunk_frames:
            log.info("chunks shortened to %d frames (the shortest take)", self.chunk_frames)
        self.windows = windows
        starts, take_start = [], 0
        for n_frames in windows.take_frames:
            local = list(range(0, n_frames - self.chunk_frames + 1, self.chunk_frames))
            if local[-1] + self.chunk_frames < n_frames:
                local.append(n_frames - self.chunk_frames)
            starts += [take_start + s for s in local]
            take_start += n_frames
        self.chunk_starts = torch.tensor(starts, dtype=torch.long)  # first frame index of each chunk
        self.span = torch.arange(self.chunk_frames + len(windows.offsets) - 1)  # chunk + past + future
        self.chunk_offsets = torch.arange(self.chunk_frames)

    def __len__(self) -> int:
        return len(self.chunk_starts)

    def batch(self, indices: torch.Tensor, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        """(frames (B, chunk + past + future, F), targets (B * chunk, D)) on `device`."""
        first = self.chunk_starts[indices]
        padded_rows = self.windows.starts[first][:, None] + self.span[None, :]
        target_rows = (first[:, None] + self.chunk_offsets[None, :]).reshape(-1)
        return self.windows.padded[padded_rows].to(device), self.windows.targets[target_rows].to(device)
