"""SpeechE, the speech encoder of Kucherenko et al. (IVA 2019), Section 2.4 and Fig. 2.

A context window of speech feature frames (past + current + future, 61 frames in the paper)
goes through fully connected layers applied to every frame (each followed by batch norm, ReLU
and dropout 0.1), then a GRU reads the window and its last state goes through batch norm,
ReLU, dropout and a linear output layer. As the *baseline* the output is the pose itself
(joint positions, optionally + velocities); as *SpeechE* it is the motion representation that
MotionD decodes.

Two GRU flavours:
- "torch": `torch.nn.GRU` (reset gate applied after the recurrent matmul, sigmoid gates);
  fast to train.
- "keras_reset_before": Keras 2.2.4 `GRU(reset_after=False, recurrent_activation="hard_sigmoid")`,
  the cell of the authors' published model; the reset gate multiplies the state *before* the
  recurrent matmul, which `torch.nn.GRU` cannot express.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import torch
from torch import nn

GRU_FLAVOURS = ("torch", "keras_reset_before")


@dataclass(frozen=True)
class SpeechEncoderConfig:
    """Shape of a SpeechEncoder. Defaults are the paper's / the published model's.

    `frame_widths`: width of each per-frame fully connected layer (256, 256 in the paper).
    `output_size`: 112 for SpeechE of the published model (its representation size); for the
    baseline, the number of pose values (J * 3, or 2 * J * 3 with velocities).
    `batchnorm_epsilon` 1e-3 and `batchnorm_momentum` 0.01 are Keras' defaults (Keras momentum
    0.99 = torch momentum 0.01).
    """

    n_features: int = 30
    frame_widths: tuple[int, ...] = (256, 256)
    gru_units: int = 128
    gru_flavour: str = "torch"
    output_size: int = 112
    dropout: float = 0.1
    batchnorm_epsilon: float = 1e-3
    batchnorm_momentum: float = 0.01

    def __post_init__(self) -> None:
        if self.gru_flavour not in GRU_FLAVOURS:
            raise ValueError(f"gru_flavour must be one of {GRU_FLAVOURS}, not {self.gru_flavour!r}")
        if self.n_features < 1 or self.gru_units < 1 or self.output_size < 1 or not self.frame_widths:
            raise ValueError("n_features, gru_units, output_size must be positive and frame_widths non-empty")
        object.__setattr__(self, "frame_widths", tuple(int(w) for w in self.frame_widths))

    def to_dict(self) -> dict[str, Any]:
        as_dict = asdict(self)
        as_dict["frame_widths"] = list(self.frame_widths)
        return as_dict

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "SpeechEncoderConfig":
        return cls(**{**values, "frame_widths": tuple(values["frame_widths"])})


def hard_sigmoid(x: torch.Tensor) -> torch.Tensor:
    """Keras 2.2.4's hard sigmoid, clip(0.2 x + 0.5, 0, 1) (not torch's x / 6 + 0.5)."""
    return torch.clamp(0.2 * x + 0.5, 0.0, 1.0)


class FrameLayer(nn.Module):
    """Dense -> BatchNorm -> ReLU -> Dropout on every frame of (..., frames, inputs) independently."""

    def __init__(self, inputs: int, units: int, config: SpeechEncoderConfig):
        super().__init__()
        self.dense = nn.Linear(inputs, units)
        self.batch_norm = nn.BatchNorm1d(units, eps=config.batchnorm_epsilon, momentum=config.batchnorm_momentum)
        self.dropout = nn.Dropout(config.dropout)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        """(..., inputs) -> (..., units); batch norm statistics pool all frames of all windows."""
        dense = self.dense(frames)
        normed = self.batch_norm(dense.reshape(-1, dense.shape[-1])).reshape(dense.shape)
        return self.dropout(torch.relu(normed))


class KerasGRU(nn.Module):
    """Keras GRU with reset_after=False and hard_sigmoid gates; returns the last state.

    Parameters are kept in Keras layout so an import is a plain copy: `kernel` (inputs, 3 units),
    `recurrent_kernel` (units, 3 units), `bias` (3 units), gates in the order z, r, h.
      z = hs(x Wz + bz + h Uz),  r = hs(x Wr + br + h Ur),  hh = tanh(x Wh + bh + (r * h) Uh),
      h' = z * h + (1 - z) * hh.
    """

    def __init__(self, inputs: int, units: int):
        super().__init__()
        self.units = units
        self.kernel = nn.Parameter(torch.empty(inputs, 3 * units))
        self.recurrent_kernel = nn.Parameter(torch.empty(units, 3 * units))
        self.bias = nn.Parameter(torch.zeros(3 * units))
        nn.init.xavier_uniform_(self.kernel)      # Keras' glorot_uniform default
        nn.init.orthogonal_(self.recurrent_kernel.data[:, :units])
        nn.init.orthogonal_(self.recurrent_kernel.data[:, units:2 * units])
        nn.init.orthogonal_(self.recurrent_kernel.data[:, 2 * units:])

    def project(self, frames: torch.Tensor) -> torch.Tensor:
        """Input part of all three gates, per frame: (..., inputs) -> (..., 3 units)."""
        return frames @ self.kernel + self.bias

    def recur(self, projected: torch.Tensor) -> torch.Tensor:
        """Run the recurrence over projected windows (B, T, 3 units) from a zero state -> (B, units)."""
        units = self.units
        recurrent_zr = self.recurrent_kernel[:, :2 * units]
        recurrent_h = self.recurrent_kernel[:, 2 * units:]
        state = projected.new_zeros(projected.shape[0], units)
        for step in range(projected.shape[1]):
            gates = hard_sigmoid(projected[:, step, :2 * units] + state @ recurrent_zr)
            update, reset = gates[:, :units], gates[:, units:]
            candidate = torch.tanh(projected[:, step, 2 * units:] + (reset * state) @ recurrent_h)
            state = update * state + (1.0 - update) * candidate
        return state

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        """(B, T, inputs) -> last state (B, units)."""
        return self.recur(self.project(frames))


class TorchGRU(nn.Module):
    """`torch.nn.GRU` returning the last state, with the same project/recur split as KerasGRU.

    Training calls `forward` (the fused kernel). Inference projects every frame once
    (`project`) and runs the recurrence on windows of projected frames (`recur`), so that
    overlapping windows do not redo the input matmul.
    """

    def __init__(self, inputs: int, units: int):
        super().__init__()
        self.units = units
        self.gru = nn.GRU(inputs, units, batch_first=True)

    def project(self, frames: torch.Tensor) -> torch.Tensor:
        """(..., inputs) -> (..., 3 units), torch gate order r, z, n."""
        return nn.functional.linear(frames, self.gru.weight_ih_l0, self.gru.bias_ih_l0)

    def recur(self, projected: torch.Tensor) -> torch.Tensor:
        """(B, T, 3 units) -> last state (B, units); torch's equations (reset after the matmul)."""
        units = self.units
        state = projected.new_zeros(projected.shape[0], units)
        for step in range(projected.shape[1]):
            recurrent = nn.functional.linear(state, self.gru.weight_hh_l0, self.gru.bias_hh_l0)
            inputs = projected[:, step]
            reset = torch.sigmoid(inputs[:, :units] + recurrent[:, :units])
            update = torch.sigmoid(inputs[:, units:2 * units] + recurrent[:, units:2 * units])
            candidate = torch.tanh(inputs[:, 2 * units:] + reset * recurrent[:, 2 * units:])
            state = candidate + update * (state - candidate)
        return state

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        return self.gru(frames)[1][-1]


