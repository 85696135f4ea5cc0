"""Training the paper's models on a dataset of speech + motion capture, as the authors' code does.

Stages (Kucherenko et al., IVA 2019, Sec. 2.3-2.4 and 4; numbers from the authors' code,
GestureGeneration/Speech_driven_gesture_generation_with_autoencoder):
- `dae`: the denoising motion autoencoder (MotionE + MotionD) on frames normalised by the one
  `PoseNormalisation` (max |Y_train| per dimension, uncentred: ae/utils/utils.py). Gaussian input
  noise of std 0.05 x one global std of the normalised training data (config.yaml
  `noise_variance`, learn_dataset_encoding.py `np.std(train_data, axis=(0, 1))`); dropout with
  keep-probability 0.9 on every layer's input (`dropout_keep_prob`, DAE.py); weights uniform in
  +-2 sqrt(6 / (in + out)), biases 0 (DAE.py `_create_variables`); loss = MSE of the
  error rescaled by max_val, plus optional L2 weight decay (utils.py `loss_reconstruction`,
  DAE.py `_create_variables`); Adam 1e-4, batch 128, 20 epochs, stop once the validation error is
  50 % above the best (`lr`, flags.py `batch_size`, `training_epochs`, `delta_for_early_stopping`).
- `speech`: SpeechE maps speech context windows to MotionE's representation of the pose at the
  window's centre, with MotionE frozen; Keras' default initialisation; Adam 1e-3 (train.py),
  batch 2048, up to 120 epochs.
- `all`: `dae` then `speech`; the model file is SpeechE + MotionD.
- `baseline`: the speech encoder regresses raw, unnormalised positions + velocities, as the
  authors' train.py on `Y_train.npy` (that is what gives the paper's baseline jerk).

Every training take gets a copy with white noise mixed in (data_processing/add_noisy_data.sh:
`sox ... synth whitenoise vol 0.01 | sox -m`), on by default as theirs. Context windows are
padded with a room-noise frame (`audio.windows.room_noise_pad_frame`). Presets: `paper` (the
authors' train.py: 3 x FC 256, GRU 256; DAE on positions + velocities) and `published` (the
shape of the published Trinity model: 2 x FC 256, GRU 128, DAE 138 -> 112 on positions).

Every stage keeps its best weights and saves a resumable state after each epoch
(`train_loop.py`). The model file is written at the end (atomically) with a loss-curve PNG.
What a run can set, with its defaults, is `train_options.py`; what it reads, `train_data.py`.
"""

from __future__ import annotations

import hashlib
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch import nn

from gesture_robot.audio.windows import room_noise_pad_frame
from gesture_robot.errors import CheckpointError, GestureRobotError
from gesture_robot.model.autoencoder import MotionAutoencoder, MotionAutoencoderConfig, PoseNormalisation
from gesture_robot.model.chunked import ChunkedSpeechEncoder
from gesture_robot.model.gesture_model import GestureModel, Skeleton
from gesture_robot.model.speech_encoder import SpeechEncoder, SpeechEncoderConfig
from gesture_robot.model.train_data import (
    ChunkSource,
    PreparedDataset,
    WindowSource,
    dae_values,
    damaged_copies,
    noisy_copies,
    prepare_dataset,
    raw_motion,
)
from gesture_robot.model.train_loop import (
    DistributedContext,
    EpochRecord,
    LossFunction,
    StageSettings,
    TensorSource,
    TrainingState,
    fit,
    load_state,
    setup_distributed,
    shutdown_distributed,
    state_path_for,
)
from gesture_robot.model.train_options import TrainOptions
from gesture_robot.motion import Take

log = logging.getLogger(__name__)


@dataclass
class TrainResult:
    """What a run produced: the model file (None after `--stage dae`), plot, stage histories."""

    model_path: Path | None
    loss_plot: Path | None
    histories: dict[str, list[EpochRecord]]
    dataset: PreparedDataset


