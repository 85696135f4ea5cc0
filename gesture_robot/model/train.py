"""Training the paper's models on a dataset of speech + motion capture, as the authors' code does.

Stages (Kucherenko et al., IVA 2019, Sec. 2.3-2.4 and 4; numbers from the authors' code,
GestureGeneration/Speech_driven_gesture_generation_with_autoencoder):
- `dae`: the denoising motion autoencoder (MotionE + MotionD) on frames normalised by the one
  `PoseNormalisation` (max |Y_train| per dimension, uncentred: ae/utils/utils.py). Gaussian input
  noise of std 0.05 x one global std of the normalised training data (config.yaml
  `noise_variance`, learn_dataset_encoding.py `np.std(train_data, axis=(0, 1))`); dropout with
  keep-probability 0.9 on every layer's input (`dropout_keep_prob`, DAE.py); weights uniform in
  +-2 sqrt(6 / (in + out)), biases 0 (DAE.py `_create_variables`); loss = MSE of the
  error rescaled by max_val, plus optional L2 weight decay (utils.py `loss_reconstruction`,
  DAE.py `_create_variables`); Adam 1e-4, batch 128, 20 epochs, stop once the validation error is
  50 % above the best (`lr`, flags.py `batch_size`, `training_epochs`, `delta_for_early_stopping`).
- `speech`: SpeechE maps speech context windows to MotionE's representation of the pose at the
  window's centre, with MotionE frozen; Keras' default initialisation; Adam 1e-3 (train.py),
  batch 2048, up to 120 epochs.
- `all`: `dae` then `speech`; the model file is SpeechE + MotionD.
- `baseline`: the speech encoder regresses raw, unnormalised positions + velocities, as the
  authors' train.py on `Y_train.npy` (that is what gives the paper's baseline jerk).

Every training take gets a copy with white noise mixed in (data_processing/add_noisy_data.sh:
`sox ... synth whitenoise vol 0.01 | sox -m`), on by default as theirs. Context windows are
padded with a room-noise frame (`audio.windows.room_noise_pad_frame`). Presets: `paper` (the
authors' train.py: 3 x FC 256, GRU 256; DAE on positions + velocities) and `published` (the
shape of the published Trinity model: 2 x FC 256, GRU 128, DAE 138 -> 112 on positions).

Every stage keeps its best weights and saves a resumable state after each epoch
(`train_loop.py`). The model file is written at the end (atomically) with a loss-curve PNG.
"""

from __future__ import annotations

import hashlib
import logging
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from gesture_robot.audio.windows import room_noise_pad_frame
from gesture_robot.errors import CheckpointError, GestureRobotError
from gesture_robot.model.autoencoder import (MotionAutoencoder, MotionAutoencoderConfig, PoseNormalisation,
                                             default_bottleneck)
from gesture_robot.model.chunked import ChunkedSpeechEncoder
from gesture_robot.model.gesture_model import GestureModel, Skeleton
from gesture_robot.model.pose_layout import interleave_velocities
from gesture_robot.model.speech_encoder import SpeechEncoder, SpeechEncoderConfig
from gesture_robot.model.train_loop import (DistributedContext, EpochRecord, LossFunction, StageSettings,
                                            TensorSource, TrainingState, fit, load_state, setup_distributed,
                                            shutdown_distributed, state_path_for)
from gesture_robot.motion import Split, Take, discover_pairs, load_takes, split_pairs
from gesture_robot.motion.features import motion_features, motion_velocities

if TYPE_CHECKING:
    from gesture_robot.audio import FeatureRecipe
    from gesture_robot.motion import Pair

log = logging.getLogger(__name__)

