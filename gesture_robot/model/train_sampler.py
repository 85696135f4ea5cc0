"""`gesture-robot train --stage sampler`: fit the sampler (`sampling.py`) onto a trained model.

The SpeechE + MotionD model stays frozen. For every frame of the training takes the stage
computes SpeechE's encoding h_t and regression z~_t (the same context windows, so the same
lookahead) and MotionE's representation z_t of the true pose, and fits the mixture density
model by maximum likelihood: minimise -log p(z_t | h_t, z~_t, z_{t-1}, z_{t-2}) with the true
previous frames as history (teacher forcing). Drawing from the model feeds back its own draws,
which drift from the true ones, so the history is given Gaussian noise during training
(`history_noise`, chosen; a common remedy for exposure bias, e.g. Fragkiadaki et al. 2015 for
motion). The first frames of a take start their history at z~_0, as inference does. Adam,
early stopping on validation NLL, a resumable state beside the model (MODEL.sampler.state), as
every stage (`train_loop.fit`). `--keep-weights` fits nothing: it writes the base model with its
trained sampler and new drawing settings (`set_drawing_settings`), as the shipped model's were set.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Collection, Sequence

import numpy as np
import torch
from torch import nn

from gesture_robot.errors import GestureRobotError
from gesture_robot.model.gesture_model import GestureModel
from gesture_robot.model.sampler import GestureSampler, negative_log_likelihood
from gesture_robot.model.sampling import REPRESENTATION_LIMIT, SETTINGS, SamplerConfig
from gesture_robot.model.train_data import dae_values, damaged_copies, prepare_dataset
from gesture_robot.model.train_loop import EpochRecord, TensorSource, fit_stage
from gesture_robot.model.train_options import SamplerTrainOptions
from gesture_robot.motion import Take
from gesture_robot.paths import resolve_model
from gesture_robot.ranges import sampler_setting_problem

log = logging.getLogger(__name__)

STAGE = "sampler"


@dataclass
class SamplerTrainResult:
    model_path: Path
    history: list[EpochRecord] = field(default_factory=list)
    best_validation_nll: float = float("nan")
    regression_validation_nll: float = float("nan")


def _frames(model: GestureModel, takes: Sequence[Take]) -> tuple[torch.Tensor, ...]:
    """Per frame of all takes: encoding h, regression z~, previous z, the one before, target z."""
    rows: list[list[np.ndarray]] = [[], [], [], [], []]
    autoencoder = model.motion_autoencoder
    assert autoencoder is not None
    for take in takes:
        encodings, regression = model.predict_speech_encodings(take.features)
        with torch.no_grad():
            target = autoencoder.encode(
                torch.from_numpy(dae_values([take], autoencoder.config.with_velocities))
            ).numpy()
        start = np.clip(regression[:1], -REPRESENTATION_LIMIT, REPRESENTATION_LIMIT)
        previous = np.concatenate([start, target[:-1]])
        before_previous = np.concatenate([start, start, target[:-2]])[: len(target)]
        for column, values in zip(rows, (encodings, regression, previous, before_previous, target)):
            column.append(values.astype(np.float32))
    return tuple(torch.from_numpy(np.concatenate(column)) for column in rows)


def _loss(
    config: SamplerConfig, history_noise: float
) -> Callable[[nn.Module, tuple[torch.Tensor, ...], bool], torch.Tensor]:
    def loss(network: nn.Module, batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
        encoding, regression, previous, before_previous, target = batch
        if training and history_noise > 0:
            previous = previous + history_noise * torch.randn_like(previous)
            before_previous = before_previous + history_noise * torch.randn_like(before_previous)
        inputs = torch.cat([encoding, regression, previous, previous - before_previous], dim=1)
        return negative_log_likelihood(network(inputs), previous, target, config)

    return loss


def _regression_nll(frames: tuple[torch.Tensor, ...]) -> float:
    """NLL per frame of the regression read as a Gaussian around z~ with the residuals' own
    per-dimension variance: the number the sampler must beat to describe the motion better."""
    _, regression, _, _, target = frames
    residual = (target - regression).double()
    variance = residual.var(dim=0, unbiased=False).clamp_min(1e-12)
    nll = 0.5 * (residual**2 / variance + torch.log(2 * torch.pi * variance)).sum(dim=1)
    return float(nll.mean())


def check_settings(options: SamplerTrainOptions, names: Collection[str]) -> None:
    """One line naming the flag and its range for a drawing setting outside it, before any file is read."""
    for name in names:
        problem = sampler_setting_problem(name, getattr(options, name))
        if problem is not None:
            raise GestureRobotError(f"--{name.replace('_', '-')} {problem}")


def _base_model(options: SamplerTrainOptions) -> tuple[Path, GestureModel]:
    """The trained SpeechE + MotionD model the stage starts from: --base-model (a file or, as --model
    takes it, a shipped model's name), else -o."""
    if options.base_model is not None:
        base = resolve_model(options.base_model)  # a CheckpointError naming the shipped models
    else:
        base = Path(options.output)
    if not base.is_file():
        raise GestureRobotError(
            f"--stage sampler needs a trained SpeechE + MotionD model, but {base} does not exist; "
            f"train one first (gesture-robot train DATASET -o {base}) or give --base-model"
        )
    model = GestureModel.load(base)
    if model.motion_autoencoder is None:
        raise GestureRobotError(
            f"{base}: a sampler draws MotionE's representation; this is a baseline model "
            "(train SpeechE + MotionD with --stage all)"
        )
    return base, model


def set_drawing_settings(options: SamplerTrainOptions, given: Collection[str]) -> Path:
    """`--keep-weights`: the base model with its trained sampler's weights, and the drawing settings
    named in `given` (a subset of `SETTINGS`) set from `options`, the others as the file has them.

    Why: these settings act only when drawing (`sampling.py`), so choosing them needs no refit; a
    refit would change the weights as well and mix two changes in one comparison. The provenance
    keeps the training record and says which settings were set afterwards."""
    unknown = sorted(set(given) - set(SETTINGS))
    if unknown:
        raise GestureRobotError(f"--keep-weights sets only drawing settings ({', '.join(SETTINGS)}), not {unknown}")
    check_settings(options, given)
    base, model = _base_model(options)
    if model.sampler is None:
        raise GestureRobotError(
            f"{base}: --keep-weights needs a model with a trained sampler; fit one first "
            f"(gesture-robot train DATASET -o {base} --stage sampler)"
        )
    changes = {name: float(getattr(options, name)) for name in SETTINGS if name in given}
    model.sampler.config = SamplerConfig.from_dict({**model.sampler.config.to_dict(), **changes})
    record = dict(model.provenance.get("sampler") or {})
    record.update(changes)
    record["settings_set_after_training"] = sorted({*record.get("settings_set_after_training", ()), *changes})
    model.provenance = {**model.provenance, "sampler": record}
    return model.save(options.output)


def train_sampler(options: SamplerTrainOptions) -> SamplerTrainResult:
    """Fit a sampler onto the base model and write the model with it to `options.output`."""
    check_settings(options, SETTINGS)
    if options.components < 1:
        raise GestureRobotError(f"--mixtures must be at least 1, got {options.components}")
    base, model = _base_model(options)
    if options.threads > 0:
        torch.set_num_threads(options.threads)
    torch.manual_seed(options.seed)
    model.sampling = None  # a model that already has a sampler: condition on its regression, replace it
    data = prepare_dataset(
        options.dataset,
        model.recipe,
        options.split,
        seed=options.seed,
        progress=options.progress,
        parts=("train", "validation"),
    )
    if tuple(data.joint_names) != tuple(model.joint_names):
        raise GestureRobotError(
            f"{options.dataset}: its skeleton ({len(data.joint_names)} joints) is not the "
            f"model's ({model.n_joints}); train the sampler on the model's own data"
        )
    damaged = damaged_copies(data.train, data.split.train, model.recipe, options.audio_copies, options.progress)
    train_frames, validation_frames = _frames(model, data.train + damaged), _frames(model, data.validation)
    encoder = model.speech_encoder.config
    config = SamplerConfig(
        encoding_size=encoder.gru_units,
        representation_size=encoder.output_size,
        hidden_widths=tuple(options.hidden_widths),
        components=options.components,
        smoothing=options.smoothing,
        spread=options.spread,
        persistence=options.persistence,
        persistence_min_weight=options.persistence_min_weight,
    )
    network = GestureSampler(config)
    sources = (TensorSource(*train_frames), TensorSource(*validation_frames))
    extra = {"sampler": config.to_dict(), "history_noise": options.history_noise, "base_model": str(base)}
    state = fit_stage(STAGE, options, network, _loss(config, options.history_noise), sources, options.resume, extra)
    network = network.cpu().eval()
    regression_nll = _regression_nll(validation_frames)
    model.sampler = network
    model._check_shapes()
    model.provenance = {
        **model.provenance,
        "sampler": {
            "made_by": "gesture-robot train --stage sampler",
            "dataset": str(options.dataset),
            "components": config.components,
            "hidden_widths": list(config.hidden_widths),
            "history_noise": options.history_noise,
            "audio_copies": list(options.audio_copies),
            "smoothing": options.smoothing,
            "spread": options.spread,
            "persistence": options.persistence,
            "persistence_min_weight": options.persistence_min_weight,
            "epochs": state.epochs_done,
            "best_epoch": state.best_epoch,
            "validation_nll_per_frame": state.best_val_loss,
            "regression_gaussian_nll_per_frame": regression_nll,
            "train_frames": int(len(train_frames[0])),
            "validation_frames": int(len(validation_frames[0])),
        },
    }
    model.save(options.output)
    log.info(
        "sampler: validation NLL %.3f nats/frame (regression as a Gaussian: %.3f)", state.best_val_loss, regression_nll
    )
    return SamplerTrainResult(
        model_path=options.output,
        history=state.history,
        best_validation_nll=state.best_val_loss,
        regression_validation_nll=regression_nll,
    )
