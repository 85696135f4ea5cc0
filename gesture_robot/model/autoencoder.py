"""MotionE / MotionD: the denoising motion autoencoder of Kucherenko et al. (IVA 2019), Section 2.3.

A motion frame (joint positions, optionally with their velocities) is normalised with the
statistics of the training data (`PoseNormalisation`, the one normaliser of the project),
encoded by MotionE to a low-dimensional representation and decoded back by MotionD. All layers
are tanh (the normalised values lie in about [-1, 1]). The published model and the authors'
default configuration (`motion_repr_learning/ae/config.yaml`: one hidden layer of
`layer1_width` units, which *is* the bottleneck) have one tanh layer each way; `hidden_width`
adds one hidden layer each side of the bottleneck.

Inputs: `with_velocities=False` reads J * 3 positions (the published Trinity model, 138
values); `with_velocities=True` reads the paper's 6 values per joint (Sec. 3.2: 64 joints ->
384), in the authors' per-joint layout (`pose_layout.py`). `decode` always returns positions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np
import torch
from torch import nn

from gesture_robot.model.json_record import JsonRecord
from gesture_robot.model.pose_layout import position_columns

#: Added to max_val before scaling, as the authors' decoder does (`max_val + 1e-15`).
SCALE_EPSILON = 1e-15
#: The paper's bottleneck for its input (Sec. 4.1: 325 of 384 values); `default_bottleneck` keeps the ratio.
PAPER_BOTTLENECK = 325
PAPER_INPUT_WIDTH = 384


def default_bottleneck(input_width: int) -> int:
    """The paper's compression (325 of 384) applied to `input_width`: 325 for the paper's 384
    inputs, 117 for Trinity's 138 positions (the published Trinity model has 112)."""
    return max(1, round(input_width * PAPER_BOTTLENECK / PAPER_INPUT_WIDTH))


@dataclass(frozen=True)
class MotionAutoencoderConfig(JsonRecord):
    """`n_pose_values` = J * 3; `representation_size` = bottleneck width (112 published);
    `hidden_width` = None for a single tanh layer each way, else the width of the one hidden
    layer; `with_velocities`: MotionE reads (and MotionD rebuilds) positions + velocities."""

    n_pose_values: int = 138
    representation_size: int = 112
    hidden_width: int | None = None
    with_velocities: bool = False

    @property
    def n_values(self) -> int:
        """Width of the autoencoder's input and output: J * 3, or J * 6 with velocities."""
        return self.n_pose_values * (2 if self.with_velocities else 1)

    def to_dict(self) -> dict[str, Any]:
        """The config as checkpoint metadata; `with_velocities` only when set, so a positions-only
        model's metadata is what it was before the field existed (older readers still load it)."""
        values = super().to_dict()
        if not self.with_velocities:
            del values["with_velocities"]
        return values


