"""Streaming inference: one feature frame in, one pose out, nothing recomputed.

Why numpy and not torch here: a single window is tiny (61 steps of a 128-unit GRU), and at that
size the cost is per-operation overhead, which numpy's is several times smaller than torch's
eager mode. The streamer therefore takes a frozen float32 snapshot of the model's weights
(batch norms folded into the layer before them, computed in float64) and runs:

- per new frame, once: the frame-wise FC layers and the GRU's input projection, kept in a ring
  buffer of the last `window_frames` frames (the cache);
- per completed window: the GRU recurrence over the cached frames (it starts from a zero state
  at each window's first frame, so it must rerun: that is the model), then the output layers
  and MotionD.

It is built from the checkpoint's metadata and arrays, so it needs neither torch nor a loaded
GestureModel (`load_streamer(path)`). Changing a model's weights after `streamer()` does not
affect an existing streamer.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gesture_robot.errors import CheckpointError
from gesture_robot.model.checkpoint import read_checkpoint

#: The authors' decoder scales by max_val + 1e-15 (same constant as autoencoder.SCALE_EPSILON;
#: repeated here so that this module does not import torch).
SCALE_EPSILON = 1e-15
ENCODER = "speech_encoder."


@dataclass(frozen=True)
class _Affine:
    """y = x @ matrix + offset, float32; matrix (inputs, outputs)."""

    matrix: np.ndarray
    offset: np.ndarray

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return x @ self.matrix + self.offset


def _affine(matrix: np.ndarray, offset: np.ndarray) -> _Affine:
    return _Affine(np.ascontiguousarray(matrix, dtype=np.float32), np.asarray(offset, dtype=np.float32))


def _fold_batch_norm(weight: np.ndarray, bias: np.ndarray, arrays: dict[str, np.ndarray], norm: str,
                     epsilon: float) -> _Affine:
    """Linear (torch layout: weight (out, in)) then eval-mode BatchNorm `norm`, as one affine map (float64)."""
    scale = arrays[f"{norm}.weight"].astype(np.float64) / np.sqrt(arrays[f"{norm}.running_var"].astype(np.float64)
                                                                   + epsilon)
    matrix = weight.astype(np.float64).T * scale[None, :]
    offset = (bias.astype(np.float64) - arrays[f"{norm}.running_mean"]) * scale + arrays[f"{norm}.bias"]
    return _affine(matrix, offset)


class _FrozenSpeechEncoder:
    """A float32 numpy copy of a SpeechEncoder in eval mode (dropout off, batch norm folded).

    Built from the encoder's config dict and state-dict arrays (names as `SpeechEncoder` has them).
    """

    def __init__(self, config: dict[str, Any], arrays: dict[str, np.ndarray]):
        epsilon = float(config["batchnorm_epsilon"])
        self.frame_layers = [
            _fold_batch_norm(arrays[f"{ENCODER}frame_layers.{i}.dense.weight"],
                             arrays[f"{ENCODER}frame_layers.{i}.dense.bias"], arrays,
                             f"{ENCODER}frame_layers.{i}.batch_norm", epsilon)
            for i in range(len(config["frame_widths"]))]
        self.units = units = int(config["gru_units"])
        self._ones = np.ones(2 * units, dtype=np.float32)
        self._zeros = np.zeros(2 * units, dtype=np.float32)
        self.keras_flavour = config["gru_flavour"] == "keras_reset_before"
        if self.keras_flavour:
            # hard_sigmoid(a + b) = clip(0.2 a + 0.5 + 0.2 b, 0, 1): fold 0.2 and 0.5 into the weights.
            gate_scale = np.concatenate([np.full(2 * units, 0.2), np.ones(units)])
            gate_shift = np.concatenate([np.full(2 * units, 0.5), np.zeros(units)])
            self.projection = _affine(arrays[f"{ENCODER}gru.kernel"].astype(np.float64) * gate_scale,
                                      arrays[f"{ENCODER}gru.bias"].astype(np.float64) * gate_scale + gate_shift)
            recurrent = arrays[f"{ENCODER}gru.recurrent_kernel"].astype(np.float64)
            self.recurrent_gates = np.ascontiguousarray(0.2 * recurrent[:, :2 * units], dtype=np.float32)
            self.recurrent_candidate = np.ascontiguousarray(recurrent[:, 2 * units:], dtype=np.float32)
        else:
            self.projection = _affine(arrays[f"{ENCODER}gru.gru.weight_ih_l0"].T, arrays[f"{ENCODER}gru.gru.bias_ih_l0"])
            self.recurrent = _affine(arrays[f"{ENCODER}gru.gru.weight_hh_l0"].T, arrays[f"{ENCODER}gru.gru.bias_hh_l0"])
        self.post_gru = _fold_batch_norm(np.eye(units), np.zeros(units), arrays,
                                         f"{ENCODER}post_gru_batch_norm", epsilon)
        self.output = _affine(arrays[f"{ENCODER}output.weight"].T, arrays[f"{ENCODER}output.bias"])

    def per_frame(self, frames: np.ndarray) -> np.ndarray:
        """(n, F) -> (n, 3 units): FC layers (+ folded BN, ReLU) and the GRU input projection."""
        hidden = frames
        for layer in self.frame_layers:
            hidden = np.maximum(layer(hidden), 0.0)
        return self.projection(hidden)

    def last_state(self, projected: np.ndarray) -> np.ndarray:
        """Recurrence over one window of projected frames (T, 3 units) from a zero state -> (units,).

        Written for per-call overhead: in-place clamps against preallocated bounds, no clip().
        """
        units = self.units
        state = np.zeros(units, dtype=np.float32)
        gate_inputs, candidate_inputs = projected[:, :2 * units], projected[:, 2 * units:]
        if self.keras_flavour:
            dot, minimum, maximum, tanh = np.dot, np.minimum, np.maximum, np.tanh
            ones, zeros = self._ones, self._zeros
            recurrent_gates, recurrent_candidate = self.recurrent_gates, self.recurrent_candidate
            for gate_input, candidate_input in zip(gate_inputs, candidate_inputs):
                gates = dot(state, recurrent_gates)
                gates += gate_input
                minimum(gates, ones, out=gates)
                maximum(gates, zeros, out=gates)                # gates = [z, r] = hard_sigmoid(...)
                candidate = dot(gates[units:] * state, recurrent_candidate)
                candidate += candidate_input
                tanh(candidate, out=candidate)
                state -= candidate                              # h' = hh + z (h - hh), in place
                state *= gates[:units]
                state += candidate
            return state
        for gate_input, candidate_input in zip(gate_inputs, candidate_inputs):
            recurrent = self.recurrent(state)
            gates = gate_input + recurrent[:2 * units]            # torch order: reset, update
            gates = 1.0 / (1.0 + np.exp(-gates))
            candidate = np.tanh(candidate_input + gates[:units] * recurrent[2 * units:])
            state = candidate + gates[units:] * (state - candidate)
        return state

    def from_state(self, state: np.ndarray) -> np.ndarray:
        return self.output(np.maximum(self.post_gru(state), 0.0))


class _FrozenDecoder:
    """Encoder output -> flat pose (J * 3,): MotionD + denormalisation, or the baseline's slice."""

    def __init__(self, metadata: dict[str, Any], arrays: dict[str, np.ndarray]):
        autoencoder = metadata["motion_autoencoder"] if metadata["kind"] != "baseline" else None
        norm = "motion_autoencoder.normalisation" if autoencoder else "baseline_normalisation"
        self.scale = (arrays[f"{norm}.max_val"].astype(np.float64) + SCALE_EPSILON).astype(np.float32)
        self.mean = arrays[f"{norm}.mean"].astype(np.float32)
        self.n_pose = int(self.mean.shape[0])
        self.layers: list[_Affine] = []
        if autoencoder:
            n_layers = 2 if autoencoder.get("hidden_width") else 1
            # motion_d is Sequential(Linear, Tanh[, Linear, Tanh]): Linear layers at 0, 2.
            self.layers = [_affine(arrays[f"motion_autoencoder.motion_d.{2 * i}.weight"].T,
                                   arrays[f"motion_autoencoder.motion_d.{2 * i}.bias"]) for i in range(n_layers)]

    def __call__(self, encoder_output: np.ndarray) -> np.ndarray:
        hidden = encoder_output if self.layers else encoder_output[..., :self.n_pose]
        for layer in self.layers:
            hidden = np.tanh(layer(hidden))
        return hidden * self.scale + self.mean


