"""Training the paper's models on a dataset of speech + motion capture (issue 3).

Stages (Kucherenko et al., IVA 2019, Sec. 2.3-2.4 and 4):
- `dae`: the denoising motion autoencoder (MotionE + MotionD) on normalised poses, with
  Gaussian input noise of std 0.05 x each dimension's std; Adam 1e-3, batch 128, 20 epochs.
- `speech`: SpeechE maps speech context windows to MotionE's representation of the pose at the
  window's centre, with MotionE frozen; Adam 1e-3, batch 2048, up to 120 epochs.
- `all`: `dae` then `speech`; the model file is SpeechE + MotionD.
- `baseline`: the speech encoder maps windows straight to the normalised pose + velocity.

Every stage stops early on validation loss, keeps its best weights and saves a resumable
state after each epoch (`training_state.py`). The model file is written at the end (atomically)
together with a loss-curve PNG beside it.
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch import nn

from gesture_robot.errors import CheckpointError, GestureRobotError
from gesture_robot.model.chunked import ChunkedSpeechEncoder
from gesture_robot.model.autoencoder import MotionAutoencoder, MotionAutoencoderConfig, PoseNormalisation
from gesture_robot.model.ddp import DistributedContext, setup_distributed, shutdown_distributed
from gesture_robot.model.gesture_model import GestureModel, Skeleton
from gesture_robot.model.speech_encoder import SpeechEncoder, SpeechEncoderConfig
from gesture_robot.model.train_loop import LossFunction, StageSettings, TensorSource, fit
from gesture_robot.model.training_data import (
    ChunkSource,
    PreparedDataset,
    WindowSource,
    fit_motion_normalizer,
    flat_positions,
    normalised_motion,
    prepare_dataset,
    silence_pad_frame,
)
from gesture_robot.model.training_state import EpochRecord, TrainingState, load_state, state_path_for

log = logging.getLogger(__name__)

STAGES = ("all", "dae", "speech", "baseline")
#: The paper's DAE input noise: std 0.05 x each dimension's std (Sec. 4.1).
DAE_NOISE_FRACTION = 0.05


@dataclass
class TrainOptions:
    """Everything `gesture-robot train` can set. Defaults are the paper's (Sec. 4.1)."""

    dataset: Path
    output: Path
    stage: str = "all"
    recipe: str = "mfcc+prosody"
    past_frames: int = 30
    future_frames: int = 30
    bottleneck: int = 325                 # the paper's representation width
    dae_hidden: int | None = None         # one hidden layer each side of the bottleneck, or none
    dae_epochs: int = 20
    speech_epochs: int = 120
    dae_batch: int = 128
    speech_batch: int = 2048
    learning_rate: float = 1e-3
    patience: int = 10
    noise_fraction: float = DAE_NOISE_FRACTION
    frame_widths: tuple[int, ...] = (256, 256)
    gru_units: int = 128
    dropout: float = 0.1
    chunk_frames: int = 32                # >1: SpeechE batches of runs of frames (chunked.py); 1: windows
    threads: int = 0                      # torch CPU threads, 0 = torch's default
    split: tuple[float, float, float] = (0.9, 0.05, 0.05)
    seed: int = 0
    resume: bool = False
    device: str = "auto"
    progress: bool = True
    skeleton_name: str = ""
    units: str = "cm"
    up_axis: str = "+y"
    facing: str = "-z"
    extra_provenance: dict[str, Any] = field(default_factory=dict)

    def check(self) -> None:
        if self.stage not in STAGES:
            raise GestureRobotError(f"--stage must be one of {', '.join(STAGES)}, not {self.stage!r}")
        for name in ("past_frames", "future_frames"):
            if getattr(self, name) < 0:
                raise GestureRobotError(f"--{name.replace('_', '-')} must be 0 or more, got {getattr(self, name)}")
        for name in ("bottleneck", "dae_epochs", "speech_epochs", "dae_batch", "speech_batch", "patience",
                     "gru_units", "chunk_frames"):
            if getattr(self, name) < 1:
                raise GestureRobotError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")
        if not self.learning_rate > 0 or not 0 <= self.noise_fraction < 10 or not 0 <= self.dropout < 1:
            raise GestureRobotError("--learning-rate must be > 0, --noise between 0 and 10, --dropout in [0, 1)")


