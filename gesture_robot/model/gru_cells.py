"""The two GRU cells, each written once, run by torch (training, offline) and numpy (streaming).

Every path that runs SpeechE's recurrence - one window at a time, overlapping windows of a
chunk or of a whole utterance (`speech_encoder.recur_windows`), and the torch-free streamer
(`streaming.py`) - calls the `step` of one of these cells, and training differentiates through
its `step_backward`. The equations therefore live here only.

A cell sees the *projected* input of a step, x = frame @ W_input + b_input (B.., 3 units),
computed beforehand for all frames at once, and the recurrent weights in right-multiply layout,
`recurrent` (units, 3 units), with `recurrent_bias` (3 units) or None.

`ops` is the array library's namespace for the three non-linear functions (`TORCH_OPS` in
speech_encoder.py, `NUMPY_OPS` here); everything else is operators that numpy arrays and torch
tensors share (`@`, `+`, `*`, slicing), so this module imports neither library's internals and
the streamer loads without torch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import numpy as np

Array = Any  # numpy.ndarray or torch.Tensor: the cells use only operators both define


@dataclass(frozen=True)
class ArrayOps:
    """The element-wise functions a cell needs, from one array library."""

    sigmoid: Callable[[Array], Array]
    tanh: Callable[[Array], Array]
    clip_unit: Callable[[Array], Array]                   # clip to [0, 1]
    concatenate: Callable[[Array, Array], Array]          # along the last axis


NUMPY_OPS = ArrayOps(sigmoid=lambda x: 1.0 / (1.0 + np.exp(-x)), tanh=np.tanh,
                     clip_unit=lambda x: np.clip(x, 0.0, 1.0),
                     concatenate=lambda a, b: np.concatenate([a, b], axis=-1))


class CellWeights(NamedTuple):
    """A GRU layer's parameters as a cell takes them (right-multiply layout, 3 units wide)."""

    input: Array                 # (inputs, 3 units)
    input_bias: Array            # (3 units,)
    recurrent: Array             # (units, 3 units)
    recurrent_bias: Array | None


class StepGradients(NamedTuple):
    """What `step_backward` returns for one step, by column block (no concatenated copies).

    The gates' inputs are x[:2u] + (h @ recurrent[:, :2u]) (+ bias), so one gradient serves both;
    the candidate's input part x[2u:] and its recurrent product (of `candidate_operand`) may
    differ (torch's cell scales the latter by r).
    """

    gates: Array                 # dL/d(gate pre-activations) (B.., 2 units)
    candidate_input: Array       # dL/dx[2u:] (B.., units)
    candidate_recurrent: Array   # dL/d(candidate_operand @ recurrent[:, 2u:] (+ bias[2u:])) (B.., units)
    state: Array                 # dL/dh of the state that went into the step (B.., units)


class KerasResetBeforeCell:
    """Keras 2.2.4 `GRU(reset_after=False, recurrent_activation="hard_sigmoid")`, gates z, r, h.

    The cell of the authors' published model (Keras' `GRUCell.call`, implementation 1):
      z = hs(x_z + h U_z),  r = hs(x_r + h U_r),  hh = tanh(x_h + (r * h) U_h),
      h' = z * h + (1 - z) * hh,   hs(a) = clip(0.2 a + 0.5, 0, 1) (Keras' hard sigmoid).
    The reset gate multiplies the state *before* the recurrent matmul, which `torch.nn.GRU`
    cannot express. Keras' GRU has no recurrent bias (`recurrent_bias` is None).
    """

    name = "keras_reset_before"

    @staticmethod
    def hard_sigmoid(ops: ArrayOps, x: Array) -> Array:
        """Keras 2.2.4's hard sigmoid, clip(0.2 x + 0.5, 0, 1) (not torch's x / 6 + 0.5)."""
        return ops.clip_unit(0.2 * x + 0.5)

    @staticmethod
    def weights(layer: Any) -> CellWeights:
        """From a KerasGRU (or its checkpoint arrays): Keras layout is already the cell's."""
        return CellWeights(layer.kernel, layer.bias, layer.recurrent_kernel, None)

    @staticmethod
    def step(ops: ArrayOps, projected: Array, state: Array, recurrent: Array,
             recurrent_bias: Array | None = None) -> tuple[Array, tuple[Array, Array]]:
        """One step: (x (B.., 3u), h (B.., u)) -> (h' (B.., u), cache for `step_backward`)."""
        units = state.shape[-1]
        gates = KerasResetBeforeCell.hard_sigmoid(ops, projected[..., :2 * units] + state @ recurrent[:, :2 * units])
        update, reset = gates[..., :units], gates[..., units:]
        candidate = ops.tanh(projected[..., 2 * units:] + (reset * state) @ recurrent[:, 2 * units:])
        return candidate + update * (state - candidate), (gates, candidate)

    @staticmethod
    def candidate_operand(state: Array, cache: tuple[Array, Array]) -> Array:
        """What the candidate's recurrent matmul multiplied: r * h."""
        return cache[0][..., state.shape[-1]:] * state

    @staticmethod
    def step_backward(ops: ArrayOps, grad_new_state: Array, state: Array, cache: tuple[Array, Array],
                      recurrent: Array) -> StepGradients:
        """Gradients of one `step` from dL/dh'.

        The hard sigmoid's slope is 0.2 where its output is strictly inside (0, 1), else 0.
        """
        gates, candidate = cache
        units = state.shape[-1]
        update, reset = gates[..., :units], gates[..., units:]
        grad_candidate = grad_new_state * (1.0 - update) * (1.0 - candidate * candidate)
        grad_reset_state = grad_candidate @ recurrent[:, 2 * units:].T           # dL/d(r * h)
        grad_gates = ops.concatenate(grad_new_state * (state - candidate), grad_reset_state * state)
        grad_gates = grad_gates * (0.2 * ((gates > 0.0) & (gates < 1.0)))
        grad_state = (grad_new_state * update + grad_reset_state * reset
                      + grad_gates @ recurrent[:, :2 * units].T)
        return StepGradients(grad_gates, grad_candidate, grad_candidate, grad_state)