STAGES = ("all", "dae", "speech", "baseline")
#: DAE settings of the authors' motion_repr_learning/ae/config.yaml and utils/flags.py.
DAE_LEARNING_RATE = 1e-4            # `lr: 0.0001`
DAE_NOISE_FRACTION = 0.05           # `noise_variance: 0.05`, times one global std of the data
DAE_KEEP_PROBABILITY = 0.9          # `dropout_keep_prob: 0.9`, on every layer's input
DAE_STOP_ABOVE_BEST = 0.5           # `delta_for_early_stopping: 0.5`: stop at 50 % above the best
DAE_WEIGHT_DECAY = 0.0              # flags.py `weight_decay 0.0` (config.yaml leaves it disabled)
DAE_EPOCHS = 20                     # flags.py `training_epochs 20`
DAE_BATCH = 128                     # flags.py `batch_size 128`
#: SpeechE / baseline: the authors' train.py (`Adam(lr=0.001)`).
SPEECH_LEARNING_RATE = 1e-3
#: add_noisy_data.sh: `synth whitenoise vol 0.01` is uniform noise of peak 0.01 (full scale 1),
#: and `sox -m` scales each of its 2 inputs by 1/n = 1/2 to avoid clipping (sox(1), "mix").
AUGMENT_NOISE_PEAK = 0.01
AUGMENT_MIX_GAIN = 0.5


@dataclass(frozen=True)
class Preset:
    """Network shapes `--preset` names; any explicit option overrides its value."""

    frame_widths: tuple[int, ...]
    gru_units: int
    dae_velocities: bool
    bottleneck: int | None          # None: the paper's 325/384 ratio of the DAE input width


PRESETS: dict[str, Preset] = {
    # The authors' train.py: three TimeDistributed Dense(256) layers and GRU(256); the paper's DAE
    # reads positions + velocities (Sec. 3.2) compressed 325 of 384.
    "paper": Preset(frame_widths=(256, 256, 256), gru_units=256, dae_velocities=True, bottleneck=None),
    # The published Trinity model that `import-iva19` reads: Dense 256 x 2, GRU 128, DAE 138 -> 112.
    "published": Preset(frame_widths=(256, 256), gru_units=128, dae_velocities=False, bottleneck=112),
}