def load_streamer(path: str | Path) -> "PoseStreamer":
    """A PoseStreamer straight from a checkpoint file, without importing torch (fast start)."""
    metadata, arrays = read_checkpoint(path)
    try:
        return PoseStreamer(metadata, arrays)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise CheckpointError(f"{path}: checkpoint content does not describe a valid model ({exc!r}); "
                              "write it again") from exc


class PoseStreamer:
    """Feature frames in, poses out, `future_frames` behind the newest frame.

    Built by `GestureModel.streamer()` or, without torch, by `load_streamer(path)`.
    The stream starts as if `past_frames` pad frames came before the first feature frame, so the
    first pose (for feature frame 0) comes out once `future_frames + 1` frames are in. `finish()`
    pads the end the same way and returns the poses still owed: over a whole utterance the
    streamer returns exactly `model.predict_features(features)`.
    """

    def __init__(self, metadata: dict[str, Any], arrays: dict[str, np.ndarray]):
        """From a model's `metadata()` and `state_arrays()` (or a checkpoint's content)."""
        self.metadata = metadata
        self.joint_names: tuple[str, ...] = tuple(metadata["skeleton"]["joint_names"])
        self.fps = float(metadata["fps"])
        self.n_features = int(metadata["speech_encoder"]["n_features"])
        self.n_joints = len(self.joint_names)
        self.past_frames = int(metadata["past_frames"])
        self.future_frames = int(metadata["future_frames"])
        self.window_frames = self.past_frames + 1 + self.future_frames
        self._encoder = _FrozenSpeechEncoder(metadata["speech_encoder"], arrays)
        self._decoder = _FrozenDecoder(metadata, arrays)
        pad_frame = np.asarray(arrays["pad_frame_tensor"], dtype=np.float32)
        self._pad_row = self._encoder.per_frame(pad_frame[None, :])[0]
        # Each row is stored twice (at i and i + W) so every window is one contiguous slice.
        self._cache = np.zeros((2 * self.window_frames, self._pad_row.shape[0]), dtype=np.float32)
        self.reset()

    def reset(self) -> None:
        """Start a new utterance: the cache holds only the leading pad frames."""
        self._frames_cached = 0
        self.frames_in = 0
        self.poses_out = 0
        for _ in range(self.past_frames):
            self._append(self._pad_row)

    @property
    def recipe(self) -> Any:
        """The model's FeatureRecipe (the features to push)."""
        from gesture_robot.audio import FeatureRecipe

        return FeatureRecipe.from_dict(self.metadata["recipe"])

    @property
    def lag_frames(self) -> int:
        """How many frames a pose comes out after its feature frame went in."""
        return self.future_frames

    def _append(self, row: np.ndarray) -> np.ndarray | None:
        """Cache one projected frame; returns the completed window's flat pose, if one completed."""
        slot = self._frames_cached % self.window_frames
        self._cache[slot] = row
        self._cache[slot + self.window_frames] = row
        self._frames_cached += 1
        if self._frames_cached < self.window_frames:
            return None
        start = self._frames_cached % self.window_frames
        window = self._cache[start:start + self.window_frames]
        return self._decoder(self._encoder.from_state(self._encoder.last_state(window)))

    def _poses(self, rows: np.ndarray) -> np.ndarray:
        poses = [pose for pose in (self._append(row) for row in rows) if pose is not None]
        self.poses_out += len(poses)
        if not poses:
            return np.zeros((0, self.n_joints, 3), dtype=np.float32)
        return np.stack(poses).reshape(-1, self.n_joints, 3).astype(np.float32, copy=False)

    def push(self, feature_frames: np.ndarray) -> np.ndarray:
        """(n, F) new feature frames -> (m, J, 3) positions of the windows they completed."""
        frames = np.asarray(feature_frames, dtype=np.float32)
        if frames.ndim != 2 or frames.shape[1] != self.n_features:
            raise ValueError(f"feature frames must be (n, {self.n_features}), got {frames.shape}")
        if not np.isfinite(frames).all():
            raise ValueError("feature frames contain NaN or infinity")
        self.frames_in += frames.shape[0]
        return self._poses(self._encoder.per_frame(frames) if frames.shape[0] else frames)

    def finish(self) -> np.ndarray:
        """End of the utterance: (future_frames or fewer, J, 3) poses for the last frames; then reset."""
        poses = self._poses(np.repeat(self._pad_row[None, :], self.future_frames, axis=0))
        self.reset()
        return poses
