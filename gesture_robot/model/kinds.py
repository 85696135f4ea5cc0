"""The model kinds: a checkpoint's `kind` string -> the class that runs it, and `load_model`.

One table, imported lazily: loading a checkpoint imports only its own kind's module (the paper's
kinds run in numpy, so inference of a shipped model never imports torch). A checkpoint stores its
kind in its metadata (`"kind"`); nothing infers it from the networks a file happens to hold.

Add a model: write a class that satisfies `protocol.PoseModel` (most of it from
`generation.PoseGeneration`) with a `from_checkpoint` classmethod (`protocol.PoseModelLoader`),
then one `ModelKind` row below (or `register_model_kind` from outside the package).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from gesture_robot.errors import CheckpointError
from gesture_robot.paths import DEFAULT_MODEL_NAME, resolve_model, shipped_model_path

if TYPE_CHECKING:
    from gesture_robot.model.protocol import PoseModel, PoseModelLoader
    from gesture_robot.sampling_options import SamplingOptions


KIND_SPEECH_E_MOTION_D = "speech_e+motion_d"
KIND_BASELINE = "baseline"
#: The model used when no `--model` is given (a file shipped in the package).
DEFAULT_MODEL_PATH = shipped_model_path(DEFAULT_MODEL_NAME)


@dataclass(frozen=True)
class ModelKind:
    """One kind: the checkpoint's `kind` string, where its loader lives (imported on first use), and what it is."""

    kind: str
    module: str
    loader: str
    description: str

    def load_class(self) -> "PoseModelLoader":
        return getattr(importlib.import_module(self.module), self.loader)


MODEL_KINDS: dict[str, ModelKind] = {
    entry.kind: entry
    for entry in (
        ModelKind(
            KIND_SPEECH_E_MOTION_D,
            "gesture_robot.model.numpy_model",
            "NumpyGestureModel",
            "the paper's SpeechE + MotionD (Kucherenko et al. 2019), optionally with a sampler",
        ),
        ModelKind(
            KIND_BASELINE,
            "gesture_robot.model.numpy_model",
            "NumpyGestureModel",
            "the paper's baseline: a speech encoder that outputs the pose itself",
        ),
    )
}

#: `load_model`'s default `sampling`: the config's seed and temperature (`config.default_sampling()`).
CONFIG_SAMPLING: Literal["config"] = "config"


def register_model_kind(kind: str, module: str, loader: str, description: str) -> None:
    """Add a kind from outside the package (a plug-in, a test); replacing a shipped kind is refused."""
    if kind in MODEL_KINDS and MODEL_KINDS[kind].module != module:
        raise ValueError(f"model kind {kind!r} is already {MODEL_KINDS[kind].module}.{MODEL_KINDS[kind].loader}")
    MODEL_KINDS[kind] = ModelKind(kind, module, loader, description)


def model_kind(kind: object, where: Path) -> ModelKind:
    """The entry for a checkpoint's `kind`; a CheckpointError naming the file and the known kinds."""
    if not isinstance(kind, str) or kind not in MODEL_KINDS:
        raise CheckpointError(
            f"{where}: unknown model kind {kind!r} (known: {', '.join(sorted(MODEL_KINDS))}); "
            "the file was written by a newer gesture-robot or a plug-in that is not installed"
        )
    return MODEL_KINDS[kind]


def load_model(
    name_or_path: str | Path | None = None, sampling: "SamplingOptions | None | Literal['config']" = CONFIG_SAMPLING
) -> "PoseModel":
    """The model a `--model` value names: a checkpoint path, a shipped model's name, or None (the default).

    Every command that takes a model loads it here, so names work everywhere (`paths.resolve_model`).
    `sampling`: how a model with a sampler draws (None: its regression output); by default the
    config's seed and temperature, read here, the one place in `model/` that asks the config.
    """
    from gesture_robot.model.checkpoint import describing_a_model, log_loaded, read_checkpoint

    path = resolve_model(name_or_path)
    metadata, arrays = read_checkpoint(path)
    loader = model_kind(metadata.get("kind"), path).load_class()
    with describing_a_model(path):
        options = None if isinstance(sampling, str) else sampling
        model = loader.from_checkpoint(metadata, arrays, path=path, sampling=options)
        # Only a sampler draws, so the config (pydantic, ~0.1 s to import) is read for it alone.
        if isinstance(sampling, str) and model.has_sampler:
            from gesture_robot.config import default_sampling

            model = model.with_sampling(default_sampling())
    log_loaded(model, path)
    return model
