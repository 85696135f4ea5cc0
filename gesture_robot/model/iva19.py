"""Import the authors' published IVA'19 English model (Trinity data) as a native GestureModel.

Input: a checkout of the authors' demo repository
(github.com/Svito-zar/speech-driven-hand-gesture-generation-demo: the model under `models/`,
`helpers/silence.wav`) or one flat folder holding the same files: `Model_MFCC_Pros_Best.hdf5`
(SpeechE, Keras 2.2.4), `DAE_checkpoints/chkpt-final.*` (the motion autoencoder, TF1),
`max_val.npy` and `mean_pose.npy` (normalisation), `silence.wav` (its first MFCC frame + 4 zeros
is the pad frame).
Facts about the model (architecture, skeleton, context) are those of that folder's README.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import torch

from gesture_robot.errors import CheckpointError
from gesture_robot.model.autoencoder import MotionAutoencoder, MotionAutoencoderConfig, PoseNormalisation
from gesture_robot.model.gesture_model import GestureModel, Skeleton
from gesture_robot.model.keras_hdf5 import KerasLayer, KerasModel, read_keras_hdf5
from gesture_robot.model.speech_encoder import SpeechEncoder, SpeechEncoderConfig
from gesture_robot.model.tensorbundle import read_tensorbundle
from gesture_robot.motion.trinity_skeleton import TRINITY_JOINT_NAMES

log = logging.getLogger(__name__)

SPEECH_E_FILE = "Model_MFCC_Pros_Best.hdf5"
DAE_PREFIX = Path("DAE_checkpoints") / "chkpt-final"
RECIPE_NAME = "iva19_trinity"
#: 30 padding frames before and after: 61-frame windows, 1.5 s of lookahead at 20 fps (README).
CONTEXT_FRAMES = 30
#: The Trinity Speech-Gesture recordings the model learned from are 44.1 kHz audio (README: "trained on
#: 44.1 kHz audio"), so its features saw content up to that rate's Nyquist frequency.
TRAINING_AUDIO_BAND_HZ = 44100 / 2
#: TF variable names of MotionE / MotionD in the DAE checkpoint (README).
DAE_VARIABLES = {
    "encoder_matrix": "AE_Variables/Variables/matrix1",
    "encoder_bias": "AE_Variables/Variables/bias1",
    "decoder_matrix": "AE_Variables/Variables/matrix2",
    "decoder_bias": "AE_Variables/Variables/bias2",
}


#: The authors' model outputs the 46 joints of the Trinity Speech-Gesture skeleton in the BVH's order (README).
TRINITY46 = Skeleton(name="trinity46", joint_names=TRINITY_JOINT_NAMES, units="cm", up_axis="+y", facing="-z")


def _layers_of(model: KerasModel, class_name: str) -> list[KerasLayer]:
    return [layer for layer in model.layers if layer.class_name == class_name]


def _expect(condition: bool, path: Path, what: str) -> None:
    if not condition:
        raise CheckpointError(
            f"{path}: {what}; this importer reads the IVA'19 SpeechE layout "
            "(TimeDistributed Dense + BatchNorm blocks, one GRU, BatchNorm, Dense)"
        )


def _layer_signature(layer: KerasLayer) -> str:
    """'Dense:linear', 'Activation:relu', 'BatchNormalization', ... for checking the layer order."""
    if layer.class_name == "TimeDistributed":
        inner = layer.config["layer"]
        return f"TimeDistributed({inner['class_name']}:{inner['config'].get('activation', 'linear')})"
    if layer.class_name in ("Dense", "Activation"):
        return f"{layer.class_name}:{layer.config.get('activation', 'linear')}"
    return layer.class_name


def _check_layer_order(model: KerasModel, path: Path) -> None:
    """(TD Dense, BN, ReLU, Dropout) x n, GRU, BN, ReLU, Dropout, Dense linear [, linear Activation]."""
    signatures = [_layer_signature(layer) for layer in model.layers]
    if signatures and signatures[-1] == "Activation:linear":
        signatures = signatures[:-1]
    block = ["TimeDistributed(Dense:linear)", "BatchNormalization", "Activation:relu", "Dropout"]
    tail = ["GRU", "BatchNormalization", "Activation:relu", "Dropout", "Dense:linear"]
    n_blocks = (len(signatures) - len(tail)) // len(block)
    expected = block * max(n_blocks, 1) + tail
    _expect(signatures == expected, path, f"layers are {signatures}")


def speech_encoder_config_from_keras(model: KerasModel, path: Path) -> SpeechEncoderConfig:
    """Read widths, GRU size and options off the Keras layer configs; reject other architectures."""
    _check_layer_order(model, path)
    dense_frames = _layers_of(model, "TimeDistributed")
    grus = _layers_of(model, "GRU")
    norms = _layers_of(model, "BatchNormalization")
    dense_out = _layers_of(model, "Dense")
    _expect(
        len(grus) == 1 and len(dense_out) == 1 and bool(dense_frames), path, "expected one GRU and one Dense output"
    )
    _expect(len(norms) == len(dense_frames) + 1, path, "expected a BatchNormalization after each FC layer and the GRU")
    gru = grus[0].config
    _expect(
        not gru.get("reset_after", False)
        and gru.get("recurrent_activation") == "hard_sigmoid"
        and gru.get("activation") == "tanh"
        and not gru.get("return_sequences", False),
        path,
        "GRU must be reset_after=False, hard_sigmoid/tanh, last state only",
    )
    _expect(dense_out[0].config.get("activation", "linear") == "linear", path, "output Dense must be linear")
    epsilons = {float(norm.config["epsilon"]) for norm in norms}
    _expect(len(epsilons) == 1, path, f"BatchNorm epsilons differ ({sorted(epsilons)})")
    dropouts = {float(layer.config["rate"]) for layer in _layers_of(model, "Dropout")} or {0.0}
    n_features = model.input_shape[-1]
    _expect(isinstance(n_features, int), path, "input shape has no feature count")
    return SpeechEncoderConfig(
        n_features=int(n_features or 0),
        frame_widths=tuple(int(layer.config["layer"]["config"]["units"]) for layer in dense_frames),
        gru_units=int(gru["units"]),
        gru_flavour="keras_reset_before",
        output_size=int(dense_out[0].config["units"]),
        dropout=max(dropouts),
        batchnorm_epsilon=epsilons.pop(),
        batchnorm_momentum=1.0 - float(norms[0].config.get("momentum", 0.99)),
    )


def _copy(target: torch.Tensor, source: np.ndarray, what: str, path: Path) -> None:
    if tuple(target.shape) != tuple(source.shape):
        raise CheckpointError(f"{path}: {what} has shape {tuple(source.shape)}, expected {tuple(target.shape)}")
    with torch.no_grad():
        target.copy_(torch.from_numpy(np.ascontiguousarray(source, dtype=np.float32)))


def _copy_batch_norm(module: torch.nn.BatchNorm1d, layer: KerasLayer, path: Path) -> None:
    for ours, theirs in (
        (module.weight, "gamma"),
        (module.bias, "beta"),
        (module.running_mean, "moving_mean"),
        (module.running_var, "moving_variance"),
    ):
        _copy(ours, layer.weights[theirs], f"{layer.name}/{theirs}", path)


def load_keras_speech_encoder(path: str | Path) -> SpeechEncoder:
    """SpeechE from the Keras HDF5 file, weights copied into our layout (Dense kernels transposed)."""
    path = Path(path)
    keras_model = read_keras_hdf5(path)
    try:
        config = speech_encoder_config_from_keras(keras_model, path)
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: Keras layer config lacks what the importer needs ({exc!r})") from exc
    encoder = SpeechEncoder(config)
    norms = _layers_of(keras_model, "BatchNormalization")
    try:
        for block, dense, norm in zip(encoder.frame_layers, _layers_of(keras_model, "TimeDistributed"), norms):
            _copy(block.dense.weight, dense.weights["kernel"].T, f"{dense.name}/kernel", path)
            _copy(block.dense.bias, dense.weights["bias"], f"{dense.name}/bias", path)
            _copy_batch_norm(block.batch_norm, norm, path)
        gru = _layers_of(keras_model, "GRU")[0]
        for name in ("kernel", "recurrent_kernel", "bias"):
            _copy(getattr(encoder.gru, name), gru.weights[name], f"{gru.name}/{name}", path)
        _copy_batch_norm(encoder.post_gru_batch_norm, norms[-1], path)
        output = _layers_of(keras_model, "Dense")[0]
        _copy(encoder.output.weight, output.weights["kernel"].T, f"{output.name}/kernel", path)
        _copy(encoder.output.bias, output.weights["bias"], f"{output.name}/bias", path)
    except KeyError as exc:
        raise CheckpointError(f"{path}: weight {exc} missing from the Keras file") from exc
    return encoder.eval()


def load_dae(prefix: str | Path, mean_pose: np.ndarray, max_val: np.ndarray) -> MotionAutoencoder:
    """MotionE / MotionD from the TF1 checkpoint: tanh(x @ matrix + bias), one layer each way."""
    prefix = Path(prefix)
    tensors = read_tensorbundle(prefix)
    missing = [name for name in DAE_VARIABLES.values() if name not in tensors]
    if missing:
        raise CheckpointError(f"{prefix}: variables {missing} missing from the DAE checkpoint")
    encoder_matrix = tensors[DAE_VARIABLES["encoder_matrix"]]
    config = MotionAutoencoderConfig(
        n_pose_values=int(encoder_matrix.shape[0]), representation_size=int(encoder_matrix.shape[1]), hidden_width=None
    )
    autoencoder = MotionAutoencoder(config, PoseNormalisation(mean_pose, max_val))
    _copy(autoencoder.motion_e[0].weight, encoder_matrix.T, "matrix1", prefix)
    _copy(autoencoder.motion_e[0].bias, tensors[DAE_VARIABLES["encoder_bias"]], "bias1", prefix)
    _copy(autoencoder.motion_d[0].weight, tensors[DAE_VARIABLES["decoder_matrix"]].T, "matrix2", prefix)
    _copy(autoencoder.motion_d[0].bias, tensors[DAE_VARIABLES["decoder_bias"]], "bias2", prefix)
    return autoencoder.eval()


def _load_vector(path: Path) -> np.ndarray:
    if not path.exists():
        raise CheckpointError(f"{path}: missing; the IVA'19 folder needs max_val.npy and mean_pose.npy")
    try:
        values = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"{path}: not a readable .npy array ({exc})") from exc
    if values.ndim != 1 or not np.isfinite(values).all():
        raise CheckpointError(f"{path}: expected a finite vector, got shape {values.shape}")
    return values


def iva19_pad_frame_from(silence_path: Path, n_features: int) -> np.ndarray:
    """(F,) float32: the first MFCC frame of `silence.wav`, then zeros for the prosody (README)."""
    from gesture_robot.audio import iva19_pad_frame

    if not silence_path.exists():
        raise CheckpointError(f"{silence_path}: missing; the IVA'19 folder needs silence.wav for the pad frame")
    pad_frame = iva19_pad_frame(silence_path)
    if pad_frame.shape != (n_features,):
        raise CheckpointError(f"{silence_path}: pad frame has {pad_frame.shape[0]} values, SpeechE reads {n_features}")
    return pad_frame


def _source_digests(model_folder: Path, silence_path: Path) -> dict[str, str]:
    """SHA-256 of each file the import read: says which published files a checkpoint came from,
    without recording a local path (the same files give the same checkpoint anywhere)."""
    import hashlib

    files = [
        model_folder / SPEECH_E_FILE,
        model_folder / "max_val.npy",
        model_folder / "mean_pose.npy",
        *sorted(model_folder.glob(f"{DAE_PREFIX}.*")),
    ]
    digests = {
        path.relative_to(model_folder).as_posix(): hashlib.sha256(path.read_bytes()).hexdigest() for path in files
    }
    digests["silence.wav"] = hashlib.sha256(silence_path.read_bytes()).hexdigest()
    return digests


#: Where the authors' demo repository keeps the files: the model in models/, silence.wav in helpers/.
REPOSITORY_MODEL_FOLDER = "models"
REPOSITORY_SILENCE_FOLDER = "helpers"


def _model_files_folder(folder: Path) -> Path:
    """`folder` itself when it holds the SpeechE file, else its `models/` (a repository checkout)."""
    nested = folder / REPOSITORY_MODEL_FOLDER
    return nested if not (folder / SPEECH_E_FILE).exists() and (nested / SPEECH_E_FILE).exists() else folder


def _silence_path(folder: Path, model_folder: Path) -> Path:
    for candidate in (
        model_folder / "silence.wav",
        folder / "silence.wav",
        folder / REPOSITORY_SILENCE_FOLDER / "silence.wav",
    ):
        if candidate.exists():
            return candidate
    return model_folder / "silence.wav"


def import_iva19(folder: str | Path) -> GestureModel:
    """The published model in `folder` as a GestureModel (SpeechE + MotionD, 30 + 1 + 30 frames).

    `folder`: a checkout of the authors' demo repository, or a flat folder of its model files.
    """
    from gesture_robot.audio import RECIPES

    folder = Path(folder)
    if not folder.is_dir():
        raise CheckpointError(
            f"{folder}: not a folder; give a checkout of the authors' demo repository "
            f"(models/ and helpers/silence.wav) or a folder holding {SPEECH_E_FILE}, "
            "DAE_checkpoints/, max_val.npy, mean_pose.npy and silence.wav"
        )
    model_folder = _model_files_folder(folder)
    silence_path = _silence_path(folder, model_folder)
    speech_e = load_keras_speech_encoder(model_folder / SPEECH_E_FILE)
    autoencoder = load_dae(
        model_folder / DAE_PREFIX,
        _load_vector(model_folder / "mean_pose.npy"),
        _load_vector(model_folder / "max_val.npy"),
    )
    if autoencoder.config.n_pose_values != 3 * len(TRINITY_JOINT_NAMES):
        raise CheckpointError(
            f"{folder}: the DAE has {autoencoder.config.n_pose_values} pose values, the Trinity "
            f"skeleton {3 * len(TRINITY_JOINT_NAMES)}"
        )
    recipe = RECIPES[RECIPE_NAME]
    model = GestureModel(
        speech_e,
        recipe=recipe,
        skeleton=TRINITY46,
        past_frames=CONTEXT_FRAMES,
        future_frames=CONTEXT_FRAMES,
        pad_frame=iva19_pad_frame_from(silence_path, speech_e.config.n_features),
        motion_autoencoder=autoencoder,
        fps=recipe.fps,
        audio_band_hz=TRAINING_AUDIO_BAND_HZ,
        provenance={
            "source": "Kucherenko et al. IVA 2019, published English model "
            "(Svito-zar/speech-driven-hand-gesture-generation-demo, Apache-2.0)",
            "imported_files_sha256": _source_digests(model_folder, silence_path),
        },
    )
    log.info("imported IVA'19 model from %s", folder)
    return model