class PoseNormalisation(nn.Module):
    """value <-> normalised value: (value - mean) / (max_val + 1e-15) and back; shapes (..., n).

    `fit` computes the statistics as the authors' `prepare_motion_data` (ae/utils/utils.py)
    does: `mean` over all training frames, `max_val = max |Y_train|` per dimension *uncentred*
    (the published `max_val.npy` confirms it: Spine3 y has mean 39.2 cm and max_val 40.2 cm, so
    its ~1 cm of sway stays a small part of [-1, 1] instead of being stretched like a wrist).
    Values with max_val 0 (a joint pinned at the origin) normalise to 0.
    """

    def __init__(self, mean: np.ndarray | torch.Tensor, max_val: np.ndarray | torch.Tensor):
        super().__init__()
        mean_t = torch.as_tensor(np.asarray(mean, dtype=np.float32))
        max_t = torch.as_tensor(np.asarray(max_val, dtype=np.float32))
        if mean_t.ndim != 1 or mean_t.shape != max_t.shape:
            raise ValueError(
                f"mean and max_val must be equal-length vectors, got {tuple(mean_t.shape)} and {tuple(max_t.shape)}"
            )
        if not (torch.isfinite(mean_t).all() and torch.isfinite(max_t).all()) or (max_t < 0).any():
            raise ValueError("mean and max_val must be finite and max_val non-negative")
        self.register_buffer("mean", mean_t)
        self.register_buffer("max_val", max_t)

    @classmethod
    def fit(cls, sequences: Iterable[np.ndarray]) -> "PoseNormalisation":
        """Statistics over all frames of all sequences, each (T, n) (frames weigh equally)."""
        arrays = [np.asarray(s, dtype=np.float64) for s in sequences]
        if not arrays or any(a.ndim != 2 for a in arrays) or len({a.shape[1] for a in arrays}) != 1:
            raise ValueError(f"need one or more (frames, n) sequences with the same n, got {[a.shape for a in arrays]}")
        n_frames = sum(a.shape[0] for a in arrays)
        if n_frames == 0:
            raise ValueError("cannot fit pose statistics to no frames")
        mean = sum(a.sum(axis=0) for a in arrays) / n_frames
        max_val = np.max([np.abs(a).max(axis=0) for a in arrays if len(a)], axis=0)
        return cls(mean, max_val)

    @classmethod
    def identity(cls, n_values: int) -> "PoseNormalisation":
        """mean 0, max_val 1: values pass unchanged (the baseline regresses raw Y, see train.py)."""
        return cls(np.zeros(n_values), np.ones(n_values))

    @property
    def n_values(self) -> int:
        return int(self.mean.shape[0])

    def normalise(self, values: torch.Tensor) -> torch.Tensor:
        scaled = (values - self.mean) / (self.max_val + SCALE_EPSILON)
        return torch.where(self.max_val > 0, scaled, torch.zeros_like(scaled))

    def denormalise(self, normalised: torch.Tensor) -> torch.Tensor:
        return normalised * (self.max_val + SCALE_EPSILON) + self.mean


def _tanh_stack(widths: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for inputs, outputs in zip(widths[:-1], widths[1:]):
        layers += [nn.Linear(inputs, outputs), nn.Tanh()]
    return nn.Sequential(*layers)


class MotionAutoencoder(nn.Module):
    """MotionE (`motion_e`: normalised values -> representation) and MotionD (`motion_d`: back).

    `encode(values)` / `decode(z)` work in skeleton units (normalisation included; `decode`
    returns positions only); `motion_e` / `motion_d` work in normalised space, which is what
    training with noise needs. Shapes: values (..., config.n_values), representation
    (..., representation_size), decoded positions (..., n_pose_values).
    """

    def __init__(self, config: MotionAutoencoderConfig, normalisation: PoseNormalisation):
        super().__init__()
        if normalisation.n_values != config.n_values:
            raise ValueError(f"normalisation has {normalisation.n_values} values, config says {config.n_values}")
        self.config = config
        self.normalisation = normalisation
        hidden = [config.hidden_width] if config.hidden_width else []
        self.motion_e = _tanh_stack([config.n_values, *hidden, config.representation_size])
        self.motion_d = _tanh_stack([config.representation_size, *hidden, config.n_values])
        columns = position_columns(config.n_pose_values // 3, config.with_velocities)
        self.register_buffer("_positions", torch.from_numpy(columns), persistent=False)

    def encode(self, values: torch.Tensor) -> torch.Tensor:
        return self.motion_e(self.normalisation.normalise(values))

    def decode_values(self, representation: torch.Tensor) -> torch.Tensor:
        """Representation -> all n_values (positions and, if trained with them, velocities)."""
        return self.normalisation.denormalise(self.motion_d(representation))

    def decode(self, representation: torch.Tensor) -> torch.Tensor:
        """Representation -> positions (..., J * 3) in skeleton units."""
        values = self.decode_values(representation)
        return values if not self.config.with_velocities else values[..., self._positions]

    def forward(self, values: torch.Tensor) -> torch.Tensor:
        """Reconstruction of `values`, in skeleton units."""
        return self.decode_values(self.encode(values))
