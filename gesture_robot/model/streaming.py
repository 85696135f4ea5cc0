"""Streaming inference: one feature frame in, one pose out, nothing recomputed.

Why numpy and not torch here: a single window is tiny (61 steps of a 128-unit GRU), and at that
size the cost is per-operation overhead, which numpy's is several times smaller than torch's
eager mode. The streamer therefore takes a frozen float32 snapshot of the model's weights
(batch norms folded into the layer before them, computed in float64) and runs:

- per new frame, once: the frame-wise FC layers and the GRU's input projection;
- per new frame, once: one GRU step of every window in flight. Each window's recurrence starts
  from a zero state at its own first frame (that is the model), so the `window_frames` windows
  that have begun and not yet ended all take the new frame as their next step; they are
  advanced together, one batched step per frame (`_WindowsInFlight`), instead of rerunning a
  whole window's recurrence, one step at a time, for each pose: at this size every numpy call
  costs its overhead, and a window of the published model has 61 steps;
- per completed window (the oldest in flight): the output layers and MotionD; a model with a
  sampler (`sampling.py`) draws the representation from SpeechE's encoding and its own previous
  draws before MotionD.

It is built by walking the model's modules (`GestureModel.streamer()`) or the same names in a
checkpoint (`ArrayTree`, for `NumpyGestureModel`, which needs no torch). Changing a model's
weights after `streamer()` does not affect an existing streamer.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator

import numpy as np

from gesture_robot.model.gru_cells import GRU_CELLS, NUMPY_OPS, new_cache
from gesture_robot.model.pose_layout import position_columns
from gesture_robot.model.sampling import FrozenSampler, SamplingOptions

if TYPE_CHECKING:
    from gesture_robot.model.protocol import PoseStream

#: The authors' decoder scales by max_val + 1e-15 (same constant as autoencoder.SCALE_EPSILON;
#: repeated here so that this module does not import torch).
SCALE_EPSILON = 1e-15


class ArrayTree:
    """A checkpoint's flat arrays ("a.b.0.c") seen as the module tree they came from.

    `tree.speech_encoder.frame_layers[0].dense.weight` is the array stored under that name, so
    the code below reads a checkpoint exactly as it reads a live `GestureModel` (whose modules
    have the same attributes) and never spells out a state-dict key.
    """

    def __init__(self, arrays: dict[str, np.ndarray], prefix: str = ""):
        self._arrays = arrays
        self._prefix = prefix

    def __getattr__(self, name: str) -> Any:
        key = self._prefix + name
        if key in self._arrays:
            return self._arrays[key]
        if any(stored.startswith(key + ".") for stored in self._arrays):
            return ArrayTree(self._arrays, key + ".")
        raise AttributeError(f"checkpoint has no {key!r}")

    def __getitem__(self, index: int) -> Any:
        return getattr(self, str(index))

    def __iter__(self) -> Iterator[Any]:
        """Numbered children (a Sequential's layers that hold arrays) in order."""
        names = {
            stored[len(self._prefix) :].split(".", 1)[0] for stored in self._arrays if stored.startswith(self._prefix)
        }
        return iter([getattr(self, name) for name in sorted((n for n in names if n.isdigit()), key=int)])

    def __len__(self) -> int:
        return sum(1 for _ in self)


def _numpy(value: Any) -> np.ndarray:
    """A torch tensor (parameter or buffer) or an array as a float64 numpy array."""
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    return np.asarray(value, dtype=np.float64)


@dataclass(frozen=True)
class _Affine:
    """y = x @ matrix + offset, float32; matrix (inputs, outputs)."""

    matrix: np.ndarray
    offset: np.ndarray

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return x @ self.matrix + self.offset


def _affine(matrix: Any, offset: Any) -> _Affine:
    return _Affine(np.ascontiguousarray(_numpy(matrix), dtype=np.float32), _numpy(offset).astype(np.float32))


def _fold_batch_norm(matrix: Any, offset: Any, norm: Any, epsilon: float) -> _Affine:
    """x @ matrix + offset, then eval-mode BatchNorm `norm`, as one affine map (computed in float64)."""
    scale = _numpy(norm.weight) / np.sqrt(_numpy(norm.running_var) + epsilon)
    return _affine(
        _numpy(matrix) * scale[None, :], (_numpy(offset) - _numpy(norm.running_mean)) * scale + _numpy(norm.bias)
    )


class _FrozenSpeechEncoder:
    """A float32 numpy copy of a SpeechEncoder in eval mode (dropout off, batch norm folded).

    `encoder` is a SpeechEncoder module or its `ArrayTree`; `config` its config dict. The
    recurrence is the flavour's cell from `gru_cells.py`, the one the torch paths run.
    """

    def __init__(self, config: dict[str, Any], encoder: Any):
        epsilon = float(config["batchnorm_epsilon"])
        self.frame_layers = [
            _fold_batch_norm(_numpy(layer.dense.weight).T, layer.dense.bias, layer.batch_norm, epsilon)
            for layer in encoder.frame_layers
        ]
        self.units = units = int(config["gru_units"])
        self.cell = GRU_CELLS[config["gru_flavour"]]
        weights = self.cell.weights(encoder.gru)
        self.projection = _affine(weights.input, weights.input_bias)
        self.recurrent = np.ascontiguousarray(_numpy(weights.recurrent), dtype=np.float32)
        self.recurrent_bias = (
            None if weights.recurrent_bias is None else _numpy(weights.recurrent_bias).astype(np.float32)
        )
        self.post_gru = _fold_batch_norm(np.eye(units), np.zeros(units), encoder.post_gru_batch_norm, epsilon)
        self.output = _affine(_numpy(encoder.output.weight).T, encoder.output.bias)

    def per_frame(self, frames: np.ndarray) -> np.ndarray:
        """(n, F) -> (n, 3 units): FC layers (+ folded BN, ReLU) and the GRU input projection."""
        hidden = frames
        for layer in self.frame_layers:
            hidden = np.maximum(layer(hidden), 0.0)
        return self.projection(hidden)

    def windows_in_flight(self, window_frames: int) -> _WindowsInFlight:
        return _WindowsInFlight(self, window_frames)

    def window_states(self, projected: np.ndarray, window_frames: int) -> np.ndarray:
        """Offline: the last state of every window of `window_frames` consecutive rows of
        projected frames (P, 3 units) -> (P - window_frames + 1, units), all windows stepped together."""
        step, recurrent, bias = self.cell.step, self.recurrent, self.recurrent_bias
        windows = projected.shape[0] - window_frames + 1
        state = np.zeros((max(0, windows), self.units), dtype=np.float32)
        for offset in range(window_frames):
            state = step(NUMPY_OPS, projected[offset : offset + windows], state, recurrent, bias)[0]
        return state

    def encoding(self, state: np.ndarray) -> np.ndarray:
        """GRU state -> the speech encoding h (post-GRU batch norm + ReLU), the output layer's input."""
        return np.maximum(self.post_gru(state), 0.0)

    def from_state(self, state: np.ndarray) -> np.ndarray:
        return self.output(self.encoding(state))


def _flat_matmul_into(a: np.ndarray, b: np.ndarray, out: np.ndarray, bias: np.ndarray | None = None) -> np.ndarray:
    """`a @ b` of stacked (..., n) operands as one 2-D product: one BLAS call for every phase's windows."""
    if a.ndim > 2 and a.flags.c_contiguous and out.flags.c_contiguous:
        np.matmul(a.reshape(-1, a.shape[-1]), b, out=out.reshape(-1, out.shape[-1]))
    else:
        np.matmul(a, b, out=out)
    if bias is not None:
        out += bias
    return out


#: NUMPY_OPS whose products flatten the leading axes (phases, windows) into one (`PhasePoseStreamer`).
FLAT_NUMPY_OPS = dataclasses.replace(NUMPY_OPS, matmul_into=_flat_matmul_into)


class _WindowsInFlight:
    """The GRU states of the `window_frames` windows that have begun and not ended, one row each.

    Row `k % W` belongs to the window that began at frame k. A new frame starts a window (its
    row set to the zero state), then every row takes one step with that frame (one batched
    step into preallocated arrays); the window that began W - 1 frames before it is then
    complete, and its row is its last state. `batch` (the phases of a steadied stream): that
    many independent streams, states (*batch, W, units), stepped together with one frame each.
    """

    def __init__(self, encoder: _FrozenSpeechEncoder, window_frames: int, batch: tuple[int, ...] = ()):
        self.encoder = encoder
        self.window_frames = window_frames
        units = encoder.units
        self._states = np.zeros((*batch, window_frames, units), dtype=np.float32)
        self._next = np.zeros_like(self._states)
        self._step_cache = new_cache(encoder.cell, NUMPY_OPS, self._states, (*batch, window_frames), units)
        self._ops = FLAT_NUMPY_OPS if batch else NUMPY_OPS
        self.frames = 0

    def restart_from(self, states: np.ndarray, frames: int) -> None:
        """Continue as if the frames that left `states` (W, units) had come in, in every stream of the batch."""
        self._states[...] = states
        self.frames = frames

    def states(self) -> np.ndarray:
        return self._states.copy()

    def step(self, projected: np.ndarray) -> np.ndarray | None:
        """A projected frame (*batch, 3 units) -> the completed window's last state (*batch, units), if any."""
        begun = self.frames % self.window_frames
        self._states[..., begun, :] = 0.0
        enc = self.encoder
        enc.cell.step_into(
            self._ops,
            projected[..., None, :],
            self._states,
            enc.recurrent,
            enc.recurrent_bias,
            self._step_cache,
            self._next,
        )
        self._states, self._next = self._next, self._states
        self.frames += 1
        if self.frames < self.window_frames:
            return None
        return self._states[..., self.frames % self.window_frames, :].copy()


class _FrozenDecoder:
    """Encoder output -> flat pose (J * 3,): MotionD + denormalisation, or the baseline's slice.

    `model` is a GestureModel or its `ArrayTree`; `autoencoder` present for kind speech_e+motion_d.
    """

    def __init__(self, model: Any, has_autoencoder: bool, positions: np.ndarray | None = None):
        normalisation = model.motion_autoencoder.normalisation if has_autoencoder else model.baseline_normalisation
        self.scale = (_numpy(normalisation.max_val) + SCALE_EPSILON).astype(np.float32)
        self.mean = _numpy(normalisation.mean).astype(np.float32)
        self.n_pose = int(self.mean.shape[0])
        # MotionD is Sequential(Linear, Tanh[, Linear, Tanh]): its layers with weights are the Linears.
        self.layers = (
            [
                _affine(_numpy(layer.weight).T, layer.bias)
                for layer in model.motion_autoencoder.motion_d
                if hasattr(layer, "weight")
            ]
            if has_autoencoder
            else []
        )
        # A DAE on positions + velocities (MotionAutoencoderConfig.with_velocities) decodes both; keep positions.
        self.positions = positions

    def __call__(self, encoder_output: np.ndarray) -> np.ndarray:
        hidden = encoder_output if self.layers else encoder_output[..., : self.n_pose]
        for layer in self.layers:
            hidden = np.tanh(layer(hidden))
        values = hidden * self.scale + self.mean
        return values if self.positions is None else values[..., self.positions]


def load_streamer(path: str | Path, sampling: SamplingOptions | None = None, use_sampler: bool = True) -> "PoseStream":
    """A pose stream straight from a checkpoint file (`kinds.load_model(path).streamer()`).

    The paper's kinds run in numpy, so this imports no torch (fast start). A model with a sampler
    draws its gestures (`sampling`; None: the config's default seed and temperature) unless
    `use_sampler` is False (then its regression output)."""
    from gesture_robot.model.kinds import CONFIG_SAMPLING, load_model

    if not use_sampler:
        return load_model(path, None).streamer()
    return load_model(path, CONFIG_SAMPLING if sampling is None else sampling).streamer()


def frozen_parts(metadata: dict[str, Any], model: Any) -> tuple["_FrozenSpeechEncoder", "_FrozenDecoder"]:
    """SpeechE and MotionD (or the baseline's output) of a model or its `ArrayTree`, frozen in numpy."""
    encoder = _FrozenSpeechEncoder(metadata["speech_encoder"], model.speech_encoder)
    n_joints = len(metadata["skeleton"]["joint_names"])
    with_velocities = bool((metadata.get("motion_autoencoder") or {}).get("with_velocities"))
    decoder = _FrozenDecoder(
        model,
        has_autoencoder=metadata["kind"] != "baseline",
        positions=position_columns(n_joints, True) if with_velocities else None,
    )
    return encoder, decoder


class PoseStreamer:
    """Feature frames in, poses out, `future_frames` behind the newest frame.

    Built by the paper's kinds' `streamer()` (`GestureModel`, or `NumpyGestureModel` without torch).
    The stream starts as if `past_frames` pad frames came before the first feature frame, so the
    first pose (for feature frame 0) comes out once `future_frames + 1` frames are in. `finish()`
    pads the end the same way and returns the poses still owed: over a whole utterance the
    streamer returns exactly `model.predict_features(features)`.
    """

    def __init__(
        self, metadata: dict[str, Any], model: Any, sampling: SamplingOptions | None = None, use_sampler: bool = True
    ):
        """From a model's `metadata()` and the model itself, or a checkpoint's `ArrayTree`. A model
        with a sampler (`sampling.py`) draws each window's representation with `sampling` unless
        `use_sampler` is False."""
        self.metadata = metadata
        self.joint_names: tuple[str, ...] = tuple(metadata["skeleton"]["joint_names"])
        self.fps = float(metadata["fps"])
        self.n_features = int(metadata["speech_encoder"]["n_features"])
        self.n_joints = len(self.joint_names)
        self.past_frames = int(metadata["past_frames"])
        self.future_frames = int(metadata["future_frames"])
        self.window_frames = self.past_frames + 1 + self.future_frames
        self._encoder, self._decoder = frozen_parts(metadata, model)
        self._sampler = None
        if metadata.get("sampler") and use_sampler:
            if sampling is None:
                raise ValueError(
                    "a model with a sampler draws with sampling options (a seed and a temperature); "
                    "give them, or use_sampler=False for its regression output"
                )
            self._sampler = FrozenSampler(metadata["sampler"], model.sampler, sampling)
        pad_frame = _numpy(model.pad_frame_tensor).astype(np.float32)
        self._pad_row = self._encoder.per_frame(pad_frame[None, :])[0]
        self._windows = self._encoder.windows_in_flight(self.window_frames)
        for _ in range(self.past_frames):  # no window completes on pad frames alone: no pose, no draw
            self._windows.step(self._pad_row)
        self._lead_in = self._windows.states()  # what every utterance starts from
        self.reset()

    def reset(self) -> None:
        """Start a new utterance: only the leading pad frames are in (their states computed once)."""
        self._windows.restart_from(self._lead_in, self.past_frames)
        self.frames_in = 0
        self.poses_out = 0
        if self._sampler is not None:
            self._sampler.reset()

    @property
    def recipe(self) -> Any:
        """The model's FeatureRecipe (the features to push)."""
        from gesture_robot.audio import FeatureRecipe

        return FeatureRecipe.from_dict(self.metadata["recipe"])

    @property
    def lag_frames(self) -> int:
        """How many frames a pose comes out after its feature frame went in."""
        return self.future_frames

    @property
    def draws(self) -> bool:
        """True where a sampler draws each window's representation (a stream of its own per utterance)."""
        return self._sampler is not None

    def _append(self, row: np.ndarray) -> np.ndarray | None:
        """One projected frame in; returns the completed window's flat pose, if one completed."""
        state = self._windows.step(row)
        if state is None:
            return None
        if self._sampler is None:
            return self._decoder(self._encoder.from_state(state))
        encoding = self._encoder.encoding(state)
        return self._decoder(self._sampler.step(encoding, self._encoder.output(encoding)))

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

    def phases(self, phases: int) -> "PhasePoseStreamer":
        """`phases` streams of this model stepped together (steadied inference; not for a model with a sampler)."""
        return PhasePoseStreamer(self, phases)


class PhasePoseStreamer:
    """`phases` independent pose streams of one model, each frame of all of them stepped together.

    Why: a steadied stream (`steadied.SteadiedPoseStream`) runs K shifted analyses through the
    same model; stepped one phase at a time, each GRU step of each phase paid numpy's per-call
    overhead and a 61-row BLAS product. Here the phases' windows in flight are one (K, W, units)
    array: one product of K x W rows and one set of element-wise passes per frame. Each phase's
    poses equal its own `PoseStreamer`'s to float32 rounding (BLAS blocks K x W rows differently
    from W). `push((K, n, F))` -> (m, K, J, 3); a model that draws with a sampler is refused (its
    draws are per stream).
    """

    def __init__(self, streamer: PoseStreamer, phases: int):
        if streamer.draws:
            raise ValueError("phases of a model with a sampler are not stepped together; use one streamer each")
        self.phases = int(phases)
        self.n_features, self.n_joints = streamer.n_features, streamer.n_joints
        self.past_frames, self.future_frames = streamer.past_frames, streamer.future_frames
        self._encoder, self._decoder, self._pad_row = streamer._encoder, streamer._decoder, streamer._pad_row
        self._windows = _WindowsInFlight(self._encoder, streamer.window_frames, batch=(self.phases,))
        self._lead_in = streamer._lead_in  # the pad frames' states, the same in every phase
        self.reset()

    def reset(self) -> None:
        """Start a new utterance in every phase: only the leading pad frames are in."""
        self._windows.restart_from(self._lead_in, self.past_frames)

    def push(self, feature_frames: np.ndarray) -> np.ndarray:
        """(K, n, F) new feature frames, the same n for every phase -> (m, K, J, 3) positions."""
        frames = np.asarray(feature_frames, dtype=np.float32)
        if frames.ndim != 3 or frames.shape[0] != self.phases or frames.shape[2] != self.n_features:
            raise ValueError(f"feature frames must be ({self.phases}, n, {self.n_features}), got {frames.shape}")
        if not np.isfinite(frames).all():
            raise ValueError("feature frames contain NaN or infinity")
        n = frames.shape[1]
        if n == 0:
            return np.zeros((0, self.phases, self.n_joints, 3), dtype=np.float32)
        projected = self._encoder.per_frame(frames.reshape(-1, self.n_features))
        return self._poses(projected.reshape(self.phases, n, -1).transpose(1, 0, 2))

    def finish(self) -> np.ndarray:
        """End of the utterance: (future_frames or fewer, K, J, 3) poses; then reset."""
        pad = np.repeat(self._pad_row[None, None, :], self.future_frames, axis=0)
        poses = self._poses(np.repeat(pad, self.phases, axis=1))
        self.reset()
        return poses

    def _poses(self, rows: np.ndarray) -> np.ndarray:
        """(n, K, 3 units) projected frames -> (m, K, J, 3) poses of the windows they completed."""
        poses = []
        for row in rows:
            state = self._windows.step(row)
            if state is not None:
                poses.append(self._decoder(self._encoder.from_state(state)))
        if not poses:
            return np.zeros((0, self.phases, self.n_joints, 3), dtype=np.float32)
        return np.stack(poses).reshape(-1, self.phases, self.n_joints, 3).astype(np.float32, copy=False)