class TorchResetAfterCell:
    """`torch.nn.GRU`'s cell, gates r, z, n (torch's documented equations):
      r = sigmoid(x_r + h W_hr + b_hr),  z = sigmoid(x_z + h W_hz + b_hz),
      n = tanh(x_n + r * (h W_hn + b_hn)),  h' = (1 - z) * n + z * h.
    The reset gate multiplies the recurrent matmul's *output*.
    """

    name = "torch"

    @staticmethod
    def weights(layer: Any) -> CellWeights:
        """From a TorchGRU (or its checkpoint arrays): its `nn.GRU`'s (3 units, n) matrices, transposed."""
        gru = layer.gru
        return CellWeights(gru.weight_ih_l0.T, gru.bias_ih_l0, gru.weight_hh_l0.T, gru.bias_hh_l0)

    @staticmethod
    def step(ops: ArrayOps, projected: Array, state: Array, recurrent: Array,
             recurrent_bias: Array | None = None) -> tuple[Array, tuple[Array, Array, Array]]:
        """One step: (x (B.., 3u), h (B.., u)) -> (h' (B.., u), cache for `step_backward`)."""
        units = state.shape[-1]
        hidden = state @ recurrent
        if recurrent_bias is not None:
            hidden = hidden + recurrent_bias
        gates = ops.sigmoid(projected[..., :2 * units] + hidden[..., :2 * units])
        reset, update = gates[..., :units], gates[..., units:]
        hidden_candidate = hidden[..., 2 * units:]
        candidate = ops.tanh(projected[..., 2 * units:] + reset * hidden_candidate)
        return candidate + update * (state - candidate), (gates, candidate, hidden_candidate)

    @staticmethod
    def candidate_operand(state: Array, cache: tuple[Array, Array, Array]) -> Array:
        """What the candidate's recurrent matmul multiplied: h itself."""
        return state

    @staticmethod
    def step_backward(ops: ArrayOps, grad_new_state: Array, state: Array, cache: tuple[Array, Array, Array],
                      recurrent: Array) -> StepGradients:
        """Gradients of one `step` from dL/dh'."""
        gates, candidate, hidden_candidate = cache
        units = state.shape[-1]
        reset, update = gates[..., :units], gates[..., units:]
        grad_candidate = grad_new_state * (1.0 - update) * (1.0 - candidate * candidate)
        grad_gates = ops.concatenate(grad_candidate * hidden_candidate, grad_new_state * (state - candidate))
        grad_gates = grad_gates * gates * (1.0 - gates)
        grad_hidden_candidate = grad_candidate * reset
        grad_state = (grad_new_state * update + grad_gates @ recurrent[:, :2 * units].T
                      + grad_hidden_candidate @ recurrent[:, 2 * units:].T)
        return StepGradients(grad_gates, grad_candidate, grad_hidden_candidate, grad_state)


GRU_CELLS: dict[str, type] = {cell.name: cell for cell in (TorchResetAfterCell, KerasResetBeforeCell)}

