"""GestureModel: the paper's networks in torch, the model that trains and is saved.

A model is SpeechE + MotionD (the paper's proposed system, kind "speech_e+motion_d") or the
baseline SpeechEncoder that outputs the pose directly (kind "baseline"). It knows the feature
recipe it was trained on, its context (past / future frames and the pad frame used beyond the
edges), its skeleton (joint names, units, axes), the pose normalisation and its frame rate, and
it saves all of that in one checkpoint file (see `checkpoint.py`). It satisfies
`protocol.PoseModel` (training and evaluation use it as one), but a checkpoint is run by
`kinds.load_model`, which gives the same kinds in numpy (`numpy_model.py`) without torch.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import nn

from gesture_robot.model.autoencoder import MotionAutoencoder, MotionAutoencoderConfig, PoseNormalisation
from gesture_robot.model.checkpoint import describing_a_model, log_loaded, read_checkpoint, write_checkpoint
from gesture_robot.model.generation import PoseGeneration
from gesture_robot.model.kinds import DEFAULT_MODEL_PATH, KIND_BASELINE, KIND_SPEECH_E_MOTION_D
from gesture_robot.model.numpy_model import OFFLINE_BATCH_WINDOWS, checked_features, streamed_offline
from gesture_robot.model.pose_layout import position_columns
from gesture_robot.model.sampling import SamplerConfig
from gesture_robot.model.skeleton import Skeleton
from gesture_robot.model.speech_encoder import SpeechEncoder, SpeechEncoderConfig

if TYPE_CHECKING:
    from gesture_robot.audio import FeatureRecipe
    from gesture_robot.model.sampler import GestureSampler
    from gesture_robot.model.streaming import PoseStreamer
    from gesture_robot.sampling_options import SamplingOptions


__all__ = ["DEFAULT_MODEL_PATH", "KIND_BASELINE", "KIND_SPEECH_E_MOTION_D", "GestureModel", "Skeleton"]


class GestureModel(nn.Module, PoseGeneration):
    """SpeechE + MotionD, or the baseline; offline, streaming and file I/O in one object.

    Shapes: features (T, F) at `fps`; windows (N, past + 1 + future, F); positions (T, J, 3)
    float32 in `skeleton.units`. The module starts in eval mode (inference); training code
    switches it with `.train()`.
    """

    def __init__(
        self,
        speech_encoder: SpeechEncoder,
        *,
        recipe: "FeatureRecipe",
        skeleton: Skeleton,
        past_frames: int,
        future_frames: int,
        pad_frame: np.ndarray,
        motion_autoencoder: MotionAutoencoder | None = None,
        normalisation: PoseNormalisation | None = None,
        fps: float | None = None,
        provenance: dict[str, Any] | None = None,
        audio_band_hz: float | None = None,
        sampler: "GestureSampler | None" = None,
        sampling: "SamplingOptions | None" = None,
    ):
        """`sampling`: how a model with a sampler draws (None: its regression output until `with_sampling`)."""
        super().__init__()
        #: Stored in the checkpoint; the loader dispatches on it (`kinds.MODEL_KINDS`).
        self.kind = KIND_BASELINE if motion_autoencoder is None else KIND_SPEECH_E_MOTION_D
        self.speech_encoder = speech_encoder
        self.motion_autoencoder = motion_autoencoder
        #: The probabilistic model over MotionE's representation (`sampling.py`), or None (regression).
        self.sampler = sampler
        #: How a model with a sampler draws (seed, temperature); None: its regression output instead.
        self.sampling: SamplingOptions | None = sampling if sampler is not None else None
        if motion_autoencoder is None:
            if normalisation is None:
                raise ValueError("a baseline model needs the pose normalisation it was trained with")
            self.baseline_normalisation = normalisation
        self.recipe = recipe
        self.skeleton = skeleton
        self.past_frames = int(past_frames)
        self.future_frames = int(future_frames)
        self.fps = float(fps if fps is not None else recipe.fps)
        self.provenance = dict(provenance or {})
        #: Top of the audio band the training speech held (Hz); None: unrecorded (the recipe's Nyquist).
        self.recorded_audio_band_hz = None if audio_band_hz is None else float(audio_band_hz)
        #: What messages call the model: its checkpoint's stem once loaded.
        self.name = "model"
        self.register_buffer("pad_frame_tensor", torch.as_tensor(np.asarray(pad_frame, dtype=np.float32)))
        self._check_shapes()
        self.eval()

    # ----------------------------------------------------------------- what the model is
    @property
    def has_sampler(self) -> bool:
        return self.sampler is not None

    @property
    def normalisation(self) -> PoseNormalisation:
        if self.motion_autoencoder is not None:
            return self.motion_autoencoder.normalisation
        return self.baseline_normalisation

    @property
    def mean_pose(self) -> np.ndarray:
        """(J, 3) float32: the training data's mean pose (the paper's "static mean pose" row).

        A DAE model holds it in its normalisation (position columns); a baseline trained on raw
        values records it in its provenance (`mean_pose`), an older normalised one in its
        normalisation.
        """
        if self.motion_autoencoder is None and "mean_pose" in self.provenance:
            return np.asarray(self.provenance["mean_pose"], dtype=np.float32).reshape(self.n_joints, 3)
        mean = self.normalisation.mean.detach().cpu().numpy()
        if self.motion_autoencoder is not None and self.motion_autoencoder.config.with_velocities:
            mean = mean[position_columns(self.n_joints, True)]
        return mean[: 3 * self.n_joints].reshape(self.n_joints, 3).astype(np.float32)

    @property
    def n_features(self) -> int:
        return self.speech_encoder.config.n_features

    @property
    def pad_frame(self) -> np.ndarray:
        """(F,) float32: the frame assumed before the first and after the last feature frame."""
        return self.pad_frame_tensor.numpy().copy()

    def _check_shapes(self) -> None:
        check_parts(self)

    # ----------------------------------------------------------------- inference
    def decode(self, encoder_output: torch.Tensor) -> torch.Tensor:
        """Encoder output (B, output_size) -> flat pose (B, J * 3) in skeleton units."""
        if self.motion_autoencoder is not None:
            return self.motion_autoencoder.decode(encoder_output)
        return self.normalisation.denormalise(encoder_output[:, : 3 * self.n_joints])

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        """(B, window_frames, F) -> flat pose (B, J * 3); differentiable (for fine-tuning)."""
        return self.decode(self.speech_encoder(windows))

    def padded_features(self, features: np.ndarray) -> np.ndarray:
        """(T, F) -> (past + T + future, F): the pad frame repeated beyond both edges."""
        features = checked_features(features, self.n_features)
        pad = self.pad_frame[None, :]
        return np.concatenate(
            [np.repeat(pad, self.past_frames, 0), features, np.repeat(pad, self.future_frames, 0)], axis=0
        )

    @torch.inference_mode()
    def predict_speech_encodings(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Offline: features (T, F) -> (speech encodings h (T, gru_units), encoder outputs (T, output_size)).

        For SpeechE the output is the motion representation z, one per feature frame. Frame-wise
        layers run once per frame of the padded sequence; only the recurrence and the output
        layers run per window.
        """
        config = self.speech_encoder.config
        batches = list(self._speech_encoding_batches(features))
        if not batches:  # no feature frames
            return (
                np.zeros((0, config.gru_units), dtype=np.float32),
                np.zeros((0, config.output_size), dtype=np.float32),
            )
        return (
            torch.cat([encodings for encodings, _ in batches]).numpy(),
            torch.cat([outputs for _, outputs in batches]).numpy(),
        )

    @torch.inference_mode()
    def _speech_encoding_batches(self, features: np.ndarray) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        """(encodings, encoder outputs) of `OFFLINE_BATCH_WINDOWS` windows at a time, in order.

        Each batch runs the frame-wise layers on its own span of padded frames (its windows and
        the W - 1 frames they share with the next batch), so a long file's working set is one
        batch, not one tensor per frame of the whole file.
        """
        padded_array = self.padded_features(features)
        was_training = self.training
        self.eval()
        try:
            span = OFFLINE_BATCH_WINDOWS + self.window_frames - 1
            for first in range(0, padded_array.shape[0] - self.window_frames + 1, OFFLINE_BATCH_WINDOWS):
                per_frame = self.speech_encoder.per_frame(torch.from_numpy(padded_array[first : first + span]))
                states = self.speech_encoder.window_states(per_frame[None], self.window_frames)[0]
                encodings = self.speech_encoder.encoding(states)
                yield encodings, self.speech_encoder.output(encodings)
        finally:
            self.train(was_training)

    def predict_encoder_outputs(self, features: np.ndarray) -> np.ndarray:
        """Offline: features (T, F) -> encoder outputs (T, output_size) float32 (see `predict_speech_encodings`)."""
        return self.predict_speech_encodings(features)[1]

    @torch.inference_mode()
    def decode_encoder_outputs(self, encoder_outputs: np.ndarray) -> np.ndarray:
        """Encoder outputs (T, output_size) -> positions (T, J, 3) float32 (MotionD or the baseline)."""
        flat = self.decode(torch.from_numpy(np.asarray(encoder_outputs, dtype=np.float32)))
        return flat.reshape(-1, self.n_joints, 3).numpy()

    def predict_features(self, features: np.ndarray) -> np.ndarray:
        """Offline: features (T, F) -> positions (T, J, 3) float32, one pose per feature frame.

        A model that `samples` draws them frame by frame through its streamer (the same numpy
        code as live use, so offline and live give the same gestures for a seed)."""
        if self.samples:
            return streamed_offline(self, features)
        poses = [self.decode_encoder_outputs(outputs.numpy()) for _, outputs in self._speech_encoding_batches(features)]
        return np.concatenate([np.zeros((0, self.n_joints, 3), np.float32), *poses])

    @torch.inference_mode()
    def predict_windows(self, windows: np.ndarray) -> np.ndarray:
        """Context windows (N, window_frames, F) -> positions (N, J, 3) float32 (the plain path)."""
        windows = np.asarray(windows, dtype=np.float32)
        if windows.ndim != 3 or windows.shape[1:] != (self.window_frames, self.n_features):
            raise ValueError(f"windows must be (N, {self.window_frames}, {self.n_features}), got {windows.shape}")
        was_training = self.training
        self.eval()
        try:
            flat = self(torch.from_numpy(windows))
        finally:
            self.train(was_training)
        return flat.reshape(-1, self.n_joints, 3).numpy()

    def streamer(self) -> "PoseStreamer":
        """Streaming inference: push feature frames, get one pose per completed window.

        The streamer works on a snapshot of the current weights (see `streaming.py`).
        """
        from gesture_robot.model.streaming import PoseStreamer

        return PoseStreamer(self.metadata(), self, self.sampling, use_sampler=self.samples)

    # ----------------------------------------------------------------- files
    def metadata(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "recipe": self.recipe.to_dict(),
            "skeleton": self.skeleton.to_dict(),
            "past_frames": self.past_frames,
            "future_frames": self.future_frames,
            "fps": self.fps,
            "speech_encoder": self.speech_encoder.config.to_dict(),
            "motion_autoencoder": (
                self.motion_autoencoder.config.to_dict() if self.motion_autoencoder is not None else None
            ),
            "provenance": self.provenance,
            "audio_band_hz": self.recorded_audio_band_hz,
            "sampler": self.sampler.config.to_dict() if self.sampler is not None else None,
        }

    def save(self, path: str | Path) -> Path:
        """Write the whole model to one checkpoint file, atomically."""
        return write_checkpoint(path, self.metadata(), self.state_arrays())

    def state_arrays(self) -> dict[str, np.ndarray]:
        """The state dict as numpy arrays (copies), as the checkpoint stores it."""
        return {name: tensor.detach().cpu().numpy().copy() for name, tensor in self.state_dict().items()}

    @classmethod
    def load(cls, path: str | Path, sampling: "SamplingOptions | None" = None) -> "GestureModel":
        """A model saved by `save` (to train on or to compare with; `kinds.load_model` runs one);
        `CheckpointError` if the file is missing, corrupt or newer. `sampling` as for the constructor."""
        metadata, arrays = read_checkpoint(path)
        with describing_a_model(path):
            model = cls._from_metadata(metadata, {name: torch.from_numpy(a) for name, a in arrays.items()})
            model.sampling = sampling if model.sampler is not None else None
        model.name = Path(path).stem
        log_loaded(model, path)
        return model

    @classmethod
    def _from_metadata(cls, metadata: dict[str, Any], tensors: dict[str, torch.Tensor]) -> "GestureModel":
        from gesture_robot.audio import FeatureRecipe

        n_pose = 3 * len(metadata["skeleton"]["joint_names"])
        # Buffers of the right shape; load_state_dict below fills them with the stored statistics.
        initial_normalisation = PoseNormalisation.identity(n_pose)
        autoencoder = None
        if metadata["kind"] == KIND_SPEECH_E_MOTION_D:
            config = MotionAutoencoderConfig.from_dict(metadata["motion_autoencoder"])
            autoencoder = MotionAutoencoder(config, PoseNormalisation.identity(config.n_values))
        elif metadata["kind"] != KIND_BASELINE:
            raise ValueError(f"unknown model kind {metadata['kind']!r}")
        sampler = None
        if metadata.get("sampler"):
            from gesture_robot.model.sampler import GestureSampler

            sampler = GestureSampler(SamplerConfig.from_dict(metadata["sampler"]))
        model = cls(
            SpeechEncoder(SpeechEncoderConfig.from_dict(metadata["speech_encoder"])),
            recipe=FeatureRecipe.from_dict(metadata["recipe"]),
            skeleton=Skeleton.from_dict(metadata["skeleton"]),
            past_frames=metadata["past_frames"],
            future_frames=metadata["future_frames"],
            pad_frame=tensors["pad_frame_tensor"].numpy(),
            motion_autoencoder=autoencoder,
            normalisation=None if autoencoder is not None else initial_normalisation,
            fps=metadata["fps"],
            provenance=metadata.get("provenance"),
            audio_band_hz=metadata.get("audio_band_hz"),
            sampler=sampler,
        )
        model.load_state_dict(tensors, strict=True)
        return model