# ------------------------------------------------------------------------------------- networks and losses
class DenoisingNetwork(nn.Sequential):
    """MotionE then MotionD (the autoencoder's own layers) with dropout on every layer's input.

    The authors' DAE.py applies `tf.nn.dropout(keep_prob)` before each layer's matmul, in the
    encoder and the decoder. State-dict keys are those of `Sequential(motion_e, motion_d)`.
    """

    def __init__(self, autoencoder: MotionAutoencoder, keep_probability: float):
        super().__init__(autoencoder.motion_e, autoencoder.motion_d)
        self.drop_probability = 1.0 - float(keep_probability)

    def forward(self, values: torch.Tensor) -> torch.Tensor:
        for stack in self:
            for layer in stack:
                if isinstance(layer, nn.Linear):
                    values = nn.functional.dropout(values, self.drop_probability, self.training)
                values = layer(values)
        return values


def dae_noise_std(normalised_values: torch.Tensor, fraction: float) -> float:
    """`fraction` x one global std of all normalised training values, + 1e-15 (utils.py `add_noise`;
    learn_dataset_encoding.py takes `np.std(train_data, axis=(0, 1))` of the (frames, D) array)."""
    return fraction * float(normalised_values.double().std(unbiased=False)) + 1e-15


def dae_loss(noise_std: float, max_val: torch.Tensor, weight_decay: float) -> LossFunction:
    """The authors' DAE loss: mean((error * (max_val + 1e-15))^2) + weight_decay * sum(W^2) / 2.

    The error is measured back in skeleton units (utils.py `loss_reconstruction`), so a joint
    with a wide range weighs more than one that barely moves; the L2 term is TF's
    `l2_loss` of every weight matrix (DAE.py). Training input: clean + N(0, noise_std).
    """
    scale = max_val + 1e-15

    def loss(network: nn.Module, batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
        (clean,) = batch
        noisy = clean + torch.randn_like(clean) * noise_std if training else clean
        reconstruction = torch.mean(((network(noisy) - clean) * scale.to(clean.device)) ** 2)
        if not weight_decay:
            return reconstruction
        matrices = [m.weight for m in network.modules() if isinstance(m, nn.Linear)]
        return reconstruction + weight_decay * sum((w**2).sum() for w in matrices) / 2

    return loss


def _regression_loss(network: nn.Module, batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
    windows, targets = batch
    return nn.functional.mse_loss(network(windows), targets)


# ------------------------------------------------------------------------------------- stages
def _stage_settings(options: TrainOptions, stage: str) -> StageSettings:
    if stage == "dae":
        return StageSettings(
            "dae",
            epochs=options.dae_epochs,
            batch_size=options.dae_batch,
            learning_rate=options.dae_learning_rate,
            patience=None,
            stop_above_best=options.dae_stop_above_best,
            seed=options.seed,
            eval_batch_size=4096,
        )
    # An item is `chunk_frames` frames; the batch stays about `speech_batch` frames.
    items = max(1, options.speech_batch // options.chunk_frames)
    return StageSettings(
        stage,
        epochs=options.speech_epochs,
        batch_size=items,
        learning_rate=options.learning_rate,
        patience=options.patience,
        seed=options.seed,
    )


def _speech_sources(
    options: TrainOptions,
    data: PreparedDataset,
    train_targets: torch.Tensor,
    val_targets: torch.Tensor,
    pad_frame: np.ndarray,
) -> tuple[ChunkSource, ChunkSource]:
    def source(takes: Sequence[Take], targets: torch.Tensor) -> ChunkSource:
        windows = WindowSource(
            [t.features for t in takes], targets, options.past_frames, options.future_frames, pad_frame
        )
        return ChunkSource(windows, options.chunk_frames)

    return source(data.training_takes, train_targets), source(data.validation, val_targets)


def fit_normalisation(options: TrainOptions, data: PreparedDataset) -> PoseNormalisation:
    """The DAE's statistics over the training takes (their noisy copies share the motion)."""
    return PoseNormalisation.fit([dae_values(data.train, bool(options.dae_velocities))])


def build_autoencoder(options: TrainOptions, normalisation: PoseNormalisation, n_joints: int) -> MotionAutoencoder:
    torch.manual_seed(options.seed)
    config = MotionAutoencoderConfig(
        n_pose_values=3 * n_joints,
        representation_size=options.resolved_bottleneck(n_joints),
        hidden_width=options.dae_hidden,
        with_velocities=bool(options.dae_velocities),
    )
    autoencoder = MotionAutoencoder(config, normalisation)
    initialise_dae(autoencoder)
    return autoencoder


def initialise_dae(autoencoder: MotionAutoencoder) -> None:
    """The authors' DAE initialisation (DAE.py `_create_variables`): every matrix uniform in
    +-2 sqrt(6 / (inputs + outputs)) (twice Glorot's range), every bias 0."""
    with torch.no_grad():
        for layer in autoencoder.modules():
            if isinstance(layer, nn.Linear):
                limit = 2.0 * (6.0 / (layer.in_features + layer.out_features)) ** 0.5
                layer.weight.uniform_(-limit, limit)
                layer.bias.zero_()


def build_speech_encoder(options: TrainOptions, n_features: int, output_size: int) -> SpeechEncoder:
    torch.manual_seed(options.seed + 1)
    encoder = SpeechEncoder(
        SpeechEncoderConfig(
            n_features=n_features,
            frame_widths=tuple(options.frame_widths or ()),
            gru_units=int(options.gru_units or 0),
            output_size=output_size,
            dropout=options.dropout,
        )
    )
    initialise_speech_encoder(encoder)
    return encoder


def initialise_speech_encoder(encoder: SpeechEncoder) -> None:
    """Keras 2.2.4's defaults, which the authors' train.py trained with: Dense and GRU input
    kernels glorot_uniform, the GRU's recurrent kernel orthogonal, biases zeros (batch norm:
    gamma 1, beta 0, as torch's). The limit sqrt(6 / (in + out)) of a GRU kernel spans its three gates."""
    with torch.no_grad():
        for name, parameter in encoder.named_parameters():
            if "batch_norm" in name:
                continue
            if parameter.ndim == 1:
                parameter.zero_()
            elif name.endswith("recurrent_kernel") or name.split(".")[-1].startswith("weight_hh"):
                nn.init.orthogonal_(parameter)
            else:
                nn.init.xavier_uniform_(parameter)


def _dae_options(options: TrainOptions, autoencoder: MotionAutoencoder, extra: dict[str, Any]) -> dict[str, Any]:
    """Settings a saved DAE state is only valid for (checked on --resume and by --stage speech)."""
    return {
        **extra,
        "bottleneck": autoencoder.config.representation_size,
        "dae_hidden": options.dae_hidden,
        "dae_velocities": autoencoder.config.with_velocities,
        "noise_fraction": options.noise_fraction,
        "dae_keep_probability": options.dae_keep_probability,
        "dae_weight_decay": options.dae_weight_decay,
    }


def train_dae(
    options: TrainOptions,
    data: PreparedDataset,
    autoencoder: MotionAutoencoder,
    context: DistributedContext,
    extra: dict[str, Any],
) -> TrainingState:
    """Fit MotionE + MotionD to denoise normalised training frames; best weights end up loaded."""
    norm = autoencoder.normalisation
    velocities = autoencoder.config.with_velocities
    with torch.no_grad():
        train_values = norm.normalise(torch.from_numpy(dae_values(data.train, velocities)))
        val_values = norm.normalise(torch.from_numpy(dae_values(data.validation, velocities)))
    noise_std = dae_noise_std(train_values, options.noise_fraction)
    network = DenoisingNetwork(autoencoder, options.dae_keep_probability)
    return fit(
        network,
        dae_loss(noise_std, norm.max_val, options.dae_weight_decay),
        TensorSource(train_values),
        TensorSource(val_values),
        _stage_settings(options, "dae"),
        context,
        state_path_for(options.output, "dae"),
        resume=options.resume,
        extra_options=_dae_options(options, autoencoder, extra),
        progress=options.progress,
    )


def _encoded(autoencoder: MotionAutoencoder, takes: Sequence[Take]) -> torch.Tensor:
    with torch.no_grad():
        values = torch.from_numpy(dae_values(takes, autoencoder.config.with_velocities))
        return autoencoder.encode(values).float()


def train_speech(
    options: TrainOptions,
    data: PreparedDataset,
    autoencoder: MotionAutoencoder,
    encoder: SpeechEncoder,
    pad_frame: np.ndarray,
    context: DistributedContext,
    extra: dict[str, Any],
) -> TrainingState:
    """Fit SpeechE to the frozen MotionE's representation of each frame's pose."""
    autoencoder.eval()
    representations = _encoded(autoencoder, data.training_takes), _encoded(autoencoder, data.validation)
    sources = _speech_sources(options, data, *representations, pad_frame)
    extra_options = {**extra, "dae_fingerprint": _weights_fingerprint(autoencoder)}
    return _fit_chunked(options, "speech", encoder, sources, context, extra_options)


def train_baseline(
    options: TrainOptions,
    data: PreparedDataset,
    encoder: SpeechEncoder,
    pad_frame: np.ndarray,
    context: DistributedContext,
    extra: dict[str, Any],
) -> TrainingState:
    """Fit the speech encoder straight to the raw pose + velocity (J * 6 values, skeleton units)."""
    raw = torch.from_numpy(raw_motion(data.training_takes)), torch.from_numpy(raw_motion(data.validation))
    sources = _speech_sources(options, data, *raw, pad_frame)
    return _fit_chunked(options, "baseline", encoder, sources, context, {**extra, "target": "raw"})


def _fit_chunked(
    options: TrainOptions,
    stage: str,
    encoder: SpeechEncoder,
    sources: tuple[ChunkSource, ChunkSource],
    context: DistributedContext,
    extra: dict[str, Any],
) -> TrainingState:
    """SpeechE's and the baseline's one training loop: `encoder` fitted to the (train, validation)
    chunks' targets through its chunked runner, with its stage's settings and state file."""
    network = ChunkedSpeechEncoder(encoder, options.past_frames + 1 + options.future_frames)
    (train, val), settings, path = sources, _stage_settings(options, stage), state_path_for(options.output, stage)
    return fit(network, _regression_loss, train, val, settings, context, path, options.resume, extra, options.progress)


def _weights_fingerprint(module: nn.Module) -> str:
    """A short digest of a module's weights: SpeechE's state is only valid for one MotionE."""
    digest = hashlib.sha256()
    for name, tensor in sorted(module.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()[:16]


def _restore_finished_dae(options: TrainOptions, autoencoder: MotionAutoencoder) -> TrainingState:
    path = state_path_for(options.output, "dae")
    if not path.exists():
        raise GestureRobotError(
            f"--stage speech needs a trained DAE, but {path} does not exist; run "
            f"`gesture-robot train ... --stage dae -o {options.output}` first (or --stage all)"
        )
    state = load_state(path)
    if not state.finished or not state.best_state:
        raise CheckpointError(f"{path}: the DAE stage did not finish; continue it with --stage dae --resume")
    network = DenoisingNetwork(autoencoder, options.dae_keep_probability)
    try:
        network.load_state_dict(state.best_state)
    except RuntimeError as exc:
        raise CheckpointError(
            f"{path}: the saved DAE does not fit these settings ({exc}); use the same "
            "--preset, --bottleneck, --dae-velocities / --dae-positions, --end-sites and "
            "dataset, or train the DAE again"
        ) from None
    return state


# ------------------------------------------------------------------------------------- whole run
def _base_extra(options: TrainOptions, data: PreparedDataset) -> dict[str, Any]:
    return {
        "dataset": data.fingerprint(),
        "recipe": options.recipe,
        "past_frames": options.past_frames,
        "future_frames": options.future_frames,
        "frame_widths": list(options.frame_widths or ()),
        "gru_units": options.gru_units,
        "dropout": options.dropout,
        "chunk_frames": options.chunk_frames,
        "augment": options.augment,
        "audio_copies": list(options.audio_copies),
        "pad": "room_noise",
        "end_sites": options.end_sites,
    }


def _skeleton(options: TrainOptions, data: PreparedDataset) -> Skeleton:
    name = options.skeleton_name or f"{data.source.name}{len(data.joint_names)}"
    return Skeleton(
        name=name, joint_names=data.joint_names, units=options.units, up_axis=options.up_axis, facing=options.facing
    )


def _trained_model(
    options: TrainOptions,
    data: PreparedDataset,
    recipe: Any,
    encoder: SpeechEncoder,
    pad_frame: np.ndarray,
    **kind: Any,
) -> GestureModel:
    """The model a stage trained: its encoder (on the CPU) with the corpus's skeleton, rate and the
    options' windows; `kind` is what tells the kinds apart (a DAE, or the baseline's normalisation)."""
    return GestureModel(
        encoder.cpu(),
        recipe=recipe,
        skeleton=_skeleton(options, data),
        past_frames=options.past_frames,
        future_frames=options.future_frames,
        pad_frame=pad_frame,
        fps=data.fps,
        **kind,
    )


def _provenance(
    options: TrainOptions,
    data: PreparedDataset,
    histories: dict[str, list[EpochRecord]],
    states: dict[str, TrainingState],
) -> dict[str, Any]:
    from gesture_robot import __version__
    from gesture_robot.retarget.neutral import PROVENANCE_KEY
    from gesture_robot.retarget.neutral_fit import training_neutral

    frames = sum(t.n_frames for t in data.train)
    neutral = training_neutral(data.joint_names, [t.positions for t in data.train], data.source.name)
    return {
        "made_by": f"gesture-robot {__version__} train",
        "dataset": str(data.source),
        "dataset_fingerprint": data.fingerprint(),
        "split": data.split.to_dict(),
        "train_frames": frames,
        # The skeleton's neutral from the motion the model imitates: its retargeter's (`Retargeter.for_model`).
        **({PROVENANCE_KEY: neutral} if neutral is not None else {}),
        "seed": options.seed,
        "stages": {
            name: {"epochs": s.epochs_done, "best_epoch": s.best_epoch, "best_val_loss": s.best_val_loss}
            for name, s in states.items()
        },
        "options": {
            k: (str(v) if isinstance(v, Path) else v)
            for k, v in asdict(options).items()
            if k not in ("extra_provenance", "progress", "resume", "device")
        },
        "trained_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        **options.extra_provenance,
    }


def loss_plot_path(model_path: Path) -> Path:
    return model_path.with_name(f"{model_path.stem}.losses.png")


def train(options: TrainOptions, data: PreparedDataset | None = None) -> TrainResult:
    """Run the stages `options.stage` asks for and write the model (see module docstring)."""
    from gesture_robot.audio import RECIPES

    options = options.with_preset()
    options.check()
    if options.threads > 0:
        torch.set_num_threads(options.threads)
    if options.recipe not in RECIPES:
        raise GestureRobotError(f"--recipe {options.recipe!r} is not known; choose one of {', '.join(RECIPES)}")
    recipe = RECIPES[options.recipe]
    _check_saved_states(options)
    context = setup_distributed(options.device)
    try:
        if data is None:
            data = prepare_dataset(
                options.dataset,
                recipe,
                options.split,
                seed=options.seed,
                progress=options.progress and context.is_main,
                parts=("train", "validation"),
                include_end_sites=options.end_sites,
            )
        if options.stage != "dae" and not data.augmented:
            progress = options.progress and context.is_main
            if options.augment:
                data.augmented = noisy_copies(data.train, data.split.train, recipe, options.seed, progress=progress)
            data.augmented += damaged_copies(data.train, data.split.train, recipe, options.audio_copies, progress)
        return _run_stages(options, data, recipe, context)
    finally:
        shutdown_distributed(context)


def _check_saved_states(options: TrainOptions) -> None:
    """Refuse a corrupt state or a missing DAE before the (slow) dataset is loaded."""
    stages = {"all": ("dae", "speech"), "dae": ("dae",), "speech": ("speech",), "baseline": ("baseline",)}
    if options.resume:
        for stage in stages[options.stage]:
            path = state_path_for(options.output, stage)
            if path.exists():
                load_state(path)
    if options.stage == "speech":
        dae_path = state_path_for(options.output, "dae")
        if not dae_path.exists():
            raise GestureRobotError(
                f"--stage speech needs a trained DAE, but {dae_path} does not exist; run "
                f"`gesture-robot train ... --stage dae -o {options.output}` first (or --stage all)"
            )
        if not load_state(dae_path).finished:
            raise CheckpointError(f"{dae_path}: the DAE stage did not finish; continue it with --stage dae --resume")


def _run_stages(options: TrainOptions, data: PreparedDataset, recipe: Any, context: DistributedContext) -> TrainResult:
    log.info(
        "training on %d + %d takes (%d + %d frames) of %s, %d joints, on %s x %d",
        len(data.train),
        len(data.validation),
        sum(t.n_frames for t in data.train),
        sum(t.n_frames for t in data.validation),
        data.source,
        len(data.joint_names),
        context.device,
        context.world_size,
    )
    options.output.parent.mkdir(parents=True, exist_ok=True)
    extra = _base_extra(options, data)
    pad_frame = room_noise_pad_frame(recipe)
    states: dict[str, TrainingState] = {}
    model: GestureModel | None = None
    n_pose = 3 * len(data.joint_names)
    if options.stage == "baseline":
        encoder = build_speech_encoder(options, int(recipe.n_features), 2 * n_pose)
        states["baseline"] = train_baseline(options, data, encoder, pad_frame, context, extra)
        model = _trained_model(
            options, data, recipe, encoder, pad_frame, normalisation=PoseNormalisation.identity(n_pose)
        )
    else:
        autoencoder = build_autoencoder(options, fit_normalisation(options, data), len(data.joint_names))
        if options.stage in ("all", "dae"):
            states["dae"] = train_dae(options, data, autoencoder, context, extra)
        else:
            states["dae"] = _restore_finished_dae(options, autoencoder)
        autoencoder.cpu()
        if options.stage in ("all", "speech"):
            encoder = build_speech_encoder(options, int(recipe.n_features), autoencoder.config.representation_size)
            states["speech"] = train_speech(options, data, autoencoder, encoder, pad_frame, context, extra)
            model = _trained_model(options, data, recipe, encoder, pad_frame, motion_autoencoder=autoencoder)
    histories = {name: state.history for name, state in states.items()}
    plot = loss_plot_path(options.output)
    if context.is_main:
        if model is not None:
            model.provenance = _provenance(options, data, histories, states)
            if model.kind == "baseline":  # raw targets: no normalisation holds the mean pose
                model.provenance["mean_pose"] = np.concatenate([t.positions for t in data.train]).mean(axis=0).tolist()
            model.save(options.output)
            log.info("saved %s model %s", model.kind, options.output)
        save_loss_plot(histories, plot)
    context.barrier()
    return TrainResult(
        model_path=options.output if model is not None else None, loss_plot=plot, histories=histories, dataset=data
    )


def save_loss_plot(histories: dict[str, list[EpochRecord]], path: Path) -> Path:
    """Training and validation loss per epoch, one panel per stage, log scale (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stages = [name for name, history in histories.items() if history]
    figure, axes = plt.subplots(1, max(len(stages), 1), figsize=(5.5 * max(len(stages), 1), 4), squeeze=False)
    for axis, name in zip(axes[0], stages):
        history = histories[name]
        epochs = [r.epoch for r in history]
        axis.plot(epochs, [r.train_loss for r in history], "o-", label="training")
        axis.plot(epochs, [r.val_loss for r in history], "s-", label="validation")
        best = min(history, key=lambda r: r.val_loss)
        axis.axvline(best.epoch, color="grey", linestyle=":", label=f"best (epoch {best.epoch})")
        axis.set_yscale("log")
        axis.set_title({"dae": "DAE (MotionE + MotionD)", "speech": "SpeechE", "baseline": "baseline"}.get(name, name))
        axis.set_xlabel("epoch")
        axis.set_ylabel("MSE (DAE, baseline: skeleton units²)" if name != "speech" else "MSE (representation)")
        axis.grid(True, alpha=0.3)
        axis.legend()
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path