@dataclass
class TrainResult:
    """What a run produced: the model file (None after `--stage dae`), plot, stage histories."""

    model_path: Path | None
    loss_plot: Path | None
    histories: dict[str, list[EpochRecord]]
    dataset: PreparedDataset


# ------------------------------------------------------------------------------------- losses
def _dae_loss(noise_std: torch.Tensor) -> LossFunction:
    def loss(network: nn.Module, batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
        (clean,) = batch
        noisy = clean + torch.randn_like(clean) * noise_std.to(clean.device) if training else clean
        return nn.functional.mse_loss(network(noisy), clean)
    return loss


def _regression_loss(network: nn.Module, batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
    windows, targets = batch
    return nn.functional.mse_loss(network(windows), targets)


# ------------------------------------------------------------------------------------- stages
def _stage_settings(options: TrainOptions, stage: str) -> StageSettings:
    if stage == "dae":
        return StageSettings("dae", epochs=options.dae_epochs, batch_size=options.dae_batch,
                             learning_rate=options.learning_rate, patience=options.patience, seed=options.seed,
                             eval_batch_size=4096)
    # With chunks an item is `chunk_frames` frames; the batch stays about `speech_batch` frames.
    items = max(1, options.speech_batch // options.chunk_frames)
    return StageSettings(stage, epochs=options.speech_epochs, batch_size=items,
                         learning_rate=options.learning_rate, patience=options.patience, seed=options.seed)


def _speech_sources(options: TrainOptions, data: PreparedDataset, train_targets: torch.Tensor,
                    val_targets: torch.Tensor, pad_frame: np.ndarray) -> tuple[Any, Any]:
    """Window sources (one item per frame) or chunk sources (one item per run of frames)."""
    def source(takes: Sequence, targets: torch.Tensor) -> Any:
        features = [t.features for t in takes]
        if options.chunk_frames > 1:
            return ChunkSource(features, targets, options.past_frames, options.future_frames, pad_frame,
                               options.chunk_frames)
        return WindowSource(features, targets, options.past_frames, options.future_frames, pad_frame)
    return source(data.train, train_targets), source(data.validation, val_targets)


def _trainable_encoder(options: TrainOptions, encoder: SpeechEncoder) -> nn.Module:
    if options.chunk_frames > 1:
        return ChunkedSpeechEncoder(encoder, options.past_frames + 1 + options.future_frames)
    return encoder


def _pose_normalisation(options: TrainOptions, data: PreparedDataset) -> tuple[PoseNormalisation, Any]:
    normalizer = fit_motion_normalizer(data.train)
    n_pose = 3 * len(data.joint_names)
    return PoseNormalisation(normalizer.mean[:n_pose], normalizer.max_abs[:n_pose]), normalizer


def build_autoencoder(options: TrainOptions, normalisation: PoseNormalisation) -> MotionAutoencoder:
    torch.manual_seed(options.seed)
    config = MotionAutoencoderConfig(n_pose_values=normalisation.n_values, representation_size=options.bottleneck,
                                     hidden_width=options.dae_hidden)
    return MotionAutoencoder(config, normalisation)


def build_speech_encoder(options: TrainOptions, n_features: int, output_size: int) -> SpeechEncoder:
    torch.manual_seed(options.seed + 1)
    return SpeechEncoder(SpeechEncoderConfig(n_features=n_features, frame_widths=tuple(options.frame_widths),
                                             gru_units=options.gru_units, output_size=output_size,
                                             dropout=options.dropout))


def train_dae(options: TrainOptions, data: PreparedDataset, autoencoder: MotionAutoencoder,
              context: DistributedContext, extra: dict[str, Any]) -> TrainingState:
    """Fit MotionE + MotionD to denoise normalised training poses; best weights end up loaded."""
    norm = autoencoder.normalisation
    with torch.no_grad():
        train_poses = norm.normalise(torch.from_numpy(flat_positions(data.train)))
        val_poses = norm.normalise(torch.from_numpy(flat_positions(data.validation)))
    noise_std = options.noise_fraction * train_poses.std(dim=0)
    network = nn.Sequential(autoencoder.motion_e, autoencoder.motion_d)   # shares the weights
    return fit(network, _dae_loss(noise_std), TensorSource(train_poses), TensorSource(val_poses),
               _stage_settings(options, "dae"), context, state_path_for(options.output, "dae"),
               resume=options.resume, extra_options={**extra, "bottleneck": options.bottleneck,
                                                     "dae_hidden": options.dae_hidden,
                                                     "noise_fraction": options.noise_fraction},
               progress=options.progress)


def _encoded(autoencoder: MotionAutoencoder, takes: Sequence) -> torch.Tensor:
    with torch.no_grad():
        return autoencoder.encode(torch.from_numpy(flat_positions(takes))).float()


def train_speech(options: TrainOptions, data: PreparedDataset, autoencoder: MotionAutoencoder,
                 encoder: SpeechEncoder, pad_frame: np.ndarray, context: DistributedContext,
                 extra: dict[str, Any]) -> TrainingState:
    """Fit SpeechE to the frozen MotionE's representation of each frame's pose."""
    autoencoder.eval()
    train, val = _speech_sources(options, data, _encoded(autoencoder, data.train),
                                 _encoded(autoencoder, data.validation), pad_frame)
    return fit(_trainable_encoder(options, encoder), _regression_loss, train, val, _stage_settings(options, "speech"),
               context, state_path_for(options.output, "speech"), resume=options.resume,
               extra_options={**extra, "dae_fingerprint": _weights_fingerprint(autoencoder)}, progress=options.progress)


def train_baseline(options: TrainOptions, data: PreparedDataset, normalizer: Any, encoder: SpeechEncoder,
                   pad_frame: np.ndarray, context: DistributedContext, extra: dict[str, Any]) -> TrainingState:
    """Fit the speech encoder straight to the normalised pose + velocity (J * 6 values)."""
    train, val = _speech_sources(options, data, torch.from_numpy(normalised_motion(data.train, normalizer)),
                                 torch.from_numpy(normalised_motion(data.validation, normalizer)), pad_frame)
    return fit(_trainable_encoder(options, encoder), _regression_loss, train, val,
               _stage_settings(options, "baseline"), context, state_path_for(options.output, "baseline"),
               resume=options.resume, extra_options=extra, progress=options.progress)


def _weights_fingerprint(module: nn.Module) -> str:
    """A short digest of a module's weights: SpeechE's state is only valid for one MotionE."""
    import hashlib

    digest = hashlib.sha256()
    for name, tensor in sorted(module.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()[:16]


def _restore_finished_dae(options: TrainOptions, autoencoder: MotionAutoencoder) -> TrainingState:
    path = state_path_for(options.output, "dae")
    if not path.exists():
        raise GestureRobotError(f"--stage speech needs a trained DAE, but {path} does not exist; run "
                                f"`gesture-robot train ... --stage dae -o {options.output}` first (or --stage all)")
    state = load_state(path)
    if not state.finished or not state.best_state:
        raise CheckpointError(f"{path}: the DAE stage did not finish; continue it with --stage dae --resume")
    network = nn.Sequential(autoencoder.motion_e, autoencoder.motion_d)
    try:
        network.load_state_dict(state.best_state)
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: the saved DAE does not fit these settings ({exc}); use the same "
                              "--bottleneck and dataset, or train the DAE again") from None
    return state


# ------------------------------------------------------------------------------------- whole run
def _base_extra(options: TrainOptions, data: PreparedDataset) -> dict[str, Any]:
    return {"dataset": data.fingerprint(), "recipe": options.recipe, "past_frames": options.past_frames,
            "future_frames": options.future_frames, "frame_widths": list(options.frame_widths),
            "gru_units": options.gru_units, "dropout": options.dropout, "chunk_frames": options.chunk_frames}


def _skeleton(options: TrainOptions, data: PreparedDataset) -> Skeleton:
    name = options.skeleton_name or f"{data.source.name}{len(data.joint_names)}"
    return Skeleton(name=name, joint_names=data.joint_names, units=options.units, up_axis=options.up_axis,
                    facing=options.facing)


def _provenance(options: TrainOptions, data: PreparedDataset, histories: dict[str, list[EpochRecord]],
                states: dict[str, TrainingState]) -> dict[str, Any]:
    from gesture_robot import __version__

    return {
        "made_by": f"gesture-robot {__version__} train", "dataset": str(data.source),
        "dataset_fingerprint": data.fingerprint(), "split": data.split.to_dict(),
        "train_frames": sum(t.n_frames for t in data.train), "seed": options.seed,
        "stages": {name: {"epochs": s.epochs_done, "best_epoch": s.best_epoch,
                          "best_val_loss": s.best_val_loss} for name, s in states.items()},
        "options": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(options).items()
                    if k not in ("extra_provenance", "progress", "resume", "device")},
        "trained_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **options.extra_provenance,
    }


def loss_plot_path(model_path: Path) -> Path:
    return model_path.with_name(f"{model_path.stem}.losses.png")


def train(options: TrainOptions, data: PreparedDataset | None = None) -> TrainResult:
    """Run the stages `options.stage` asks for and write the model (see module docstring)."""
    from gesture_robot.audio import RECIPES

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
            data = prepare_dataset(options.dataset, recipe, options.split, seed=options.seed,
                                   progress=options.progress and context.is_main, parts=("train", "validation"))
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
            raise GestureRobotError(f"--stage speech needs a trained DAE, but {dae_path} does not exist; run "
                                    f"`gesture-robot train ... --stage dae -o {options.output}` first (or --stage all)")
        if not load_state(dae_path).finished:
            raise CheckpointError(f"{dae_path}: the DAE stage did not finish; continue it with --stage dae --resume")


def _run_stages(options: TrainOptions, data: PreparedDataset, recipe: Any, context: DistributedContext) -> TrainResult:
    log.info("training on %d + %d takes (%d + %d frames) of %s, %d joints, on %s x %d",
             len(data.train), len(data.validation), sum(t.n_frames for t in data.train),
             sum(t.n_frames for t in data.validation), data.source, len(data.joint_names), context.device,
             context.world_size)
    options.output.parent.mkdir(parents=True, exist_ok=True)
    extra = _base_extra(options, data)
    normalisation, normalizer = _pose_normalisation(options, data)
    pad_frame = silence_pad_frame(recipe, [t.features for t in data.train])
    states: dict[str, TrainingState] = {}
    model: GestureModel | None = None
    if options.stage == "baseline":
        encoder = build_speech_encoder(options, int(recipe.n_features), 2 * normalisation.n_values)
        states["baseline"] = train_baseline(options, data, normalizer, encoder, pad_frame, context, extra)
        model = GestureModel(encoder.cpu(), recipe=recipe, skeleton=_skeleton(options, data),
                             past_frames=options.past_frames, future_frames=options.future_frames,
                             pad_frame=pad_frame, normalisation=normalisation, fps=data.fps)
    else:
        autoencoder = build_autoencoder(options, normalisation)
        if options.stage in ("all", "dae"):
            states["dae"] = train_dae(options, data, autoencoder, context, extra)
        else:
            states["dae"] = _restore_finished_dae(options, autoencoder)
        autoencoder.cpu()
        if options.stage in ("all", "speech"):
            encoder = build_speech_encoder(options, int(recipe.n_features), options.bottleneck)
            states["speech"] = train_speech(options, data, autoencoder, encoder, pad_frame, context, extra)
            model = GestureModel(encoder.cpu(), recipe=recipe, skeleton=_skeleton(options, data),
                                 past_frames=options.past_frames, future_frames=options.future_frames,
                                 pad_frame=pad_frame, motion_autoencoder=autoencoder, fps=data.fps)
    histories = {name: state.history for name, state in states.items()}
    plot = loss_plot_path(options.output)
    if context.is_main:
        if model is not None:
            model.provenance = _provenance(options, data, histories, states)
            model.save(options.output)
            log.info("saved %s model %s", model.kind, options.output)
        save_loss_plot(histories, plot)
    context.barrier()
    return TrainResult(model_path=options.output if model is not None else None, loss_plot=plot,
                       histories=histories, dataset=data)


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
        axis.set_title({"dae": "DAE (MotionE + MotionD)", "speech": "SpeechE",
                        "baseline": "baseline"}.get(name, name))
        axis.set_xlabel("epoch")
        axis.set_ylabel("MSE (normalised units)")
        axis.grid(True, alpha=0.3)
        axis.legend()
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path
