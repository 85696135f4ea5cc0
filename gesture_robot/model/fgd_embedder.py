"""The motion embedding that Fréchet Gesture Distance is measured in, trained on a dataset's motion.

FGD (Yoon et al. 2020, "Speech Gesture Generation from the Trimodal Context", and the GENEA
challenges since) compares generated and real motion in the feature space of an autoencoder
trained on real motion: the closer the two feature distributions (`field_metrics.frechet_distance`),
the more the generated motion looks like the dataset's. The number is only comparable between
models measured with the same embedder on the same dataset, so `gesture-robot train DATASET
--stage fgd-embedder -o FILE` trains one on the dataset's own training split (its motion only,
no audio) and saves it beside the models; `gesture-robot evaluate DATASET --fgd-embedder FILE`
uses it for every row.

The network follows the shape PantoMatrix's evaluation embedder gives its input (EMAGE,
`emage_evaltools`: windows of 32 frames, a 1-D convolutional encoder that halves time at each
layer, its latent taken per remaining time step as one feature row). Here: poses (J x 3
coordinates, each normalised by the training motion's mean and std) in 32-frame windows, three
convolutions (kernel 4, stride 2) of `hidden` channels to a `latent`-wide code at 4 time steps,
mirrored by transposed convolutions, trained to reconstruct (mean squared error, Adam, early
stopping on the validation split, `train_loop.fit`). Features are computed in numpy, so
evaluating needs no torch.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gesture_robot.errors import CheckpointError, GestureRobotError
from gesture_robot.model.checkpoint import read_checkpoint, write_checkpoint
from gesture_robot.model.train_options import TrainOptions
from gesture_robot.option_fields import shared_with

if TYPE_CHECKING:
    from gesture_robot.motion import Pair

KIND = "fgd-embedder"
STAGE = "fgd-embedder"
#: Frames per window (PantoMatrix's evaluation embedder: 32) and the hop between windows.
WINDOW_FRAMES = 32
TRAIN_HOP_FRAMES = 8
FEATURE_HOP_FRAMES = 16
KERNEL, STRIDE, PADDING = 4, 2, 1
LEAK = 0.2
#: Coordinates that barely move in the training motion are scaled by at least this share of the
#: largest std, so a joint fixed to the root does not blow up the normalised input.
MIN_STD_SHARE = 1e-3


@dataclass
class FgdEmbedderOptions:
    """What `train --stage fgd-embedder` takes."""

    dataset: Path
    output: Path
    fps: float = 20.0
    hidden: int = 64
    latent: int = 32
    epochs: int = 40
    batch_size: int = 64
    learning_rate: float = 1e-3
    patience: int = 6
    split: tuple[float, float, float] = shared_with(TrainOptions, "split")
    seed: int = shared_with(TrainOptions, "seed")
    threads: int = shared_with(TrainOptions, "threads")
    device: str = shared_with(TrainOptions, "device")
    progress: bool = shared_with(TrainOptions, "progress")


@dataclass
class FgdEmbedder:
    """A trained embedder: normalisation, encoder weights (numpy) and what it was trained on."""

    joint_names: tuple[str, ...]
    fps: float
    mean: np.ndarray  # (J * 3,)
    std: np.ndarray  # (J * 3,)
    encoder: list[tuple[np.ndarray, np.ndarray]]  # per layer: weight (out, in, k), bias (out,)
    provenance: dict[str, Any] = field(default_factory=dict)

    def features(self, positions: np.ndarray) -> np.ndarray:
        """(rows, latent) feature rows of `positions` (T, J, 3) at `self.fps`: one per latent time
        step of every 32-frame window (hop 16); none for a sequence shorter than a window."""
        windows = _windows(positions, self.mean, self.std, FEATURE_HOP_FRAMES)
        if not len(windows):
            return np.zeros((0, self.encoder[-1][0].shape[0]))
        codes = _encode(windows, self.encoder)  # (N, latent, steps)
        return codes.transpose(0, 2, 1).reshape(-1, codes.shape[1])

    def check_skeleton(self, joint_names: tuple[str, ...], where: str) -> None:
        if tuple(joint_names) != self.joint_names:
            raise GestureRobotError(
                f"{where}: the FGD embedder was trained on a skeleton of {len(self.joint_names)} "
                f"joints ({', '.join(self.joint_names[:3])}, ...), not this one of "
                f"{len(joint_names)}; train one on this dataset (train --stage fgd-embedder)"
            )

    def save(self, path: str | Path) -> Path:
        arrays = {"mean": self.mean.astype(np.float32), "std": self.std.astype(np.float32)}
        for index, (weight, bias) in enumerate(self.encoder):
            arrays[f"encoder.{index}.weight"] = weight.astype(np.float32)
            arrays[f"encoder.{index}.bias"] = bias.astype(np.float32)
        metadata = {
            "kind": KIND,
            "fps": float(self.fps),
            "past_frames": 0,
            "future_frames": 0,
            "joint_names": list(self.joint_names),
            "window_frames": WINDOW_FRAMES,
            "layers": len(self.encoder),
            "provenance": self.provenance,
        }
        return write_checkpoint(path, metadata, arrays)

    @classmethod
    def load(cls, path: str | Path) -> "FgdEmbedder":
        metadata, arrays = read_checkpoint(path)
        if metadata.get("kind") != KIND:
            raise CheckpointError(
                f"{path}: not an FGD embedder (kind {metadata.get('kind')!r}); give a file written "
                "by `gesture-robot train DATASET --stage fgd-embedder -o FILE`"
            )
        layers = metadata.get("layers")
        if not isinstance(layers, int) or not all(f"encoder.{i}.weight" in arrays for i in range(layers)):
            raise CheckpointError(f"{path}: the FGD embedder's encoder layers are incomplete; train it again")
        encoder = [
            (arrays[f"encoder.{i}.weight"].astype(np.float64), arrays[f"encoder.{i}.bias"].astype(np.float64))
            for i in range(layers)
        ]
        return cls(
            joint_names=tuple(metadata["joint_names"]),
            fps=float(metadata["fps"]),
            mean=arrays["mean"].astype(np.float64),
            std=arrays["std"].astype(np.float64),
            encoder=encoder,
            provenance=dict(metadata.get("provenance", {})),
        )


def _windows(positions: np.ndarray, mean: np.ndarray, std: np.ndarray, hop: int) -> np.ndarray:
    """(N, J*3, 32) normalised windows of `positions` (T, J, 3), starting every `hop` frames."""
    flat = (np.asarray(positions, dtype=np.float64).reshape(len(positions), -1) - mean) / std
    starts = range(0, len(flat) - WINDOW_FRAMES + 1, hop)
    return (
        np.stack([flat[s : s + WINDOW_FRAMES].T for s in starts])
        if len(flat) >= WINDOW_FRAMES
        else np.zeros((0, flat.shape[1], WINDOW_FRAMES))
    )


def _conv1d(x: np.ndarray, weight: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """torch.nn.Conv1d(kernel 4, stride 2, padding 1) in numpy: x (N, in, W) -> (N, out, W / 2)."""
    padded = np.pad(x, ((0, 0), (0, 0), (PADDING, PADDING)))
    steps = (padded.shape[2] - KERNEL) // STRIDE + 1
    taps = np.stack([padded[:, :, k : k + STRIDE * steps : STRIDE] for k in range(KERNEL)], axis=-1)  # (N,in,steps,k)
    return np.einsum("nisk,oik->nos", taps, weight) + bias[None, :, None]


def _encode(windows: np.ndarray, encoder: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    x = windows
    for index, (weight, bias) in enumerate(encoder):
        x = _conv1d(x, weight, bias)
        if index < len(encoder) - 1:
            x = np.where(x > 0, x, LEAK * x)
    return x


def _network(channels: int, hidden: int, latent: int) -> Any:
    import torch
    from torch import nn

    def down(i: int, o: int) -> nn.Conv1d:
        return nn.Conv1d(i, o, KERNEL, STRIDE, PADDING)

    def up(i: int, o: int) -> nn.ConvTranspose1d:
        return nn.ConvTranspose1d(i, o, KERNEL, STRIDE, PADDING)

    class MotionAutoencoder(nn.Module):
        """Encoder (3 strided convolutions) and its mirror; `encoder` is what FGD keeps."""

        def __init__(self) -> None:
            super().__init__()
            self.encoder = nn.Sequential(
                down(channels, hidden),
                nn.LeakyReLU(LEAK),
                down(hidden, hidden),
                nn.LeakyReLU(LEAK),
                down(hidden, latent),
            )
            self.decoder = nn.Sequential(
                up(latent, hidden), nn.LeakyReLU(LEAK), up(hidden, hidden), nn.LeakyReLU(LEAK), up(hidden, channels)
            )

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return self.decoder(self.encoder(x))

    return MotionAutoencoder()


def _motion_of(pairs: list[Pair], fps: float) -> tuple[list[np.ndarray], tuple[str, ...]]:
    from gesture_robot.motion.dataset import load_motion

    motions, names = [], None
    for pair in pairs:
        positions, joint_names, _ = load_motion(pair.bvh_path, fps=fps)
        if names is not None and joint_names != names:
            raise GestureRobotError(
                f"{pair.bvh_path}: a skeleton other than the dataset's first file's; a dataset needs one skeleton"
            )
        names = joint_names
        motions.append(positions)
    return motions, names or ()


def train_fgd_embedder(options: FgdEmbedderOptions) -> FgdEmbedder:
    """Train the embedder on the dataset's training motion and save it to `options.output`."""
    import torch

    from gesture_robot.model.train_loop import TensorSource, fit_stage
    from gesture_robot.motion.dataset import discover_pairs, split_pairs

    pairs = discover_pairs(options.dataset)
    try:
        chosen = split_pairs(pairs, options.split, seed=options.seed)
    except ValueError as exc:
        raise GestureRobotError(f"{options.dataset}: cannot split {len(pairs)} pairs: {exc}") from None
    train_motion, joint_names = _motion_of(list(chosen.train), options.fps)
    validation_motion, _ = _motion_of(list(chosen.validation), options.fps)
    stacked = np.concatenate(train_motion).reshape(-1, len(joint_names) * 3)
    mean, std = stacked.mean(axis=0), stacked.std(axis=0)
    std = np.maximum(std, MIN_STD_SHARE * max(float(std.max()), 1e-12))
    train_windows = np.concatenate([_windows(m, mean, std, TRAIN_HOP_FRAMES) for m in train_motion])
    validation_windows = np.concatenate(
        [_windows(m, mean, std, TRAIN_HOP_FRAMES) for m in validation_motion]
        or [np.zeros((0, stacked.shape[1], WINDOW_FRAMES))]
    )
    if len(train_windows) < 2 or len(validation_windows) < 1:
        raise GestureRobotError(
            f"{options.dataset}: too little motion for the FGD embedder ({len(train_windows)} "
            f"training and {len(validation_windows)} validation windows of {WINDOW_FRAMES} "
            "frames); add takes or change --split"
        )
    if options.threads > 0:
        torch.set_num_threads(options.threads)
    torch.manual_seed(options.seed)
    network = _network(stacked.shape[1], options.hidden, options.latent)

    def loss(model: Any, batch: tuple[Any, ...], training: bool) -> Any:
        (windows,) = batch
        return torch.nn.functional.mse_loss(model(windows), windows)

    sources = (
        TensorSource(torch.from_numpy(train_windows.astype(np.float32))),
        TensorSource(torch.from_numpy(validation_windows.astype(np.float32))),
    )
    extra = {"hidden": options.hidden, "latent": options.latent, "fps": options.fps}
    state = fit_stage(STAGE, options, network, loss, sources, False, extra)
    layers = [module for module in network.cpu().encoder if isinstance(module, torch.nn.Conv1d)]
    embedder = FgdEmbedder(
        joint_names=tuple(joint_names),
        fps=options.fps,
        mean=mean,
        std=std,
        encoder=[(layer.weight.detach().double().numpy(), layer.bias.detach().double().numpy()) for layer in layers],
        provenance={
            "made_by": "gesture-robot train --stage fgd-embedder",
            "dataset": str(options.dataset),
            "train_windows": int(len(train_windows)),
            "validation_windows": int(len(validation_windows)),
            "epochs": state.epochs_done,
            "best_epoch": state.best_epoch,
            "validation_mse": state.best_val_loss,
        },
    )
    embedder.save(options.output)
    return embedder


def fgd(embedder: FgdEmbedder, generated: list[np.ndarray], real: list[np.ndarray]) -> float:
    """FGD between generated and real motion (lists of (T, J, 3) at the embedder's fps)."""
    from gesture_robot.model.field_metrics import frechet_distance

    generated_rows = np.concatenate([embedder.features(p) for p in generated])
    real_rows = np.concatenate([embedder.features(p) for p in real])
    if min(len(generated_rows), len(real_rows)) < 2:
        return float("nan")
    return frechet_distance(generated_rows, real_rows)