class SpeechEncoder(nn.Module):
    """Context windows of speech features (B, frames, F) -> (B, output_size).

    `per_frame` is everything that depends on one frame alone (the FC layers and the GRU's input
    projection): inference computes it once per frame and shares it between the overlapping
    windows. `from_per_frame` is the rest (the recurrence over a window and the output layers).
    """

    def __init__(self, config: SpeechEncoderConfig):
        super().__init__()
        self.config = config
        widths = (config.n_features, *config.frame_widths)
        self.frame_layers = nn.Sequential(*(FrameLayer(widths[i], widths[i + 1], config)
                                            for i in range(len(config.frame_widths))))
        gru_type = KerasGRU if config.gru_flavour == "keras_reset_before" else TorchGRU
        self.gru: KerasGRU | TorchGRU = gru_type(widths[-1], config.gru_units)
        self.post_gru_batch_norm = nn.BatchNorm1d(config.gru_units, eps=config.batchnorm_epsilon,
                                                  momentum=config.batchnorm_momentum)
        self.post_gru_dropout = nn.Dropout(config.dropout)
        self.output = nn.Linear(config.gru_units, config.output_size)

    def per_frame(self, frames: torch.Tensor) -> torch.Tensor:
        """(..., F) -> (..., 3 * gru_units): FC layers and GRU input projection of each frame."""
        return self.gru.project(self.frame_layers(frames))

    def from_state(self, state: torch.Tensor) -> torch.Tensor:
        """Last GRU state (B, gru_units) -> output (B, output_size)."""
        return self.output(self.post_gru_dropout(torch.relu(self.post_gru_batch_norm(state))))

    def from_per_frame(self, projected_windows: torch.Tensor) -> torch.Tensor:
        """(B, frames, 3 * gru_units) windows of `per_frame` output -> (B, output_size)."""
        return self.from_state(self.gru.recur(projected_windows))

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        """(B, frames, F) -> (B, output_size); the path training differentiates through."""
        if windows.ndim != 3 or windows.shape[-1] != self.config.n_features:
            raise ValueError(f"expected windows (batch, frames, {self.config.n_features}), got {tuple(windows.shape)}")
        return self.from_state(self.gru(self.frame_layers(windows)))
