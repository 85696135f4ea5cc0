"""MotionE / MotionD: the denoising motion autoencoder of Kucherenko et al. (IVA 2019), Section 2.3.

Poses (joint positions flattened, J * 3 values) are normalised with the statistics the model
was trained with, encoded by MotionE to a low-dimensional representation and decoded back by
MotionD. All layers are tanh (the normalised pose lies in about [-1, 1]). The published model
has no hidden layer: one tanh layer 138 -> 112 each way; the paper's variant has one hidden
layer each side of the bottleneck (`hidden_width`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

#: Added to max_val before scaling, as the authors' decoder does (`max_val + 1e-15`).
SCALE_EPSILON = 1e-15


@dataclass(frozen=True)
class MotionAutoencoderConfig:
    """`n_pose_values` = J * 3; `representation_size` = bottleneck width (112 published);
    `hidden_width` = None for a single tanh layer each way, else the width of the one hidden layer."""

    n_pose_values: int = 138
    representation_size: int = 112
    hidden_width: int | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "MotionAutoencoderConfig":
        return cls(**values)


class PoseNormalisation(nn.Module):
    """pose <-> normalised pose: (pose - mean) / (max_val + 1e-15) and back; shapes (..., n)."""

    def __init__(self, mean: np.ndarray | torch.Tensor, max_val: np.ndarray | torch.Tensor):
        super().__init__()
        mean_t = torch.as_tensor(np.asarray(mean, dtype=np.float32))
        max_t = torch.as_tensor(np.asarray(max_val, dtype=np.float32))
        if mean_t.ndim != 1 or mean_t.shape != max_t.shape:
            raise ValueError(f"mean and max_val must be equal-length vectors, got {tuple(mean_t.shape)} "
                             f"and {tuple(max_t.shape)}")
        if not (torch.isfinite(mean_t).all() and torch.isfinite(max_t).all()) or (max_t < 0).any():
            raise ValueError("mean and max_val must be finite and max_val non-negative")
        self.register_buffer("mean", mean_t)
        self.register_buffer("max_val", max_t)

    @property
    def n_values(self) -> int:
        return int(self.mean.shape[0])

    def normalise(self, pose: torch.Tensor) -> torch.Tensor:
        """Values with no range (max_val 0, e.g. the Hips at the origin) map to 0."""
        scaled = (pose - self.mean) / (self.max_val + SCALE_EPSILON)
        return torch.where(self.max_val > 0, scaled, torch.zeros_like(scaled))

    def denormalise(self, normalised: torch.Tensor) -> torch.Tensor:
        return normalised * (self.max_val + SCALE_EPSILON) + self.mean


def _tanh_stack(widths: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for inputs, outputs in zip(widths[:-1], widths[1:]):
        layers += [nn.Linear(inputs, outputs), nn.Tanh()]
    return nn.Sequential(*layers)


class MotionAutoencoder(nn.Module):
    """MotionE (`motion_e`: normalised pose -> representation) and MotionD (`motion_d`: back).

    `encode(pose)` / `decode(z)` work in pose units (normalisation included); `motion_e` /
    `motion_d` work in normalised space, which is what training with noise needs.
    Shapes: pose (..., n_pose_values), representation (..., representation_size).
    """

    def __init__(self, config: MotionAutoencoderConfig, normalisation: PoseNormalisation):
        super().__init__()
        if normalisation.n_values != config.n_pose_values:
            raise ValueError(f"normalisation has {normalisation.n_values} values, config says {config.n_pose_values}")
        self.config = config
        self.normalisation = normalisation
        hidden = [config.hidden_width] if config.hidden_width else []
        self.motion_e = _tanh_stack([config.n_pose_values, *hidden, config.representation_size])
        self.motion_d = _tanh_stack([config.representation_size, *hidden, config.n_pose_values])

    def encode(self, pose: torch.Tensor) -> torch.Tensor:
        return self.motion_e(self.normalisation.normalise(pose))

    def decode(self, representation: torch.Tensor) -> torch.Tensor:
        return self.normalisation.denormalise(self.motion_d(representation))

    def forward(self, pose: torch.Tensor) -> torch.Tensor:
        """Reconstruction of `pose`, in pose units."""
        return self.decode(self.encode(pose))