@dataclass
class TrainOptions:
    """Everything `gesture-robot train` can set. None: from `preset`. Defaults: the authors' code."""

    dataset: Path
    output: Path
    stage: str = "all"
    preset: str = "paper"
    recipe: str = "mfcc+prosody"
    past_frames: int = 30
    future_frames: int = 30
    bottleneck: int | None = None
    dae_hidden: int | None = None         # one hidden layer each side of the bottleneck, or none
    dae_velocities: bool | None = None    # DAE on positions + velocities (the paper) or positions
    dae_epochs: int = DAE_EPOCHS
    speech_epochs: int = 120
    dae_batch: int = DAE_BATCH
    speech_batch: int = 2048
    dae_learning_rate: float = DAE_LEARNING_RATE
    learning_rate: float = SPEECH_LEARNING_RATE
    patience: int = 10                    # SpeechE / baseline: epochs without a better validation loss
    dae_stop_above_best: float = DAE_STOP_ABOVE_BEST
    dae_keep_probability: float = DAE_KEEP_PROBABILITY
    dae_weight_decay: float = DAE_WEIGHT_DECAY
    noise_fraction: float = DAE_NOISE_FRACTION
    augment: bool = True                  # a white-noise copy of every training take
    end_sites: bool = False               # BVH End Sites are joints too (the paper's 64 nodes count them)
    frame_widths: tuple[int, ...] | None = None
    gru_units: int | None = None
    dropout: float = 0.1
    chunk_frames: int = 32                # >1: SpeechE batches of runs of frames (chunked.py); 1: windows
    threads: int = 0                      # torch CPU threads, 0 = torch's default
    split: tuple[float, float, float] = (0.9, 0.05, 0.05)
    seed: int = 0
    resume: bool = False
    device: str = "auto"
    progress: bool = True
    skeleton_name: str = ""
    units: str = "cm"
    up_axis: str = "+y"
    facing: str = "-z"
    extra_provenance: dict[str, Any] = field(default_factory=dict)

    def with_preset(self) -> "TrainOptions":
        """A copy with every None filled from the preset (a bottleneck of None stays: it needs the data)."""
        if self.preset not in PRESETS:
            raise GestureRobotError(f"--preset must be one of {', '.join(PRESETS)}, not {self.preset!r}")
        preset = PRESETS[self.preset]
        return replace(self, frame_widths=tuple(self.frame_widths or preset.frame_widths),
                       gru_units=self.gru_units if self.gru_units is not None else preset.gru_units,
                       dae_velocities=(self.dae_velocities if self.dae_velocities is not None
                                       else preset.dae_velocities),
                       bottleneck=self.bottleneck if self.bottleneck is not None else preset.bottleneck)

    def check(self) -> None:
        if self.stage not in STAGES:
            raise GestureRobotError(f"--stage must be one of {', '.join(STAGES)}, not {self.stage!r}")
        for name in ("past_frames", "future_frames"):
            if getattr(self, name) < 0:
                raise GestureRobotError(f"--{name.replace('_', '-')} must be 0 or more, got {getattr(self, name)}")
        for name in ("dae_epochs", "speech_epochs", "dae_batch", "speech_batch", "patience", "chunk_frames"):
            if getattr(self, name) < 1:
                raise GestureRobotError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")
        for name in ("bottleneck", "gru_units"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise GestureRobotError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")
        if not self.learning_rate > 0 or not self.dae_learning_rate > 0:
            raise GestureRobotError("--learning-rate and --dae-learning-rate must be > 0")
        if not 0 <= self.noise_fraction < 10 or not 0 <= self.dropout < 1:
            raise GestureRobotError("--noise must be between 0 and 10 and --dropout in [0, 1)")
        if not 0 < self.dae_keep_probability <= 1 or self.dae_weight_decay < 0 or not self.dae_stop_above_best > 0:
            raise GestureRobotError("--dae-keep-probability must be in (0, 1], --dae-weight-decay >= 0 and "
                                    "--dae-stop-above-best > 0")

    def dae_input_width(self, n_joints: int) -> int:
        return n_joints * (6 if self.dae_velocities else 3)

    def resolved_bottleneck(self, n_joints: int) -> int:
        """The bottleneck for this skeleton; one as wide as the DAE input compresses nothing: an error."""
        width = self.dae_input_width(n_joints)
        bottleneck = self.bottleneck if self.bottleneck is not None else default_bottleneck(width)
        if bottleneck >= width:
            raise GestureRobotError(
                f"--bottleneck {bottleneck} is not narrower than the DAE input ({n_joints} joints x "
                f"{'6 (positions + velocities)' if self.dae_velocities else '3 (positions)'} = {width}); a "
                f"bottleneck that wide learns nothing about motion; give --bottleneck below {width} "
                f"(the paper keeps 325 of 384: {default_bottleneck(width)} here)")
        return bottleneck


@dataclass
class TrainResult:
    """What a run produced: the model file (None after `--stage dae`), plot, stage histories."""

    model_path: Path | None
    loss_plot: Path | None
    histories: dict[str, list[EpochRecord]]
    dataset: PreparedDataset


# ------------------------------------------------------------------------------------- data
@dataclass
class PreparedDataset:
    """Aligned takes of each split part at the recipe's rate, and what was left out.

    `augmented` holds the white-noise copies of the training takes (same motion, noisier speech).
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


def prepare_dataset(source: str | Path, recipe: "FeatureRecipe",
                    split: Sequence[float] = (0.9, 0.05, 0.05), seed: int = 0, progress: bool = True,
                    parts: Sequence[str] = ("train", "validation", "test"),
                    include_end_sites: bool = False) -> PreparedDataset:
    """Find the pairs, split them by file and load the parts asked for (others stay empty).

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
        result = load_takes(getattr(chosen, part), recipe, fps=float(recipe.fps), progress=progress,
                            include_end_sites=include_end_sites)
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


def noisy_copies(takes: Sequence[Take], pairs: Sequence["Pair"], recipe: "FeatureRecipe", seed: int,
                 progress: bool = True) -> list[Take]:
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
        n_frames = min(len(features), take.n_frames)
        copies.append(replace(take, name=f"{take.name}+noise", features=features[:n_frames].astype(np.float32),
                              positions=take.positions[:n_frames]))
    return copies


def dae_values(takes: Sequence[Take], with_velocities: bool) -> np.ndarray:
    """All frames of all takes as the DAE's values (N, J * 3) or (N, J * 6) float32.

    With velocities: positions and their derivative (units per second) interleaved per joint,
    the authors' layout (`pose_layout.interleave_velocities`).
    """
    if not with_velocities:
        return np.concatenate([t.positions.reshape(t.n_frames, -1) for t in takes]).astype(np.float32)
    return np.concatenate([interleave_velocities(t.positions, motion_velocities(t.positions, t.fps))
                           for t in takes]).astype(np.float32)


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


class ChunkSource:
    """Runs of `chunk_frames` consecutive frames of one take, with their context and targets.

    The one input path of SpeechE and the baseline. An item is a chunk: the padded feature
    frames its windows need (chunk + past + future frames) and the chunk's targets; SpeechE's
    per-frame layers then run once per frame instead of once per window that contains it
    (`ChunkedSpeechEncoder`). `chunk_frames=1` gives the paper's independent windows. Each take
    is tiled by chunks from its start; the last chunk is aligned to the take's end (it may
    overlap the one before), so every frame is a target at least once per epoch. Chunks are
    shortened to the shortest take.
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


# ------------------------------------------------------------------------------------- networks and losses
class DenoisingNetwork(nn.Sequential):
    """MotionE then MotionD (the autoencoder's own layers) with dropout on every layer's input.

    The authors' DAE.py applies `tf.nn.dropout(keep_prob)` before each layer's matmul, in the
    encoder and the decoder. State-dict keys are those of `Sequential(motion_e, motion_d)`.
    """

    def __init__(self, autoencoder: MotionAutoencoder, keep_probability: float):
        super().__init__(autoencoder.motion_e, autoencoder.motion_d)
        self.drop_probability = 1.0 - float(keep_probability)

    def forward(self, values: torch.Tensor) -> torch.Tensor:
        for stack in self:
            for layer in stack:
                if isinstance(layer, nn.Linear):
                    values = nn.functional.dropout(values, self.drop_probability, self.training)
                values = layer(values)
        return values


def dae_noise_std(normalised_values: torch.Tensor, fraction: float) -> float:
    """`fraction` x one global std of all normalised training values, + 1e-15 (utils.py `add_noise`;
    learn_dataset_encoding.py takes `np.std(train_data, axis=(0, 1))` of the (frames, D) array)."""
    return fraction * float(normalised_values.double().std(unbiased=False)) + 1e-15


def dae_loss(noise_std: float, max_val: torch.Tensor, weight_decay: float) -> LossFunction:
    """The authors' DAE loss: mean((error * (max_val + 1e-15))^2) + weight_decay * sum(W^2) / 2.

    The error is measured back in skeleton units (utils.py `loss_reconstruction`), so a joint
    with a wide range weighs more than one that barely moves; the L2 term is TF's
    `l2_loss` of every weight matrix (DAE.py). Training input: clean + N(0, noise_std).
    """
    scale = max_val + 1e-15

    def loss(network: nn.Module, batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
        (clean,) = batch
        noisy = clean + torch.randn_like(clean) * noise_std if training else clean
        reconstruction = torch.mean(((network(noisy) - clean) * scale.to(clean.device)) ** 2)
        if not weight_decay:
            return reconstruction
        matrices = [m.weight for m in network.modules() if isinstance(m, nn.Linear)]
        return reconstruction + weight_decay * sum((w ** 2).sum() for w in matrices) / 2
    return loss


def _regression_loss(network: nn.Module, batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
    windows, targets = batch
    return nn.functional.mse_loss(network(windows), targets)


# ------------------------------------------------------------------------------------- stages
def _stage_settings(options: TrainOptions, stage: str) -> StageSettings:
    if stage == "dae":
        return StageSettings("dae", epochs=options.dae_epochs, batch_size=options.dae_batch,
                             learning_rate=options.dae_learning_rate, patience=None,
                             stop_above_best=options.dae_stop_above_best, seed=options.seed, eval_batch_size=4096)
    # An item is `chunk_frames` frames; the batch stays about `speech_batch` frames.
    items = max(1, options.speech_batch // options.chunk_frames)
    return StageSettings(stage, epochs=options.speech_epochs, batch_size=items,
                         learning_rate=options.learning_rate, patience=options.patience, seed=options.seed)


def _speech_sources(options: TrainOptions, data: PreparedDataset, train_targets: torch.Tensor,
                    val_targets: torch.Tensor, pad_frame: np.ndarray) -> tuple[ChunkSource, ChunkSource]:
    def source(takes: Sequence[Take], targets: torch.Tensor) -> ChunkSource:
        return ChunkSource([t.features for t in takes], targets, options.past_frames, options.future_frames,
                           pad_frame, options.chunk_frames)
    return source(data.training_takes, train_targets), source(data.validation, val_targets)


def fit_normalisation(options: TrainOptions, data: PreparedDataset) -> PoseNormalisation:
    """The DAE's statistics over the training takes (their noisy copies share the motion)."""
    return PoseNormalisation.fit([dae_values(data.train, bool(options.dae_velocities))])


def build_autoencoder(options: TrainOptions, normalisation: PoseNormalisation, n_joints: int) -> MotionAutoencoder:
    torch.manual_seed(options.seed)
    config = MotionAutoencoderConfig(n_pose_values=3 * n_joints,
                                     representation_size=options.resolved_bottleneck(n_joints),
                                     hidden_width=options.dae_hidden, with_velocities=bool(options.dae_velocities))
    autoencoder = MotionAutoencoder(config, normalisation)
    initialise_dae(autoencoder)
    return autoencoder


def initialise_dae(autoencoder: MotionAutoencoder) -> None:
    """The authors' DAE initialisation (DAE.py `_create_variables`): every matrix uniform in
    +-2 sqrt(6 / (inputs + outputs)) (twice Glorot's range), every bias 0."""
    with torch.no_grad():
        for layer in autoencoder.modules():
            if isinstance(layer, nn.Linear):
                limit = 2.0 * (6.0 / (layer.in_features + layer.out_features)) ** 0.5
                layer.weight.uniform_(-limit, limit)
                layer.bias.zero_()


def build_speech_encoder(options: TrainOptions, n_features: int, output_size: int) -> SpeechEncoder:
    torch.manual_seed(options.seed + 1)
    encoder = SpeechEncoder(SpeechEncoderConfig(n_features=n_features, frame_widths=tuple(options.frame_widths or ()),
                                                gru_units=int(options.gru_units or 0), output_size=output_size,
                                                dropout=options.dropout))
    initialise_speech_encoder(encoder)
    return encoder


def initialise_speech_encoder(encoder: SpeechEncoder) -> None:
    """Keras 2.2.4's defaults, which the authors' train.py trained with: Dense and GRU input
    kernels glorot_uniform, the GRU's recurrent kernel orthogonal, biases zeros (batch norm:
    gamma 1, beta 0, as torch's). The limit sqrt(6 / (in + out)) of a GRU kernel spans its three gates."""
    with torch.no_grad():
        for name, parameter in encoder.named_parameters():
            if "batch_norm" in name:
                continue
            if parameter.ndim == 1:
                parameter.zero_()
            elif name.endswith("recurrent_kernel") or name.split(".")[-1].startswith("weight_hh"):
                nn.init.orthogonal_(parameter)
            else:
                nn.init.xavier_uniform_(parameter)


def _dae_options(options: TrainOptions, autoencoder: MotionAutoencoder, extra: dict[str, Any]) -> dict[str, Any]:
    """Settings a saved DAE state is only valid for (checked on --resume and by --stage speech)."""
    return {**extra, "bottleneck": autoencoder.config.representation_size, "dae_hidden": options.dae_hidden,
            "dae_velocities": autoencoder.config.with_velocities, "noise_fraction": options.noise_fraction,
            "dae_keep_probability": options.dae_keep_probability, "dae_weight_decay": options.dae_weight_decay}


def train_dae(options: TrainOptions, data: PreparedDataset, autoencoder: MotionAutoencoder,
              context: DistributedContext, extra: dict[str, Any]) -> TrainingState:
    """Fit MotionE + MotionD to denoise normalised training frames; best weights end up loaded."""
    norm = autoencoder.normalisation
    velocities = autoencoder.config.with_velocities
    with torch.no_grad():
        train_values = norm.normalise(torch.from_numpy(dae_values(data.train, velocities)))
        val_values = norm.normalise(torch.from_numpy(dae_values(data.validation, velocities)))
    noise_std = dae_noise_std(train_values, options.noise_fraction)
    network = DenoisingNetwork(autoencoder, options.dae_keep_probability)
    return fit(network, dae_loss(noise_std, norm.max_val, options.dae_weight_decay), TensorSource(train_values),
               TensorSource(val_values), _stage_settings(options, "dae"), context,
               state_path_for(options.output, "dae"), resume=options.resume,
               extra_options=_dae_options(options, autoencoder, extra), progress=options.progress)


def _encoded(autoencoder: MotionAutoencoder, takes: Sequence[Take]) -> torch.Tensor:
    with torch.no_grad():
        values = torch.from_numpy(dae_values(takes, autoencoder.config.with_velocities))
        return autoencoder.encode(values).float()


def train_speech(options: TrainOptions, data: PreparedDataset, autoencoder: MotionAutoencoder,
                 encoder: SpeechEncoder, pad_frame: np.ndarray, context: DistributedContext,
                 extra: dict[str, Any]) -> TrainingState:
    """Fit SpeechE to the frozen MotionE's representation of each frame's pose."""
    autoencoder.eval()
    train, val = _speech_sources(options, data, _encoded(autoencoder, data.training_takes),
                                 _encoded(autoencoder, data.validation), pad_frame)
    network = ChunkedSpeechEncoder(encoder, options.past_frames + 1 + options.future_frames)
    return fit(network, _regression_loss, train, val, _stage_settings(options, "speech"),
               context, state_path_for(options.output, "speech"), resume=options.resume,
               extra_options={**extra, "dae_fingerprint": _weights_fingerprint(autoencoder)}, progress=options.progress)


def train_baseline(options: TrainOptions, data: PreparedDataset, encoder: SpeechEncoder,
                   pad_frame: np.ndarray, context: DistributedContext, extra: dict[str, Any]) -> TrainingState:
    """Fit the speech encoder straight to the raw pose + velocity (J * 6 values, skeleton units)."""
    train, val = _speech_sources(options, data, torch.from_numpy(raw_motion(data.training_takes)),
                                 torch.from_numpy(raw_motion(data.validation)), pad_frame)
    network = ChunkedSpeechEncoder(encoder, options.past_frames + 1 + options.future_frames)
    return fit(network, _regression_loss, train, val, _stage_settings(options, "baseline"), context,
               state_path_for(options.output, "baseline"), resume=options.resume,
               extra_options={**extra, "target": "raw"}, progress=options.progress)


def _weights_fingerprint(module: nn.Module) -> str:
    """A short digest of a module's weights: SpeechE's state is only valid for one MotionE."""
    digest = hashlib.sha256()
    for name, tensor in sorted(module.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()[:16]


def _restore_finished_dae(options: TrainOptions, autoencoder: MotionAutoencoder) -> TrainingState:
    path = state_path_for(options.output, "dae")
    if not path.exists():
        raise GestureRobotError(f"--stage speech needs a trained DAE, but {path} does not exist; run "
                                f"`gesture-robot train ... --stage dae -o {options.output}` first (or --stage all)")
    state = load_state(path)
    if not state.finished or not state.best_state:
        raise CheckpointError(f"{path}: the DAE stage did not finish; continue it with --stage dae --resume")
    network = DenoisingNetwork(autoencoder, options.dae_keep_probability)
    try:
        network.load_state_dict(state.best_state)
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: the saved DAE does not fit these settings ({exc}); use the same "
                              "--preset, --bottleneck, --dae-velocities / --dae-positions, --end-sites and "
                              "dataset, or train the DAE again") from None
    return state


# ------------------------------------------------------------------------------------- whole run
def _base_extra(options: TrainOptions, data: PreparedDataset) -> dict[str, Any]:
    return {"dataset": data.fingerprint(), "recipe": options.recipe, "past_frames": options.past_frames,
            "future_frames": options.future_frames, "frame_widths": list(options.frame_widths or ()),
            "gru_units": options.gru_units, "dropout": options.dropout, "chunk_frames": options.chunk_frames,
            "augment": options.augment, "pad": "room_noise", "end_sites": options.end_sites}


def _skeleton(options: TrainOptions, data: PreparedDataset) -> Skeleton:
    name = options.skeleton_name or f"{data.source.name}{len(data.joint_names)}"
    return Skeleton(name=name, joint_names=data.joint_names, units=options.units, up_axis=options.up_axis,
                    facing=options.facing)


def _provenance(options: TrainOptions, data: PreparedDataset, histories: dict[str, list[EpochRecord]],
                states: dict[str, TrainingState]) -> dict[str, Any]:
    from gesture_robot import __version__

    return {
        "made_by": f"gesture-robot {__version__} train", "dataset": str(data.source),
        "dataset_fingerprint": data.fingerprint(), "split": data.split.to_dict(),
        "train_frames": sum(t.n_frames for t in data.train), "seed": options.seed,
        "stages": {name: {"epochs": s.epochs_done, "best_epoch": s.best_epoch,
                          "best_val_loss": s.best_val_loss} for name, s in states.items()},
        "options": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(options).items()
                    if k not in ("extra_provenance", "progress", "resume", "device")},
        "trained_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **options.extra_provenance,
    }


def loss_plot_path(model_path: Path) -> Path:
    return model_path.with_name(f"{model_path.stem}.losses.png")


def train(options: TrainOptions, data: PreparedDataset | None = None) -> TrainResult:
    """Run the stages `options.stage` asks for and write the model (see module docstring)."""
    from gesture_robot.audio import RECIPES

    options = options.with_preset()
    options.check()
    if options.threads > 0:
        torch.set_num_threads(options.threads)
    if options.recipe not in RECIPES:
        raise GestureRobotError(f"--recipe {options.recipe!r} is not known; choose one of {', '.join(RECIPES)}")
    recipe = RECIPES[options.recipe]
    _check_saved_states(options)
    context = setup_distributed(options.device)
    try:
        if data is None:
            data = prepare_dataset(options.dataset, recipe, options.split, seed=options.seed,
                                   progress=options.progress and context.is_main, parts=("train", "validation"),
                                   include_end_sites=options.end_sites)
        if options.augment and options.stage != "dae" and not data.augmented:
            data.augmented = noisy_copies(data.train, data.split.train, recipe, options.seed,
                                          progress=options.progress and context.is_main)
        return _run_stages(options, data, recipe, context)
    finally:
        shutdown_distributed(context)


def _check_saved_states(options: TrainOptions) -> None:
    """Refuse a corrupt state or a missing DAE before the (slow) dataset is loaded."""
    stages = {"all": ("dae", "speech"), "dae": ("dae",), "speech": ("speech",), "baseline": ("baseline",)}
    if options.resume:
        for stage in stages[options.stage]:
            path = state_path_for(options.output, stage)
            if path.exists():
                load_state(path)
    if options.stage == "speech":
        dae_path = state_path_for(options.output, "dae")
        if not dae_path.exists():
            raise GestureRobotError(f"--stage speech needs a trained DAE, but {dae_path} does not exist; run "
                                    f"`gesture-robot train ... --stage dae -o {options.output}` first (or --stage all)")
        if not load_state(dae_path).finished:
            raise CheckpointError(f"{dae_path}: the DAE stage did not finish; continue it with --stage dae --resume")


def _run_stages(options: TrainOptions, data: PreparedDataset, recipe: Any, context: DistributedContext) -> TrainResult:
    log.info("training on %d + %d takes (%d + %d frames) of %s, %d joints, on %s x %d",
             len(data.train), len(data.validation), sum(t.n_frames for t in data.train),
             sum(t.n_frames for t in data.validation), data.source, len(data.joint_names), context.device,
             context.world_size)
    options.output.parent.mkdir(parents=True, exist_ok=True)
    extra = _base_extra(options, data)
    pad_frame = room_noise_pad_frame(recipe)
    states: dict[str, TrainingState] = {}
    model: GestureModel | None = None
    n_pose = 3 * len(data.joint_names)
    if options.stage == "baseline":
        encoder = build_speech_encoder(options, int(recipe.n_features), 2 * n_pose)
        states["baseline"] = train_baseline(options, data, encoder, pad_frame, context, extra)
        model = GestureModel(encoder.cpu(), recipe=recipe, skeleton=_skeleton(options, data),
                             past_frames=options.past_frames, future_frames=options.future_frames,
                             pad_frame=pad_frame, normalisation=PoseNormalisation.identity(n_pose), fps=data.fps)
    else:
        autoencoder = build_autoencoder(options, fit_normalisation(options, data), len(data.joint_names))
        if options.stage in ("all", "dae"):
            states["dae"] = train_dae(options, data, autoencoder, context, extra)
        else:
            states["dae"] = _restore_finished_dae(options, autoencoder)
        autoencoder.cpu()
        if options.stage in ("all", "speech"):
            encoder = build_speech_encoder(options, int(recipe.n_features),
                                           autoencoder.config.representation_size)
            states["speech"] = train_speech(options, data, autoencoder, encoder, pad_frame, context, extra)
            model = GestureModel(encoder.cpu(), recipe=recipe, skeleton=_skeleton(options, data),
                                 past_frames=options.past_frames, future_frames=options.future_frames,
                                 pad_frame=pad_frame, motion_autoencoder=autoencoder, fps=data.fps)
    histories = {name: state.history for name, state in states.items()}
    plot = loss_plot_path(options.output)
    if context.is_main:
        if model is not None:
            model.provenance = _provenance(options, data, histories, states)
            if model.kind == "baseline":     # raw targets: no normalisation holds the mean pose
                model.provenance["mean_pose"] = np.concatenate([t.positions for t in data.train]).mean(axis=0).tolist()
            model.save(options.output)
            log.info("saved %s model %s", model.kind, options.output)
        save_loss_plot(histories, plot)
    context.barrier()
    return TrainResult(model_path=options.output if model is not None else None, loss_plot=plot,
                       histories=histories, dataset=data)


def save_loss_plot(histories: dict[str, list[EpochRecord]], path: Path) -> Path:
    """Training and validation loss per epoch, one panel per stage, log scale (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stages = [name for name, history in histories.items() if history]
    figure, axes = plt.subplots(1, max(len(stages), 1), figsize=(5.5 * max(len(stages), 1), 4), squeeze=False)
    for axis, name in zip(axes[0], stages):
        history = histories[name]
        epochs = [r.epoch for r in history]
        axis.plot(epochs, [r.train_loss for r in history], "o-", label="training")
        axis.plot(epochs, [r.val_loss for r in history], "s-", label="validation")
        best = min(history, key=lambda r: r.val_loss)
        axis.axvline(best.epoch, color="grey", linestyle=":", label=f"best (epoch {best.epoch})")
        axis.set_yscale("log")
        axis.set_title({"dae": "DAE (MotionE + MotionD)", "speech": "SpeechE",
                        "baseline": "baseline"}.get(name, name))
        axis.set_xlabel("epoch")
        axis.set_ylabel("MSE (DAE, baseline: skeleton units²)" if name != "speech" else "MSE (representation)")
        axis.grid(True, alpha=0.3)
        axis.legend()
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path
