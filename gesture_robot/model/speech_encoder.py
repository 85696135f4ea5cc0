"""SpeechE, the speech encoder of Kucherenko et al. (IVA 2019), Section 2.4 and Fig. 2.

A context window of speech feature frames (past + current + future, 61 frames in the paper)
goes through fully connected layers applied to every frame (each followed by batch norm, ReLU
and dropout 0.1), then a GRU reads the window and its last state goes through batch norm,
ReLU, dropout and a linear output layer. As the *baseline* the output is the pose itself
(joint positions, optionally + velocities); as *SpeechE* it is the motion representation that
MotionD decodes.

Two GRU flavours, each one cell in `gru_cells.py` that every path runs (windows, chunks,
whole utterances here; the numpy streamer):
- "torch": `torch.nn.GRU`'s equations (reset gate applied after the recurrent matmul, sigmoid
  gates), parameters in an `nn.GRU`.
- "keras_reset_before": Keras 2.2.4 `GRU(reset_after=False, recurrent_activation="hard_sigmoid")`,
  the cell of the authors' published model; the reset gate multiplies the state *before* the
  recurrent matmul, which `torch.nn.GRU` cannot express.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from gesture_robot.model.gru_cells import (
    GRU_CELLS,
    ArrayOps,
    CellWeights,
    GRUCell,
    KerasResetBeforeCell,
    TorchResetAfterCell,
)
from gesture_robot.model.json_record import JsonRecord

GRU_FLAVOURS = tuple(GRU_CELLS)


@dataclass(frozen=True)
class SpeechEncoderConfig(JsonRecord):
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


def _tanh_(x: torch.Tensor) -> torch.Tensor:
    """tanh(x) = 2 sigmoid(2x) - 1 in place (to ~2e-7): torch's CPU tanh takes about three times
    as long per element as its sigmoid, and the candidate's tanh was the largest element-wise
    cost of a training step (`gesture-robot bench`, area training)."""
    return x.mul_(2.0).sigmoid_().mul_(2.0).sub_(1.0)


def _matmul_into(a: torch.Tensor, b: torch.Tensor, out: torch.Tensor, bias: torch.Tensor | None = None) -> torch.Tensor:
    """out = a @ b (+ bias) as one BLAS call; `out` is contiguous (a step's buffer)."""
    if a.dim() == 1:  # matmul would resize a vector `out`
        return torch.mv(b.T, a, out=out) if bias is None else torch.addmv(bias, b.T, a, out=out)
    rows, columns = a.reshape(-1, a.shape[-1]), out.view(-1, out.shape[-1])
    if bias is None:
        torch.mm(rows, b, out=columns)
    else:
        torch.addmm(bias, rows, b, out=columns)
    return out


def _matmul_add_(a: torch.Tensor, b: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
    """out += a @ b as one BLAS call; `out` is contiguous."""
    if a.dim() == 1:
        return out.addmv_(b.T, a)
    out.view(-1, out.shape[-1]).addmm_(a.reshape(-1, a.shape[-1]), b)
    return out


TORCH_OPS = ArrayOps(
    sigmoid_=torch.sigmoid_,
    tanh_=_tanh_,
    clip_unit_=lambda x: x.clamp_(0.0, 1.0),
    sign_=lambda x: x.sign_(),
    matmul_into=_matmul_into,
    matmul_add_=_matmul_add_,
    multiply_into=lambda a, b, out: torch.mul(a, b, out=out),
    subtract_into=lambda a, b, out: torch.sub(a, b, out=out),
    empty=lambda like, shape: like.new_empty(shape),
)


#: Windows per block of the CPU recurrence, per torch thread: a block's state and gates (~256 x 3
#: units floats per thread) stay in the cores' caches through all its steps instead of sweeping
#: all rows each step, and with n threads each element-wise pass splits into n such shares
#: (`gesture-robot bench`, area training, row "SpeechE recurrence FLOP/s / GEMM FLOP/s": with 2
#: threads, 512-window blocks gave 0.52-0.53 where 256 gave 0.42-0.45).
CPU_BLOCK_WINDOWS = 256


class StepBuffers:
    """CPU step buffers kept for the next training batch, by (dtype, shape).

    Memory fresh from the operating system is page-faulted in on its first write, and the
    recurrence writes each step into fresh slots: that was about a fifth of its CPU time
    (`gesture-robot bench`, area training). A forward pass's saved buffers come back when its
    autograd graph is freed (so a retained graph never sees them reused), scratch buffers at
    the end of the pass that used them. At most `max_bytes` wait here. CPU tensors only: on a
    GPU torch's caching allocator already does this.
    """

    def __init__(self, max_bytes: int):
        self.max_bytes, self.bytes = max_bytes, 0
        self._free: dict[tuple[object, ...], list[torch.Tensor]] = {}

    def take(self, like: torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
        """An uninitialised tensor of `shape`, on like's device with like's dtype."""
        waiting = self._free.get((like.dtype, tuple(shape))) if like.device.type == "cpu" else None
        if not waiting:
            return like.new_empty(shape)
        buffer = waiting.pop()
        self.bytes -= buffer.numel() * buffer.element_size()
        return buffer

    def give(self, buffers: list[torch.Tensor]) -> None:
        for buffer in buffers:
            size = buffer.numel() * buffer.element_size()
            if buffer.device.type == "cpu" and self.bytes + size <= self.max_bytes:
                self._free.setdefault((buffer.dtype, tuple(buffer.shape)), []).append(buffer)
                self.bytes += size


#: Two training batches' worth for the paper's SpeechE (2048 windows of 61 frames, GRU 256).
STEP_BUFFERS = StepBuffers(max_bytes=2 << 30)


def _at(cache: Any, index: int | slice) -> Any:
    """Step `index` of a cache whose fields hold all steps (steps, B.., width)."""
    return type(cache)(*(field[index] for field in cache))


class WindowRecurrence(torch.autograd.Function):
    """A GRU cell run over every window of `window_frames` consecutive projected frames.

    projected (B, S, 3 units) -> last states (B, S - W + 1, units): window c reads frames
    c .. c + W - 1 and starts from a zero state, so step t of every window is one slice
    projected[:, t : t + S - W + 1] and a step of all windows is one matmul. With S = W this is
    the plain one-window-per-row recurrence.

    Every step writes into buffers allocated once per block (its state, its cache, its
    gradients), on the CPU taken from `STEP_BUFFERS`. The backward pass is the cell's own
    `step_backward_into`, not autograd's tape
    of a dozen small operations per step; it keeps each step's gradient of the recurrent
    products and forms the recurrent weights' gradient with one large matmul over all steps of
    a block (dW = H^T dG) instead of one small one per step. On the CPU the rows run in blocks
    of about `CPU_BLOCK_WINDOWS` windows per torch thread, each block through all its steps
    before the next.
    """

    @staticmethod
    def forward(
        ctx: Any,
        projected: torch.Tensor,
        recurrent: torch.Tensor,
        recurrent_bias: torch.Tensor | None,
        cell: GRUCell,
        window_frames: int,
    ) -> torch.Tensor:
        batch, span, _ = projected.shape
        n_windows, units = span - window_frames + 1, recurrent.shape[0]
        block = batch if projected.is_cuda else max(1, CPU_BLOCK_WINDOWS * torch.get_num_threads() // n_windows)
        keep = any(ctx.needs_input_grad[:3])
        last_states: list[torch.Tensor] = []
        firsts: list[int] = []
        saved: list[Any] = []
        scratch: list[Any] = []
        for first in range(0, batch, block):
            rows = projected[first : first + block]
            shape = (rows.shape[0], n_windows)
            # with gradients every step's state and cache stay for the backward pass; without, two states alternate
            states = STEP_BUFFERS.take(rows, (window_frames + 1 if keep else 2, *shape, units))
            states[0].zero_()
            caches = cell.cache_type(
                *(
                    STEP_BUFFERS.take(rows, (window_frames if keep else 1, *shape, width * units))
                    for width in cell.cache_widths
                )
            )
            for step in range(window_frames):
                state, new_state = (
                    (states[step], states[step + 1]) if keep else (states[step % 2], states[1 - step % 2])
                )
                cell.step_into(
                    TORCH_OPS,
                    rows[:, step : step + n_windows],
                    state,
                    recurrent,
                    recurrent_bias,
                    _at(caches, step if keep else 0),
                    new_state,
                )
            last_states.append(new_state)
            (saved if keep else scratch).extend((states, *caches))
            firsts.append(first)
        ctx.cell, ctx.window_frames, ctx.has_bias = cell, window_frames, recurrent_bias is not None
        ctx.firsts, ctx.projected_shape = firsts, projected.shape
        # saved tensors, not attributes, so a retained graph can run backward again; on the CPU
        # they go back to STEP_BUFFERS when the graph is freed
        ctx.save_for_backward(recurrent, *saved)
        if saved and projected.device.type == "cpu":
            weakref.finalize(ctx, STEP_BUFFERS.give, saved)
        last = torch.cat(last_states)
        STEP_BUFFERS.give(scratch)
        return last

    @staticmethod
    def backward(ctx: Any, grad_last_state: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        recurrent, *saved = ctx.saved_tensors
        cell, units, steps = ctx.cell, recurrent.shape[0], ctx.window_frames
        per_block = 1 + len(cell.cache_widths)
        n_windows = grad_last_state.shape[1]
        grad_projected = grad_last_state.new_zeros(ctx.projected_shape)
        grad_recurrent = torch.zeros_like(recurrent)
        grad_bias = grad_last_state.new_zeros(3 * units) if ctx.has_bias else None
        for index, first in enumerate(ctx.firsts):
            states, *fields = saved[index * per_block : (index + 1) * per_block]
            caches = cell.cache_type(*fields)
            shape = states.shape[1:-1]
            grad_states = STEP_BUFFERS.take(grad_last_state, (2, *shape, units))  # dL/dh', dL/dh alternate
            grad_states[steps % 2].copy_(grad_last_state[first : first + shape[0]])
            grad_hidden = STEP_BUFFERS.take(grad_last_state, (steps, *shape, 3 * units))
            grad_rows = grad_projected[first : first + shape[0]]
            for step in reversed(range(steps)):
                pieces = cell.step_backward_into(
                    TORCH_OPS,
                    grad_states[(step + 1) % 2],
                    states[step],
                    _at(caches, step),
                    recurrent,
                    grad_hidden[step],
                    grad_states[step % 2] if step > 0 else None,
                )
                step_rows = grad_rows[:, step : step + n_windows]
                for column, piece in pieces:
                    step_rows[..., column : column + piece.shape[-1]] += piece
            for columns, operand in cell.recurrent_operands(units, states[:steps], caches):
                grad_recurrent[:, columns].addmm_(
                    operand.reshape(-1, units).T, grad_hidden[..., columns].reshape(-1, columns.stop - columns.start)
                )
            if grad_bias is not None:
                grad_bias += grad_hidden.reshape(-1, 3 * units).sum(0)
            STEP_BUFFERS.give([grad_states, grad_hidden])
        return grad_projected, grad_recurrent, grad_bias, None, None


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


class GRULayer(nn.Module):
    """A GRU reading windows of frames and returning last states; the subclass names its cell.

    Subclasses hold the parameters in their source's layout; the cell's `weights` reads them.
    """

    cell: GRUCell
    units: int

    def cell_weights(self) -> CellWeights:
        """The parameters as the cell takes them (the cell knows its layer's layout)."""
        return self.cell.weights(self)

    def project(self, frames: torch.Tensor) -> torch.Tensor:
        """Input part of all three gates, per frame: (..., inputs) -> (..., 3 units)."""
        weights = self.cell_weights()
        return frames @ weights.input + weights.input_bias

    def recur(self, projected: torch.Tensor, window_frames: int | None = None) -> torch.Tensor:
        """Projected frames (B, S, 3 units) -> last state of every window (B, S - W + 1, units).

        W = `window_frames` (default S: one window per row). Each window starts from a zero state.
        """
        weights = self.cell_weights()
        return WindowRecurrence.apply(
            projected, weights.recurrent, weights.recurrent_bias, self.cell, window_frames or projected.shape[1]
        )

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        """(B, T, inputs) -> last state (B, units)."""
        return self.recur(self.project(frames))[:, -1]


class KerasGRU(GRULayer):
    """Keras GRU with reset_after=False and hard_sigmoid gates (`KerasResetBeforeCell`).

    Parameters are kept in Keras layout so an import is a plain copy: `kernel` (inputs, 3 units),
    `recurrent_kernel` (units, 3 units), `bias` (3 units), gates in the order z, r, h.
    """

    cell = KerasResetBeforeCell

    def __init__(self, inputs: int, units: int):
        super().__init__()
        self.units = units
        self.kernel = nn.Parameter(torch.empty(inputs, 3 * units))
        self.recurrent_kernel = nn.Parameter(torch.empty(units, 3 * units))
        self.bias = nn.Parameter(torch.zeros(3 * units))
        nn.init.xavier_uniform_(self.kernel)  # Keras' glorot_uniform default
        nn.init.orthogonal_(self.recurrent_kernel.data[:, :units])
        nn.init.orthogonal_(self.recurrent_kernel.data[:, units : 2 * units])
        nn.init.orthogonal_(self.recurrent_kernel.data[:, 2 * units :])


class TorchGRU(GRULayer):
    """`torch.nn.GRU`'s equations (`TorchResetAfterCell`), its parameters kept in an `nn.GRU`.

    The parameters stay in `nn.GRU` layout (weight_ih_l0 (3 units, inputs), ...) so checkpoints
    keep their names and, on a GPU, one window per row runs torch's fused kernel (cuDNN) as
    before. On the CPU every path runs the cell through `WindowRecurrence`.
    """

    cell = TorchResetAfterCell

    def __init__(self, inputs: int, units: int):
        super().__init__()
        self.units = units
        self.gru = nn.GRU(inputs, units, batch_first=True)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        if frames.is_cuda:
            return self.gru(frames)[1][-1]
        return super().forward(frames)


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
        self.frame_layers = nn.Sequential(
            *(FrameLayer(widths[i], widths[i + 1], config) for i in range(len(config.frame_widths)))
        )
        gru_type = KerasGRU if config.gru_flavour == "keras_reset_before" else TorchGRU
        self.gru: GRULayer = gru_type(widths[-1], config.gru_units)
        self.post_gru_batch_norm = nn.BatchNorm1d(
            config.gru_units, eps=config.batchnorm_epsilon, momentum=config.batchnorm_momentum
        )
        self.post_gru_dropout = nn.Dropout(config.dropout)
        self.output = nn.Linear(config.gru_units, config.output_size)

    def per_frame(self, frames: torch.Tensor) -> torch.Tensor:
        """(..., F) -> (..., 3 * gru_units): FC layers and GRU input projection of each frame."""
        return self.gru.project(self.frame_layers(frames))

    def encoding(self, state: torch.Tensor) -> torch.Tensor:
        """Last GRU state (B, gru_units) -> the speech encoding h (batch norm, ReLU): what the
        output layer reads, and what a sampler (`sampling.py`) is conditioned on."""
        return torch.relu(self.post_gru_batch_norm(state))

    def from_state(self, state: torch.Tensor) -> torch.Tensor:
        """Last GRU state (B, gru_units) -> output (B, output_size)."""
        return self.output(self.post_gru_dropout(self.encoding(state)))

    def window_states(self, projected_frames: torch.Tensor, window_frames: int | None = None) -> torch.Tensor:
        """(B, S, 3 * gru_units) runs of `per_frame` output -> last GRU states (B, S - W + 1, gru_units)
        of every window of W = `window_frames` (default S) consecutive frames."""
        return self.gru.recur(projected_frames, window_frames)

    def from_per_frame(self, projected_frames: torch.Tensor, window_frames: int | None = None) -> torch.Tensor:
        """(B, S, 3 * gru_units) runs of `per_frame` output -> (B, S - W + 1, output_size).

        Row b's output c is the window of frames c .. c + W - 1 (W = `window_frames`, default S:
        each row one window), so overlapping windows share their frames' per-frame work.
        """
        state = self.window_states(projected_frames, window_frames)
        return self.from_state(state.reshape(-1, state.shape[-1])).reshape(*state.shape[:2], -1)

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        """(B, frames, F) -> (B, output_size); one window per row (training without chunks)."""
        if windows.ndim != 3 or windows.shape[-1] != self.config.n_features:
            raise ValueError(f"expected windows (batch, frames, {self.config.n_features}), got {tuple(windows.shape)}")
        return self.from_state(self.gru(self.frame_layers(windows)))