def check_parts(model: GestureModel) -> None:
    """The networks fit each other and the description: a ValueError naming what does not (at construction and load)."""
    n_pose = 3 * model.n_joints
    encoder = model.speech_encoder.config
    if model.past_frames < 0 or model.future_frames < 0:
        raise ValueError("past_frames and future_frames must be >= 0")
    if tuple(model.pad_frame_tensor.shape) != (encoder.n_features,):
        raise ValueError(
            f"pad_frame has shape {tuple(model.pad_frame_tensor.shape)}, the encoder reads "
            f"{encoder.n_features} features"
        )
    if int(getattr(model.recipe, "n_features", encoder.n_features)) != encoder.n_features:
        raise ValueError(f"recipe makes {model.recipe.n_features} features, the encoder reads {encoder.n_features}")
    if model.motion_autoencoder is not None and model.motion_autoencoder.config.n_pose_values != n_pose:
        raise ValueError(
            f"the autoencoder decodes {model.motion_autoencoder.config.n_pose_values} pose values "
            f"for {model.n_joints} joints"
        )
    if model.motion_autoencoder is None and model.normalisation.n_values != n_pose:
        raise ValueError(f"normalisation has {model.normalisation.n_values} values for {model.n_joints} joints")
    if model.motion_autoencoder is not None:
        if encoder.output_size != model.motion_autoencoder.config.representation_size:
            raise ValueError(
                f"SpeechE outputs {encoder.output_size} values, MotionD reads "
                f"{model.motion_autoencoder.config.representation_size}"
            )
    elif encoder.output_size not in (n_pose, 2 * n_pose):
        raise ValueError(
            f"a baseline outputs the pose ({n_pose}) or pose + velocities ({2 * n_pose}), not {encoder.output_size}"
        )
    if model.sampler is not None:
        sampler = model.sampler.config
        if model.motion_autoencoder is None:
            raise ValueError("a sampler draws MotionE's representation; a baseline has none")
        if (sampler.encoding_size, sampler.representation_size) != (encoder.gru_units, encoder.output_size):
            raise ValueError(
                f"the sampler reads encodings of {sampler.encoding_size} and representations of "
                f"{sampler.representation_size}; SpeechE gives {encoder.gru_units} and "
                f"{encoder.output_size}"
            )
